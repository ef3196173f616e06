#include "server/runtime/euler_sampler.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "server/guidance/rtc_guidance.h"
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
  return a.sizes() == b.sizes() && std::memcmp(a.contiguous().data_ptr<float>(), b.contiguous().data_ptr<float>(),
                                               static_cast<size_t>(a.numel()) * sizeof(float)) == 0;
}

at::Tensor Sample(const ActionExpert& expert, const at::Tensor& noise, const std::vector<const Guidance*>& guidance,
                  int steps, SamplerStats* stats = nullptr) {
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

std::unique_ptr<RtcGuidance> Rtc(bool jacobian, float tail_value, double beta = 5.0,
                                 PrefixSchedule schedule = PrefixSchedule::kOnes) {
  RtcOptions options;
  options.beta = beta;
  options.schedule = schedule;
  options.use_jacobian = jacobian;
  auto g = RtcGuidance::Create(options, kGeometry, std::vector<float>(4 * 3, tail_value), 4);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  return std::move(g).value();
}

TEST(EulerSamplerRtcTest, NoJacobianLoopMatchesHandComputation) {
  // v = 1, x0 = 1, N = 2, β = 5, Y = 2, W = 1 on the 4 tail rows:
  //   t = 1:   x̂0 = 0,        r = 2,            x = 1 − 0.5 + 0.5·5·2 = 5.5
  //   t = 0.5: x̂0 = 5.5 − 0.5, r = 2 − 5 = −3, w = 2, x = 5.5 − 0.5 + 0.5·2·(−3) = 2
  // Unguided entries are plain Euler: 1 − 1 = 0.
  AffineVelocityField field(kShape, 0.f, 1.f);
  auto rtc = Rtc(false, 2.0f);
  at::Tensor chunk = Sample(field, torch::ones({1, 6, 4}), {rtc.get()}, 2);
  for (int h = 0; h < 6; ++h) {
    for (int d = 0; d < 4; ++d) {
      const float expected = (h < 4 && d < 3) ? 2.0f : 0.0f;
      EXPECT_NEAR(chunk[0][h][d].item<float>(), expected, 1e-6) << h << "," << d;
    }
  }
}

TEST(EulerSamplerRtcTest, JacobianStepOnALinearFieldMatchesHandComputation) {
  // v = 0.5·x, so J_f = 0.5·I. N = 1 (t = 1, β = 5), x0 = 1, Y = 2: x̂0 = 0.5, r = 1.5,
  // g = r − 1·0.5·r = 0.75, x = 1 − 0.5 + 5·0.75 = 4.25 (without the Jacobian:
  // 0.5 + 5·1.5 = 8). Unguided entries: r = 0 and J_fᵀr = 0 there, so 0.5.
  AffineVelocityField field(kShape, 0.5f, 0.f);
  auto with = Rtc(true, 2.0f);
  auto without = Rtc(false, 2.0f);
  at::Tensor chunk = Sample(field, torch::ones({2, 6, 4}), {with.get(), without.get()}, 1);
  for (int h = 0; h < 6; ++h) {
    for (int d = 0; d < 4; ++d) {
      const bool guided = h < 4 && d < 3;
      EXPECT_NEAR(chunk[0][h][d].item<float>(), guided ? 4.25f : 0.5f, 1e-6) << h << "," << d;
      EXPECT_NEAR(chunk[1][h][d].item<float>(), guided ? 8.0f : 0.5f, 1e-6) << h << "," << d;
    }
  }
}

TEST(EulerSamplerRtcTest, MixedBatchRowsEqualEachRowRunAlone) {
  AffineVelocityField field(kShape, -0.3f, 0.2f);
  auto vls = Vls(0.2, 3, {0, 2}, 1.5f);
  auto rtc = Rtc(true, 0.7f, 5.0, PrefixSchedule::kExp);
  auto nojac = Rtc(false, -0.4f, 3.0, PrefixSchedule::kLinear);
  const std::vector<const Guidance*> methods = {nullptr, vls.get(), rtc.get(), nojac.get(), rtc.get()};
  const std::vector<uint64_t> seeds = {7, 8, 9, 10, 11};
  at::Tensor mixed = Sample(field, BatchNoise(seeds, 6, 4), methods, 10);
  for (size_t b = 0; b < methods.size(); ++b) {
    at::Tensor alone = Sample(field, BatchNoise({seeds[b]}, 6, 4), {methods[b]}, 10);
    EXPECT_TRUE(BitIdentical(mixed[static_cast<int64_t>(b)], alone[0])) << "row " << b;
  }
  at::Tensor baseline = Sample(field, BatchNoise({seeds[2]}, 6, 4), {nullptr}, 10);
  EXPECT_FALSE(BitIdentical(mixed[2], baseline[0])) << "RTC moved its row";
}

TEST(EulerSamplerRtcTest, OnlyJacobianRowsRunWithAutograd) {
  auto vls = Vls(0.2, 3, {}, 1.5f);
  auto rtc = Rtc(true, 0.7f);
  auto nojac = Rtc(false, 0.7f);
  {
    AffineVelocityField field(kShape, -0.3f, 0.2f);
    Sample(field, BatchNoise({1, 2, 3}, 6, 4), {nullptr, vls.get(), nojac.get()}, 4);
    ASSERT_EQ(field.calls().size(), 4u) << "one expert call per step for the whole batch";
    for (const auto& call : field.calls()) {
      EXPECT_EQ(call.batch, 3);
      EXPECT_TRUE(call.inference_mode);
      EXPECT_FALSE(call.records_graph);
    }
  }
  AffineVelocityField field(kShape, -0.3f, 0.2f);
  Sample(field, BatchNoise({1, 2, 3, 4}, 6, 4), {nullptr, rtc.get(), vls.get(), rtc.get()}, 4);
  ASSERT_EQ(field.calls().size(), 8u) << "an inference sub-batch and a gradient sub-batch per step";
  for (size_t i = 0; i < 8; i += 2) {
    EXPECT_EQ(field.calls()[i].batch, 2);
    EXPECT_TRUE(field.calls()[i].inference_mode);
    EXPECT_FALSE(field.calls()[i].records_graph);
    EXPECT_EQ(field.calls()[i + 1].batch, 2);
    EXPECT_FALSE(field.calls()[i + 1].inference_mode);
    EXPECT_TRUE(field.calls()[i + 1].records_graph);
  }
}

TEST(EulerSamplerRtcTest, BackwardPassCountsAsGuidanceTime) {
  AffineVelocityField field(kShape, -0.3f, 0.2f);
  auto rtc = Rtc(true, 0.7f);
  SamplerStats stats;
  Sample(field, BatchNoise({1}, 6, 4), {rtc.get()}, 5, &stats);
  EXPECT_EQ(stats.steps, 5);
  EXPECT_GT(stats.vjp_us + stats.guidance_us, 0);
  EXPECT_GE(stats.guidance_us, stats.vjp_us);
  EXPECT_GE(stats.loop_us, stats.expert_us + stats.guidance_us);
  SamplerStats plain;
  Sample(field, BatchNoise({1}, 6, 4), {nullptr}, 5, &plain);
  EXPECT_EQ(plain.vjp_us, 0);
  EXPECT_EQ(plain.guidance_us, 0);
}

TEST(EulerSamplerRtcTest, ExpertErrorInTheGradientSubBatchNamesTheStep) {
  testing::FailingExpert expert(kShape, 3);
  auto rtc = Rtc(true, 0.7f);
  EulerSampler sampler(&expert);
  auto result = sampler.Sample(EmptyPrefix(1), torch::zeros({1, 6, 4}), {rtc.get()}, 10);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().message(), "step 3: expert exploded on purpose");
}

}  // namespace
}  // namespace seam
