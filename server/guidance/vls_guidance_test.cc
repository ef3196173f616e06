#include "server/guidance/vls_guidance.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

constexpr ChunkGeometry kGeometry{/*horizon=*/4, /*action_dim=*/3, /*real_action_dim=*/2};

std::unique_ptr<VlsGuidance> MakeVls(double lambda, int window, std::vector<int> dims,
                                     std::vector<float> tail, int tail_rows,
                                     ChunkGeometry geometry = kGeometry) {
  auto created = VlsGuidance::Create({lambda, window, std::move(dims)}, geometry,
                                     std::move(tail), tail_rows);
  EXPECT_TRUE(created.ok()) << created.status().ToString();
  return created.ok() ? std::move(created).value() : nullptr;
}

RowStep Row(std::vector<float>& candidate, const ChunkGeometry& g) {
  RowStep row;
  row.candidate = candidate.data();
  row.x_now = candidate.data();
  row.velocity = candidate.data();
  row.horizon = g.horizon;
  row.action_dim = g.action_dim;
  return row;
}

TEST(VlsGuidanceTest, OneStepMatchesHandComputedNumber) {
  // N = 10, first step: t 1 -> 0.9, s = 0.1, λ = 0.1. Candidate 1, prior 2:
  // r = 0.2, g = -2(1 - 0.2) = -1.6, x = 1 + 0.01·(-1.6) = 0.984.
  ChunkGeometry g{1, 1, 1};
  auto vls = MakeVls(0.1, 1, {}, {2.0f}, 1, g);
  std::vector<float> x = {1.0f};
  vls->AfterEulerStep({0, 10, 1.0, 0.9}, Row(x, g));
  EXPECT_FLOAT_EQ(x[0], 0.984f);
}

// A full loop under the constant velocity field v = 1, written out by hand for N = 2.
float RunConstantVelocityLoop(double lambda) {
  ChunkGeometry g{1, 1, 1};
  auto vls = MakeVls(lambda, 1, {}, {2.0f}, 1, g);
  std::vector<float> x = {1.0f};
  const int n = 2;
  for (int i = 0; i < n; ++i) {
    const double t_now = 1.0 - static_cast<double>(i) / n;
    const double t_next = 1.0 - static_cast<double>(i + 1) / n;
    x[0] = x[0] + static_cast<float>(t_next - t_now) * 1.0f;
    vls->AfterEulerStep({i, n, t_now, t_next}, Row(x, g));
  }
  return x[0];
}

TEST(VlsGuidanceTest, FullLoopUnderConstantVelocityMatchesHandComputation) {
  // λ = 0.1: step 0 y = 0.5, λs = 0.05, r = 1, g = 1 -> 0.55;
  //          step 1 y = 0.05, λs = 0.1, r = 2, g = 3.9 -> 0.44.
  EXPECT_NEAR(RunConstantVelocityLoop(0.1), 0.44f, 1e-6);
  // λ = 0.5 lands exactly on the prior at t = 0 (2λs = 1): 0.75, then 2.0.
  EXPECT_NEAR(RunConstantVelocityLoop(0.5), 2.0f, 1e-6);
  // λ = 0 is plain Euler: 1 - 1 = 0.
  EXPECT_EQ(RunConstantVelocityLoop(0.0), 0.0f);
}

TEST(VlsGuidanceTest, AlignedPriorRepeatsLastTailRow) {
  auto vls = MakeVls(0.1, 2, {}, {1, 2, 3, 4}, 2);
  const std::vector<float> expected = {1, 2, 3, 4, 3, 4, 3, 4};
  EXPECT_EQ(vls->aligned_prior(), expected);
}

