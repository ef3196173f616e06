#include "server/runtime/device_loop.h"

#include <cstring>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "server/guidance/rtc_guidance.h"
#include "server/guidance/vls_guidance.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/row_noise.h"
#include "tests/testing/analytic_experts.h"

namespace seam {
namespace {

using testing::AffineVelocityField;
using testing::EmptyPrefix;

constexpr ExpertShape kShape{/*horizon=*/6, /*action_dim=*/4};
constexpr ChunkGeometry kGeometry{6, 4, 3};

std::unique_ptr<VlsGuidance> Vls(double lambda, int window, std::vector<int> dims, std::vector<float> tail) {
  auto g = VlsGuidance::Create({lambda, window, std::move(dims)}, kGeometry, std::move(tail), 4);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  return std::move(g).value();
}

std::vector<float> RampTail() {
  std::vector<float> tail(4 * 3);
  for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.3f * static_cast<float>(i) - 1.0f;
  return tail;
}

at::Tensor Reference(const ActionExpert& expert, const at::Tensor& noise, const std::vector<const Guidance*>& g,
                     int steps) {
  auto out = EulerSampler(&expert).Sample(EmptyPrefix(noise.size(0)), noise, g, steps);
  EXPECT_TRUE(out.ok()) << out.status().ToString();
  return *out;
}

at::Tensor OnDevice(const ActionExpert& expert, const at::Tensor& noise, const std::vector<const Guidance*>& g,
                    int steps, SamplerStats* stats = nullptr) {
  auto out = DeviceLoopSampler(&expert, {}).Sample(EmptyPrefix(noise.size(0)), noise, g, steps, stats);
  EXPECT_TRUE(out.ok()) << out.status().ToString();
  return *out;
}

// The tensor form of VLS against EulerSampler's per-entry one, on a mixed batch of
// baseline, SEAM over all dims, SEAM over some dims with a window past the tail, and λ = 0.
TEST(DeviceLoopSamplerTest, MatchesEulerSamplerOnMixedBaselineAndSeamRows) {
  AffineVelocityField field(kShape, -0.4f, 0.25f);
  const at::Tensor noise = BatchNoise({3, 4, 5, 6}, 6, 4);
  auto all = Vls(0.1, 3, {}, RampTail());
  auto some = Vls(0.35, 6, {0, 2}, RampTail());
  auto off = Vls(0.0, 3, {}, RampTail());
  const std::vector<const Guidance*> rows{nullptr, all.get(), some.get(), off.get()};
  const at::Tensor expected = Reference(field, noise, rows, 10);
  const at::Tensor got = OnDevice(field, noise, rows, 10);
  ASSERT_EQ(got.sizes(), expected.sizes());
  EXPECT_EQ(got.device().type(), c10::kCPU);
  EXPECT_LT((got - expected).abs().max().item<float>(), 1e-5f);
  // Rows without guidance are the plain Euler loop exactly, and the guided rows moved.
  EXPECT_TRUE(torch::equal(got[0], expected[0]));
  EXPECT_TRUE(torch::equal(got[3], expected[3]));
  const at::Tensor baseline = Reference(field, noise, {nullptr, nullptr, nullptr, nullptr}, 10);
  EXPECT_GT((got[1] - baseline[1]).abs().max().item<float>(), 1e-2f);
  // Outside the window or the guided dims an entry keeps its Euler value exactly.
  EXPECT_TRUE(torch::equal(got[1].slice(0, 3), baseline[1].slice(0, 3)));
  EXPECT_TRUE(torch::equal(got[2].select(1, 1), baseline[2].select(1, 1)));
  EXPECT_TRUE(torch::equal(got[2].select(1, 3), baseline[2].select(1, 3)));
}

TEST(DeviceLoopSamplerTest, TermsHoldLambdaOnGuidedEntriesOnly) {
  auto some = Vls(0.2, 2, {1}, RampTail());
  const auto terms = BuildDeviceVlsTerms({nullptr, some.get()}, kShape, c10::kCPU);
  ASSERT_TRUE(terms.has_value());
  EXPECT_EQ(terms->weight.sum().item<float>(), 0.2f * 2);  // two rows x one dim
  EXPECT_FLOAT_EQ(terms->weight[1][1][1].item<float>(), 0.2f);
  EXPECT_FLOAT_EQ(terms->target[1][1][1].item<float>(), 0.2f * some->aligned_prior()[1 * 3 + 1]);
  EXPECT_EQ(terms->weight[0].abs().sum().item<float>(), 0.0f);
  EXPECT_FALSE(BuildDeviceVlsTerms({nullptr, nullptr}, kShape, c10::kCPU).has_value());
}

TEST(DeviceLoopSamplerTest, OnlyBaselineAndSeamAreEligible) {
  auto vls = Vls(0.1, 3, {}, RampTail());
  RtcOptions rtc_options;
  auto rtc = RtcGuidance::Create(rtc_options, kGeometry, RampTail(), 4);
  ASSERT_TRUE(rtc.ok()) << rtc.status().ToString();
  EXPECT_TRUE(DeviceLoopSampler::Eligible({nullptr, vls.get()}));
  EXPECT_FALSE(DeviceLoopSampler::Eligible({vls.get(), rtc->get()}));
  AffineVelocityField field(kShape, 0.f, 1.f);
  auto refused = DeviceLoopSampler(&field, {}).Sample(EmptyPrefix(1), BatchNoise({1}, 6, 4), {rtc->get()}, 4);
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
}

TEST(DeviceLoopSamplerTest, ReportsStepsAndRejectsBadInputs) {
  AffineVelocityField field(kShape, 0.f, 1.f);
  SamplerStats stats;
  OnDevice(field, BatchNoise({1, 2}, 6, 4), {nullptr, nullptr}, 7, &stats);
  EXPECT_EQ(stats.steps, 7);
  EXPECT_GE(stats.loop_us, stats.expert_us);
  DeviceLoopSampler sampler(&field, {});
  EXPECT_EQ(sampler.Sample(EmptyPrefix(1), torch::zeros({1, 5, 4}), {nullptr}, 4).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(sampler.Sample(EmptyPrefix(1), BatchNoise({1}, 6, 4), {nullptr}, 0).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(sampler.Sample(EmptyPrefix(2), BatchNoise({1}, 6, 4), {nullptr}, 4).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(sampler.captured_graphs(), 0u);  // CPU: never captured
}

}  // namespace
}  // namespace seam
