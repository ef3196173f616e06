#include "server/runtime/euler_sampler.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "server/guidance/vls_guidance.h"
#include "server/runtime/row_noise.h"
#include "tests/testing/analytic_experts.h"

namespace seam {
namespace {

using testing::AffineVelocityField;
using testing::EmptyPrefix;

constexpr ExpertShape kShape{/*horizon=*/6, /*action_dim=*/4};
constexpr ChunkGeometry kGeometry{6, 4, 3};

bool BitIdentical(const at::Tensor& a, const at::Tensor& b) {
  return a.sizes() == b.sizes() &&
         std::memcmp(a.contiguous().data_ptr<float>(), b.contiguous().data_ptr<float>(),
                     static_cast<size_t>(a.numel()) * sizeof(float)) == 0;
}

at::Tensor Sample(const ActionExpert& expert, const at::Tensor& noise,
                  const std::vector<const Guidance*>& guidance, int steps,
                  SamplerStats* stats = nullptr) {
  EulerSampler sampler(&expert);
  auto result = sampler.Sample(EmptyPrefix(noise.size(0)), noise, guidance, steps, stats);
  EXPECT_TRUE(result.ok()) << result.status().ToString();
  return result.ok() ? *result : at::Tensor();
}

std::unique_ptr<VlsGuidance> Vls(double lambda, int window, std::vector<int> dims, float tail_value) {
  std::vector<float> tail(4 * 3, tail_value);
  auto g = VlsGuidance::Create({lambda, window, std::move(dims)}, kGeometry, tail, 4);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  return std::move(g).value();
}

TEST(EulerSamplerTest, ConstantFieldMovesByMinusVelocity) {
  AffineVelocityField field(kShape, 0.f, 0.5f);
  at::Tensor noise = BatchNoise({1, 2}, 6, 4);
  at::Tensor chunk = Sample(field, noise, {nullptr, nullptr}, 10);
  EXPECT_TRUE(torch::allclose(chunk, noise - 0.5f, 0, 1e-6));
}

TEST(EulerSamplerTest, LinearFieldMatchesEulerProduct) {
  // dx = dt·x each step: x_N = x_0·(1 − 1/N)^N; 0.9^10 = 0.3486784401.
  AffineVelocityField field(kShape, 1.f, 0.f);
  at::Tensor noise = torch::ones({1, 6, 4});
  at::Tensor chunk = Sample(field, noise, {nullptr}, 10);
  EXPECT_NEAR(chunk[0][0][0].item<float>(), 0.3486784401f, 1e-6);
}

TEST(EulerSamplerTest, PassesScheduleTimesToTheExpert) {
  AffineVelocityField field(kShape, 0.f, 0.f);
  Sample(field, torch::zeros({1, 6, 4}), {nullptr}, 4);
  EXPECT_EQ(field.times_seen(), (std::vector<float>{1.0f, 0.75f, 0.5f, 0.25f}));
}

TEST(EulerSamplerTest, VlsLoopUnderConstantFieldMatchesHandRolledLoop) {
  AffineVelocityField field(kShape, 0.f, 1.f);
  auto vls = Vls(0.1, 2, {}, 2.0f);
  at::Tensor noise = torch::ones({1, 6, 4});
  at::Tensor chunk = Sample(field, noise, {vls.get()}, 2);
  // The same numbers as the guidance unit test: 1 -> 0.55 -> 0.44 on guided entries,
  // plain Euler 1 -> 0 elsewhere.
  for (int h = 0; h < 6; ++h) {
    for (int d = 0; d < 4; ++d) {
      const float expected = (h < 2 && d < 3) ? 0.44f : 0.0f;
      EXPECT_NEAR(chunk[0][h][d].item<float>(), expected, 1e-6) << h << "," << d;
    }
  }
}

TEST(EulerSamplerTest, LambdaZeroAndNullGuidanceAreBitIdenticalToBaseline) {
  AffineVelocityField field(kShape, -0.3f, 0.2f);
  at::Tensor noise = BatchNoise({7, 8}, 6, 4);
  at::Tensor baseline = Sample(field, noise, {nullptr, nullptr}, 10);
  auto off = Vls(0.0, 4, {}, 5.0f);
  at::Tensor lambda_zero = Sample(field, noise, {off.get(), off.get()}, 10);
  EXPECT_TRUE(BitIdentical(baseline, lambda_zero));
}

TEST(EulerSamplerTest, MixedBatchRowsMatchTheirSingleMethodBatches) {
  AffineVelocityField field(kShape, -0.3f, 0.2f);
  at::Tensor noise = BatchNoise({7, 8}, 6, 4);
  auto vls = Vls(0.2, 3, {0, 2}, 1.5f);
  at::Tensor baseline = Sample(field, noise, {nullptr, nullptr}, 10);
  at::Tensor guided = Sample(field, noise, {vls.get(), vls.get()}, 10);
  at::Tensor mixed = Sample(field, noise, {nullptr, vls.get()}, 10);
  EXPECT_TRUE(BitIdentical(mixed[0], baseline[0]));
  EXPECT_TRUE(BitIdentical(mixed[1], guided[1]));
  // The guided row differs from the baseline exactly on the window and guided dims.
  for (int h = 0; h < 6; ++h) {
    for (int d = 0; d < 4; ++d) {
      const bool guided_entry = h < 3 && (d == 0 || d == 2);
      const float a = guided[1][h][d].item<float>();
      const float b = baseline[1][h][d].item<float>();
      if (guided_entry) {
        EXPECT_NE(a, b) << h << "," << d;
      } else {
        EXPECT_EQ(std::memcmp(&a, &b, sizeof(float)), 0) << h << "," << d;
      }
    }
  }
}

TEST(EulerSamplerTest, ReportsStepAndTimingStats) {
  AffineVelocityField field(kShape, 0.f, 1.f);
  auto vls = Vls(0.1, 2, {}, 1.0f);
  SamplerStats stats;
  Sample(field, torch::zeros({1, 6, 4}), {vls.get()}, 7, &stats);
  EXPECT_EQ(stats.steps, 7);
  EXPECT_GE(stats.loop_us, stats.expert_us);
  EXPECT_GE(stats.guidance_us, 0);
}

TEST(EulerSamplerTest, RejectsBadInputsWithInvalidArgument) {
  AffineVelocityField field(kShape, 0.f, 1.f);
  EulerSampler sampler(&field);
  auto wrong_shape = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 5, 4}), {nullptr}, 10);
  EXPECT_EQ(wrong_shape.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(wrong_shape.status().message().find("noise"), std::string::npos);
  auto wrong_rows = sampler.Sample(EmptyPrefix(2), torch::zeros({1, 6, 4}), {nullptr}, 10);
  EXPECT_NE(wrong_rows.status().message().find("prefix cache"), std::string::npos);
  auto wrong_guidance = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}), {}, 10);
  EXPECT_NE(wrong_guidance.status().message().find("guidance"), std::string::npos);
  auto zero_steps = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}), {nullptr}, 0);
  EXPECT_NE(zero_steps.status().message().find("num_steps"), std::string::npos);
  auto wrong_dtype = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}, torch::kDouble), {nullptr}, 10);
  EXPECT_NE(wrong_dtype.status().message().find("float32"), std::string::npos);
}

TEST(EulerSamplerTest, ExpertErrorNamesTheStep) {
  testing::FailingExpert expert(kShape, 3);
  EulerSampler sampler(&expert);
  auto result = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}), {nullptr}, 10);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInternal);
  EXPECT_EQ(result.status().message(), "step 3: expert exploded on purpose");
}

TEST(EulerSamplerTest, LibTorchExceptionBecomesStatus) {
  testing::ThrowingExpert expert(kShape);
  EulerSampler sampler(&expert);
  auto result = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}), {nullptr}, 10);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInternal);
  EXPECT_NE(result.status().message().find("shape mismatch deep inside LibTorch"), std::string::npos);
  EXPECT_EQ(result.status().message().find("Exception raised from"), std::string::npos)
      << "the C++ backtrace should be stripped";
}

}  // namespace
}  // namespace seam