TEST(VlsGuidanceTest, OnlyGuidedWindowAndDimsChangeAndTheRestIsBitIdentical) {
  // H = 4, D = 3 (2 real dims), window 2, guide dim 1 only.
  auto vls = MakeVls(0.2, 2, {1}, {5, 5, 5, 5, 5, 5, 5, 5}, 4);
  std::vector<float> x = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f,
                          0.7f, 0.8f, 0.9f, 1.0f, 1.1f, 1.2f};
  const std::vector<float> before = x;
  vls->AfterEulerStep({3, 10, 0.7, 0.6}, Row(x, kGeometry));
  for (int h = 0; h < 4; ++h) {
    for (int d = 0; d < 3; ++d) {
      const size_t i = static_cast<size_t>(h * 3 + d);
      if (h < 2 && d == 1) {
        const float s = 0.4f;
        const float expected = before[i] + 0.2f * s * (-2.0f * (before[i] - s * 5.0f));
        EXPECT_NEAR(x[i], expected, 1e-7) << "h=" << h << " d=" << d;
        EXPECT_NE(x[i], before[i]);
      } else {
        EXPECT_EQ(std::memcmp(&x[i], &before[i], sizeof(float)), 0) << "h=" << h << " d=" << d;
      }
    }
  }
}

// Both code paths: a contiguous run of dims and a scattered set.
class VlsGuidanceDimSetTest : public ::testing::TestWithParam<std::vector<int>> {};

