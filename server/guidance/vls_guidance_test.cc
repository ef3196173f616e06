#include "server/guidance/vls_guidance.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

constexpr ChunkGeometry kGeometry{/*horizon=*/4, /*action_dim=*/3, /*real_action_dim=*/2};

std::unique_ptr<VlsGuidance> MakeVls(double lambda, int window, std::vector<int> dims, std::vector<float> tail,
                                     int tail_rows, ChunkGeometry geometry = kGeometry) {
  auto created = VlsGuidance::Create({lambda, window, std::move(dims)}, geometry, std::move(tail), tail_rows);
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
  std::vector<float> x = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f, 1.1f, 1.2f};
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
  EXPECT_NE(created.status().message().find(c.field), std::string::npos) << created.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    BadInputs, VlsGuidanceRejectsTest,
    ::testing::Values(BadOptionsCase{"NegativeLambda", Opts(-0.1, 2, {}), {1, 1}, 1, "lambda"},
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

// ---------------------------------------------------------------------------------------
// The schedules beyond the paper against a float64 reference of the header's formulas.

struct Variant {
  const char* name;
  VlsOptions options;
};
void PrintTo(const Variant& v, std::ostream* os) { *os << v.name; }

// w_h·κ_i·γ_i·g in double, for one step of the loop below.
void ReferenceStep(const VlsOptions& o, int horizon, int action_dim, int real_dims, int tail_rows,
                   const std::vector<double>& prior, const std::vector<double>& x_now,
                   const std::vector<double>& velocity, int step, int num_steps, double t_now, double t_next,
                   std::vector<double>& candidate) {
  const int window = std::min(o.window + o.inference_delay, tail_rows);
  std::vector<int> dims = o.dims;
  if (dims.empty()) {
    for (int d = 0; d < real_dims; ++d) dims.push_back(d);
  }
  const double s = 1.0 - t_next;
  double kappa = o.lambda * s;
  if (o.schedule == VlsTimeSchedule::kQuadratic) kappa = o.lambda * s * s;
  if (o.schedule == VlsTimeSchedule::kLate && step < num_steps - o.late_steps) kappa = 0.0;
  double gamma = 1.0;
  if (o.gate > 0.0) {
    double sum = 0.0;
    int n = 0;
    for (int h = o.window_start; h < window; ++h) {
      for (int d : dims) {
        const double clean = x_now[h * action_dim + d] - t_now * velocity[h * action_dim + d];
        sum += (clean - prior[h * real_dims + d]) * (clean - prior[h * real_dims + d]);
        ++n;
      }
    }
    const double delta = std::sqrt(sum / n);
    gamma = std::exp(-(delta / o.gate) * (delta / o.gate));
  }
  for (int h = o.window_start; h < window; ++h) {
    const double u = std::max(0, h - o.inference_delay);
    double w = 1.0;
    if (o.profile == VlsRowProfile::kLinear) w = std::max(0.0, 1.0 - u / o.taper);
    if (o.profile == VlsRowProfile::kCosine) w = u < o.taper ? 0.5 * (1.0 + std::cos(M_PI * u / o.taper)) : 0.0;
    if (o.profile == VlsRowProfile::kExponential) w = std::exp(-u / o.taper);
    for (int d : dims) {
      double& x = candidate[h * action_dim + d];
      x = x + kappa * w * gamma * (-2.0 * (x - s * prior[h * real_dims + d]));
    }
  }
  (void)horizon;
}

class VlsVariantTest : public ::testing::TestWithParam<Variant> {};

// A whole N = 10 loop under the linear velocity field v(x) = 0.7·x − 0.3, float32 in the
// guidance, float64 in the reference; both start from the same noise.
TEST_P(VlsVariantTest, FullLoopMatchesTheFloat64Reference) {
  const VlsOptions& o = GetParam().options;
  const ChunkGeometry g{12, 4, 3};
  const int tail_rows = 9;
  std::vector<float> tail(static_cast<size_t>(tail_rows) * 3);
  for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.8f * std::sin(0.37f * static_cast<float>(i)) + 0.1f;
  auto created = VlsGuidance::Create(o, g, tail, tail_rows);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  const VlsGuidance& vls = **created;
  std::vector<double> prior(static_cast<size_t>(g.horizon) * 3);
  for (int h = 0; h < g.horizon; ++h) {
    for (int d = 0; d < 3; ++d) prior[h * 3 + d] = tail[std::min(h, tail_rows - 1) * 3 + d];
  }
  const size_t n = static_cast<size_t>(g.horizon) * g.action_dim;
  std::vector<float> x(n);
  for (size_t i = 0; i < n; ++i) x[i] = std::cos(1.3f * static_cast<float>(i));
  std::vector<double> xr(x.begin(), x.end());
  const int num_steps = 10;
  bool changed = false;
  for (int i = 0; i < num_steps; ++i) {
    const double t_now = 1.0 - static_cast<double>(i) / num_steps;
    const double t_next = 1.0 - static_cast<double>(i + 1) / num_steps;
    std::vector<float> v(n), cand(n);
    std::vector<double> vr(n), candr(n);
    for (size_t j = 0; j < n; ++j) {
      v[j] = 0.7f * x[j] - 0.3f;
      cand[j] = x[j] + static_cast<float>(t_next - t_now) * v[j];
      vr[j] = 0.7 * xr[j] - 0.3;
      candr[j] = xr[j] + (t_next - t_now) * vr[j];
    }
    const std::vector<float> euler = cand;
    RowStep row{x.data(), v.data(), cand.data(), g.horizon, g.action_dim};
    vls.AfterEulerStep({i, num_steps, t_now, t_next}, row);
    ReferenceStep(o, g.horizon, g.action_dim, 3, tail_rows, prior, xr, vr, i, num_steps, t_now, t_next, candr);
    changed = changed || cand != euler;
    x = cand;
    xr = candr;
  }
  EXPECT_TRUE(changed) << "the variant must guide something";
  for (size_t j = 0; j < n; ++j) EXPECT_NEAR(x[j], xr[j], 2e-5) << "entry " << j;
}

VlsOptions Variant_(double lambda, int window, VlsRowProfile profile, double taper, VlsTimeSchedule schedule, int late,
                    double gate, int start = 0, int delay = 0) {
  VlsOptions o;
  o.lambda = lambda;
  o.window = window;
  o.profile = profile;
  o.taper = taper;
  o.schedule = schedule;
  o.late_steps = late;
  o.gate = gate;
  o.window_start = start;
  o.inference_delay = delay;
  return o;
}

INSTANTIATE_TEST_SUITE_P(
    Schedules, VlsVariantTest,
    ::testing::Values(
        Variant{"Paper", Variant_(0.1, 8, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLinear, 0, 0)},
        Variant{"LinearTaper", Variant_(0.3, 8, VlsRowProfile::kLinear, 5, VlsTimeSchedule::kLinear, 0, 0)},
        Variant{"CosineTaper", Variant_(0.3, 8, VlsRowProfile::kCosine, 4.5, VlsTimeSchedule::kLinear, 0, 0)},
        Variant{"ExpTaper", Variant_(0.2, 9, VlsRowProfile::kExponential, 2, VlsTimeSchedule::kLinear, 0, 0)},
        Variant{"Quadratic", Variant_(0.4, 6, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kQuadratic, 0, 0)},
        Variant{"LateThree", Variant_(0.2, 6, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLate, 3, 0)},
        Variant{"Gate", Variant_(0.3, 9, VlsRowProfile::kExponential, 2, VlsTimeSchedule::kLinear, 0, 0.4)},
        Variant{"StartAndDelay",
                Variant_(0.2, 4, VlsRowProfile::kExponential, 3, VlsTimeSchedule::kLinear, 0, 0, 2, 2)},
        Variant{"Everything", Variant_(0.5, 7, VlsRowProfile::kCosine, 6, VlsTimeSchedule::kLate, 4, 1.5, 1)}),
    [](const auto& p) { return std::string(p.param.name); });

TEST(VlsVariantsTest, PaperSettingIsBitIdenticalToTheClosedForm) {
  // flat + linear + no gate must stay the paper's update, bit for bit (the old results hold).
  auto vls = MakeVls(0.2, 2, {1}, {5, 5, 5, 5, 5, 5, 5, 5}, 4);
  std::vector<float> x = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f, 1.1f, 1.2f};
  const std::vector<float> before = x;
  vls->AfterEulerStep({3, 10, 0.7, 0.6}, Row(x, kGeometry));
  const float s = static_cast<float>(1.0 - 0.6);
  const float step = static_cast<float>(0.2 * (1.0 - 0.6));
  for (int h = 0; h < 2; ++h) {
    const float expected = before[h * 3 + 1] + step * (-2.0f * (before[h * 3 + 1] - s * 5.0f));
    EXPECT_EQ(std::memcmp(&x[h * 3 + 1], &expected, sizeof(float)), 0) << h;
  }
}

