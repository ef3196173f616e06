#include "server/guidance/rtc_guidance.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

namespace seam {
namespace {

constexpr ChunkGeometry kGeometry{/*horizon=*/4, /*action_dim=*/3, /*real_action_dim=*/2};

std::unique_ptr<RtcGuidance> MakeRtc(RtcOptions options, std::vector<float> tail, int tail_rows,
                                     ChunkGeometry geometry = kGeometry) {
  auto created = RtcGuidance::Create(options, geometry, std::move(tail), tail_rows);
  EXPECT_TRUE(created.ok()) << created.status().ToString();
  return created.ok() ? std::move(created).value() : nullptr;
}

RtcOptions Options(double beta, PrefixSchedule schedule, bool jacobian, int delay = 0) {
  RtcOptions o;
  o.beta = beta;
  o.schedule = schedule;
  o.use_jacobian = jacobian;
  o.inference_delay = delay;
  return o;
}

// One guided step on a [4, 3] row with x = 1 and v = 2 everywhere: the Euler candidate
// is x + (t_next − t_now)·v; the guidance then corrects it.
struct OneStep {
  std::vector<float> x = std::vector<float>(12, 1.0f);
  std::vector<float> v = std::vector<float>(12, 2.0f);
  std::vector<float> candidate;
  std::vector<float> euler;  // the candidate before guidance
  std::vector<float> residual = std::vector<float>(12, -99.0f);