TEST_P(VlsGuidanceDimSetTest, GuidesExactlyTheListedDims) {
  const ChunkGeometry g{3, 6, 5};
  const std::vector<int> dims = GetParam();
  std::vector<float> tail(2 * 5);
  for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.25f * static_cast<float>(i);
  auto vls = MakeVls(0.3, 3, dims, tail, 2, g);
  std::vector<float> x(3 * 6);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 1.0f - 0.1f * static_cast<float>(i);
  const std::vector<float> before = x;
  vls->AfterEulerStep({5, 10, 0.5, 0.4}, Row(x, g));
  const float s = 0.6f;
  for (int h = 0; h < 3; ++h) {
    for (int d = 0; d < 6; ++d) {
      const size_t i = static_cast<size_t>(h * 6 + d);
      const bool guided = h < 2 && std::find(dims.begin(), dims.end(), d) != dims.end();
      if (guided) {
        const float prior = tail[static_cast<size_t>(h * 5 + d)];
        EXPECT_NEAR(x[i], before[i] + 0.3f * s * (-2.0f * (before[i] - s * prior)), 1e-6) << h << "," << d;
      } else {
        EXPECT_EQ(std::memcmp(&x[i], &before[i], sizeof(float)), 0) << h << "," << d;
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(DimSets, VlsGuidanceDimSetTest,
                         ::testing::Values(std::vector<int>{0, 1, 2, 3, 4}, std::vector<int>{1, 2},
                                           std::vector<int>{0, 2, 3}, std::vector<int>{4, 0}));

TEST(VlsGuidanceTest, LambdaZeroLeavesCandidateBitIdentical) {
  auto vls = MakeVls(0.0, 4, {}, {9, 9}, 1);
  std::vector<float> x = {0.1f, -0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f, 1.1f, 1.2f};
  const std::vector<float> before = x;
  vls->AfterEulerStep({9, 10, 0.1, 0.0}, Row(x, kGeometry));
  EXPECT_EQ(std::memcmp(x.data(), before.data(), x.size() * sizeof(float)), 0);
}

TEST(VlsGuidanceTest, WindowIsClampedToTailLength) {
  auto vls = MakeVls(0.1, 4, {}, {1, 1, 1, 1}, 2);
  EXPECT_EQ(vls->effective_window(), 2);
}

TEST(VlsGuidanceTest, DefaultDimsAreAllRealDims) {
  auto vls = MakeVls(0.1, 1, {}, {1, 1}, 1);
  EXPECT_EQ(vls->dims(), (std::vector<int>{0, 1}));
}

struct BadOptionsCase {
  const char* name;
  VlsOptions options;
  std::vector<float> tail;
  int tail_rows;
  const char* field;
};

VlsOptions Opts(double lambda, int window, std::vector<int> dims) {
  VlsOptions options;
  options.lambda = lambda;
  options.window = window;
  options.dims = std::move(dims);
  return options;
}

// Short names in test listings instead of a byte dump of the struct.
void PrintTo(const BadOptionsCase& c, std::ostream* os) { *os << c.name; }

class VlsGuidanceRejectsTest : public ::testing::TestWithParam<BadOptionsCase> {};

TEST_P(VlsGuidanceRejectsTest, NamesTheField) {
  const BadOptionsCase& c = GetParam();
  auto created = VlsGuidance::Create(c.options, kGeometry, c.tail, c.tail_rows);
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(created.status().message().find(c.field), std::string::npos)
      << created.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    BadInputs, VlsGuidanceRejectsTest,
    ::testing::Values(
        BadOptionsCase{"NegativeLambda", Opts(-0.1, 2, {}), {1, 1}, 1, "lambda"},
        BadOptionsCase{"LambdaTooLarge", Opts(0.6, 2, {}), {1, 1}, 1, "lambda"},
        BadOptionsCase{"NanLambda", Opts(std::nan(""), 2, {}), {1, 1}, 1, "lambda"},
        BadOptionsCase{"ZeroWindow", Opts(0.1, 0, {}), {1, 1}, 1, "window"},
        BadOptionsCase{"WindowPastHorizon", Opts(0.1, 5, {}), {1, 1}, 1, "window"},
        BadOptionsCase{"DimOutsideRealDims", Opts(0.1, 2, {2}), {1, 1}, 1, "dims"},
        BadOptionsCase{"NegativeDim", Opts(0.1, 2, {-1}), {1, 1}, 1, "dims"},
        BadOptionsCase{"DuplicateDim", Opts(0.1, 2, {0, 0}), {1, 1}, 1, "dims"},
        BadOptionsCase{"EmptyTail", Opts(0.1, 2, {}), {}, 0, "tail"},
        BadOptionsCase{"TailLongerThanHorizon", Opts(0.1, 2, {}), std::vector<float>(10, 1.f), 5, "tail"},
        BadOptionsCase{"TailSizeMismatch", Opts(0.1, 2, {}), {1, 1, 1}, 2, "tail"},
        BadOptionsCase{"NonFiniteTail", Opts(0.1, 2, {}), {1, std::nanf("")}, 1, "tail[0][1]"}),
    [](const auto& p) { return std::string(p.param.name); });

TEST(VlsGuidanceTest, InferenceDelayWidensTheWindowWithinTheTail) {
  // M = 2, d = 1: rows [0, 3) of a 4-row tail are guided; the delayed row is not executed.
  VlsOptions o = Opts(0.1, 2, {});
  o.inference_delay = 1;
  auto widened = VlsGuidance::Create(o, kGeometry, std::vector<float>(8, 1.f), 4);
  ASSERT_TRUE(widened.ok()) << widened.status().ToString();
  EXPECT_EQ((*widened)->effective_window(), 3);
  o.window = 3;
  o.inference_delay = 3;
  auto clamped = VlsGuidance::Create(o, kGeometry, std::vector<float>(8, 1.f), 4);
  ASSERT_TRUE(clamped.ok());
  EXPECT_EQ((*clamped)->effective_window(), 4) << "min(L, d + M)";
  std::vector<float> x(12, 0.5f);
  const std::vector<float> before = x;
  (*widened)->AfterEulerStep({3, 10, 0.7, 0.6}, Row(x, kGeometry));
  EXPECT_NE(x[2 * 3], before[2 * 3]) << "row 2 is inside min(L, d + M) = 3";
  EXPECT_EQ(x[3 * 3], before[3 * 3]);
}

TEST(VlsGuidanceTest, RejectsAnInferenceDelayPastTheTail) {
  VlsOptions o = Opts(0.1, 2, {});
  o.inference_delay = 3;
  auto created = VlsGuidance::Create(o, kGeometry, std::vector<float>(4, 1.f), 2);
  ASSERT_FALSE(created.ok());
  EXPECT_NE(created.status().message().find("inference_delay"), std::string::npos);
}

}  // namespace
}  // namespace seam