TEST(VlsVariantsTest, ExpProfileWeightsFallFromTheJoinAndStartSkipsRows) {
  VlsOptions o = Variant_(0.1, 4, VlsRowProfile::kExponential, 2, VlsTimeSchedule::kLinear, 0, 0, 1);
  auto vls = VlsGuidance::Create(o, kGeometry, std::vector<float>(8, 1.f), 4);
  ASSERT_TRUE(vls.ok());
  const auto& w = (*vls)->row_weights();
  ASSERT_EQ(w.size(), 4u);
  EXPECT_EQ(w[0], 0.0f) << "row 0 is before window_start";
  EXPECT_FLOAT_EQ(w[1], std::exp(-0.5f));
  EXPECT_FLOAT_EQ(w[3], std::exp(-1.5f));
}

TEST(VlsVariantsTest, LateScheduleLeavesEarlyStepsAtTheirEulerValue) {
  VlsOptions o = Variant_(0.1, 2, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLate, 2, 0);
  auto vls = VlsGuidance::Create(o, kGeometry, std::vector<float>(8, 3.f), 4);
  ASSERT_TRUE(vls.ok());
  std::vector<float> x(12, 0.5f);
  const std::vector<float> before = x;
  (*vls)->AfterEulerStep({7, 10, 0.3, 0.2}, Row(x, kGeometry));
  EXPECT_EQ(std::memcmp(x.data(), before.data(), x.size() * sizeof(float)), 0) << "step 7 of 10 is not late";
  (*vls)->AfterEulerStep({8, 10, 0.2, 0.1}, Row(x, kGeometry));
  EXPECT_NE(x[0], before[0]) << "step 8 of 10 is among the last 2";
}