  void Run(const RtcGuidance& rtc, const StepContext& ctx, const float* vjp = nullptr) {
    candidate.resize(12);
    for (size_t i = 0; i < 12; ++i) candidate[i] = x[i] + static_cast<float>(ctx.t_next - ctx.t_now) * v[i];
    euler = candidate;
    RowStep row{x.data(), v.data(), candidate.data(), 4, 3};
    rtc.VelocityResidual(ctx, row, residual.data());
    rtc.CorrectStep(ctx, row, residual.data(), vjp);
  }
};

TEST(RtcGuidanceTest, NoJacobianStepMatchesHandComputation) {
  // Tail rows Y0 = (3, 3), Y1 = (0.5, 0.5); "ones": W = 1, 1, 0, 0. t 0.5 -> 0.4, β = 5:
  // w(0.5) = 2. x̂0 = 1 − 0.5·2 = 0, so r0 = 3, r1 = 0.5. Euler: 1 − 0.1·2 = 0.8.
  // Guided: 0.8 + 0.1·2·3 = 1.4 and 0.8 + 0.1·2·0.5 = 0.9; all else stays 0.8.
  auto rtc = MakeRtc(Options(5.0, PrefixSchedule::kOnes, false), {3, 3, 0.5f, 0.5f}, 2);
  OneStep s;
  s.Run(*rtc, {5, 10, 0.5, 0.4});
  for (int h = 0; h < 4; ++h) {
    for (int d = 0; d < 3; ++d) {
      const size_t i = static_cast<size_t>(h * 3 + d);
      const float expected_residual = d < 2 && h == 0 ? 3.0f : (d < 2 && h == 1 ? 0.5f : 0.0f);
      EXPECT_FLOAT_EQ(s.residual[i], expected_residual) << h << "," << d;
      if (d < 2 && h < 2) {
        EXPECT_NEAR(s.candidate[i], h == 0 ? 1.4f : 0.9f, 1e-6) << h << "," << d;
      } else {
        EXPECT_NEAR(s.euler[i], 0.8f, 1e-6);
        EXPECT_EQ(std::memcmp(&s.candidate[i], &s.euler[i], sizeof(float)), 0) << h << "," << d;
      }
    }
  }
}

TEST(RtcGuidanceTest, JacobianStepSubtractsTimeTimesTheVjpEverywhere) {
  // As above with J_fᵀ·r = 1 everywhere: g = r − 0.5, so row 0 real dims get
  // 0.8 + 0.2·2.5 = 1.3, row 1 0.8 + 0.2·0 = 0.8, every other entry 0.8 − 0.1 = 0.7.
  auto rtc = MakeRtc(Options(5.0, PrefixSchedule::kOnes, true), {3, 3, 0.5f, 0.5f}, 2);
  const std::vector<float> vjp(12, 1.0f);
  OneStep s;
  s.Run(*rtc, {5, 10, 0.5, 0.4}, vjp.data());
  for (int h = 0; h < 4; ++h) {
    for (int d = 0; d < 3; ++d) {
      const float expected = d < 2 && h == 0 ? 1.3f : (d < 2 && h == 1 ? 0.8f : 0.7f);
      EXPECT_NEAR(s.candidate[static_cast<size_t>(h * 3 + d)], expected, 1e-6) << h << "," << d;
    }
  }
}

TEST(RtcGuidanceTest, FirstStepUsesBetaAsTheWeight) {
  // t = 1 -> 0.9: x̂0 = 1 − 2 = −1, r0 = 3 − (−1) = 4, Euler 0.8, + 0.1·β·4.
  for (double beta : {5.0, 2.0}) {
    auto rtc = MakeRtc(Options(beta, PrefixSchedule::kOnes, false), {3, 3}, 1);
    OneStep s;
    s.Run(*rtc, {0, 10, 1.0, 0.9});
    EXPECT_NEAR(s.candidate[0], 0.8 + 0.1 * beta * 4.0, 1e-6) << beta;
  }
}

TEST(RtcGuidanceTest, ExpWeightsScaleTheResidualAndDelayFreezesRows) {
  // d = 1, tail 3 rows: W = 1, f(2/3), f(1/3), 0 with f(c) = c(eᶜ − 1)/(e − 1).
  auto rtc = MakeRtc(Options(5.0, PrefixSchedule::kExp, false, 1), {3, 3, 3, 3, 3, 3}, 3);
  ASSERT_EQ(rtc->weights().size(), 4u);
  const double e1 = std::exp(1.0) - 1.0;
  EXPECT_EQ(rtc->weights()[0], 1.0f);
  EXPECT_NEAR(rtc->weights()[1], (2.0 / 3) * std::expm1(2.0 / 3) / e1, 1e-7);
  EXPECT_NEAR(rtc->weights()[2], (1.0 / 3) * std::expm1(1.0 / 3) / e1, 1e-7);
  EXPECT_EQ(rtc->weights()[3], 0.0f);
  OneStep s;
  s.Run(*rtc, {5, 10, 0.5, 0.4});
  for (int h = 0; h < 3; ++h) {
    EXPECT_NEAR(s.residual[static_cast<size_t>(h * 3)], rtc->weights()[static_cast<size_t>(h)] * 3.0f, 1e-6);
  }
  EXPECT_EQ(rtc->inference_delay(), 1);
  EXPECT_EQ(rtc->guided_end(), 3);
}

TEST(RtcGuidanceTest, GuidesOnlyTheListedDims) {
  RtcOptions o = Options(5.0, PrefixSchedule::kOnes, false);
  o.dims = {1};
  auto rtc = MakeRtc(o, {3, 3, 3, 3}, 2);
  OneStep s;
  s.Run(*rtc, {5, 10, 0.5, 0.4});
  EXPECT_EQ(s.residual[0], 0.0f);
  EXPECT_EQ(s.residual[1], 3.0f);
  EXPECT_EQ(s.candidate[0], s.euler[0]);
  EXPECT_NEAR(s.candidate[1], 1.4f, 1e-6);
}

TEST(RtcGuidanceTest, NamesAndHooksTellTheVariantsApart) {
  auto with = MakeRtc(Options(5.0, PrefixSchedule::kExp, true), {1, 1}, 1);
  auto without = MakeRtc(Options(5.0, PrefixSchedule::kExp, false), {1, 1}, 1);
  EXPECT_EQ(with->Name(), "rtc");
  EXPECT_EQ(without->Name(), "rtc-nojac");
  EXPECT_TRUE(with->Hooks().velocity);
  EXPECT_TRUE(with->Hooks().vector_jacobian_product);
  EXPECT_FALSE(without->Hooks().vector_jacobian_product);
  EXPECT_FALSE(with->Hooks().after_euler_step);
}

struct BadRtcCase {
  const char* name;
  RtcOptions options;
  std::vector<float> tail;
  int tail_rows;
  const char* field;
};
void PrintTo(const BadRtcCase& c, std::ostream* os) { *os << c.name; }

class RtcGuidanceRejectsTest : public ::testing::TestWithParam<BadRtcCase> {};

TEST_P(RtcGuidanceRejectsTest, NamesTheField) {
  const BadRtcCase& c = GetParam();
  auto created = RtcGuidance::Create(c.options, kGeometry, c.tail, c.tail_rows);
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(created.status().message().find(c.field), std::string::npos) << created.status().message();
}

RtcOptions WithDims(std::vector<int> dims) {
  RtcOptions o;
  o.dims = std::move(dims);
  return o;
}

INSTANTIATE_TEST_SUITE_P(
    BadInputs, RtcGuidanceRejectsTest,
    ::testing::Values(
        BadRtcCase{"ZeroBeta", Options(0.0, PrefixSchedule::kExp, true), {1, 1}, 1, "guidance.beta"},
        BadRtcCase{"NegativeBeta", Options(-1.0, PrefixSchedule::kExp, true), {1, 1}, 1, "guidance.beta"},
        BadRtcCase{"NanBeta", Options(std::nan(""), PrefixSchedule::kExp, true), {1, 1}, 1, "guidance.beta"},
        BadRtcCase{"DelayPastTail", Options(5.0, PrefixSchedule::kExp, true, 2), {1, 1}, 1, "inference_delay"},
        BadRtcCase{"NegativeDelay", Options(5.0, PrefixSchedule::kExp, true, -1), {1, 1}, 1, "inference_delay"},
        BadRtcCase{"DimOutsideRealDims", WithDims({2}), {1, 1}, 1, "guidance.dims"},
        BadRtcCase{"EmptyTail", Options(5.0, PrefixSchedule::kExp, true), {}, 0, "tail"},
        BadRtcCase{"NonFiniteTail", Options(5.0, PrefixSchedule::kExp, true), {1, std::nanf("")}, 1, "tail[0][1]"}),
    [](const auto& p) { return std::string(p.param.name); });

}  // namespace
}  // namespace seam