TEST(VlsVariantsTest, GateLetsGoOfAChunkFarFromThePrior) {
  // x̂0 = x_now − t·v; with v = 0 it is x_now. Near the prior the gate is ~1, far it is ~0.
  VlsOptions o = Variant_(0.2, 2, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLinear, 0, 0.3);
  auto vls = VlsGuidance::Create(o, {2, 1, 1}, {1.0f, 1.0f}, 2);
  ASSERT_TRUE(vls.ok());
  std::vector<float> zero(2, 0.0f);
  std::vector<float> near = {1.05f, 0.95f}, far = {-1.0f, -1.0f}, cand(2, 0.0f);
  RowStep row{near.data(), zero.data(), cand.data(), 2, 1};
  const StepContext ctx{5, 10, 0.5, 0.4};
  // δ = RMS(0.05, −0.05) = 0.05 up to the float32 inputs' rounding.
  EXPECT_NEAR((*vls)->StepStrength(ctx, row), 0.2 * 0.6 * std::exp(-(0.05 / 0.3) * (0.05 / 0.3)), 1e-7);
  row.x_now = far.data();
  EXPECT_LT((*vls)->StepStrength(ctx, row), 1e-15);
}

TEST(VlsVariantsTest, RejectsBadScheduleParametersNamingTheField) {
  const ChunkGeometry g = kGeometry;
  const std::vector<float> tail(8, 1.f);
  auto expect_field = [&](VlsOptions o, const char* field) {
    auto created = VlsGuidance::Create(o, g, tail, 4);
    ASSERT_FALSE(created.ok()) << field;
    EXPECT_NE(created.status().message().find(field), std::string::npos) << created.status().message();
  };
  expect_field(Variant_(0.1, 2, VlsRowProfile::kExponential, 0, VlsTimeSchedule::kLinear, 0, 0), "guidance.taper");
  expect_field(Variant_(0.1, 2, VlsRowProfile::kLinear, -1, VlsTimeSchedule::kLinear, 0, 0), "guidance.taper");
  expect_field(Variant_(0.1, 2, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLate, 0, 0), "guidance.late_steps");
  expect_field(Variant_(0.1, 2, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLinear, 0, -0.1), "guidance.gate");
  expect_field(Variant_(0.1, 2, VlsRowProfile::kFlat, 0, VlsTimeSchedule::kLinear, 0, 0, 2), "guidance.window_start");
  EXPECT_FALSE(ParseVlsRowProfile("gauss", "guidance.row_profile").ok());
  EXPECT_EQ(*ParseVlsRowProfile("exp", "x"), VlsRowProfile::kExponential);
  auto bad = ParseVlsTimeSchedule("exp", "guidance.schedule");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("guidance.schedule"), std::string::npos);
}

}  // namespace
}  // namespace seam
