// RTC through the real TorchScript expert (the tiny bundle): the vector-Jacobian product
// against finite differences, the sampler's RTC step against a finite-difference
// prediction, inference-mode prefix caches, and mixed batches against single rows.
#include <cmath>

#include <c10/core/InferenceMode.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "server/guidance/rtc_guidance.h"
#include "server/guidance/vls_guidance.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/model_bundle.h"
#include "server/runtime/row_noise.h"
#include "tests/integration/test_data.h"

namespace seam {
namespace {

using testing::TestDataPath;

class RtcSamplerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto bundle = ModelBundle::Load(TestDataPath("tiny"));
    ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
    bundle_ = std::move(bundle).value().release();
  }
  static void TearDownTestSuite() { delete bundle_; }

  static const ActionExpert& expert() { return bundle_->expert(); }
  static const BundleManifest& manifest() { return bundle_->manifest(); }

  // As the engine makes it: prefix.pt under InferenceMode, so its tensors are inference
  // tensors.
  static PrefixCache EncodedPrefix() {
    c10::InferenceMode inference_mode;
    auto cache = bundle_->prefix_encoder()->Encode(bundle_->ZeroObservation(1));
    EXPECT_TRUE(cache.ok()) << cache.status().ToString();
    return *cache;
  }

  static at::Tensor VelocityAt(const at::Tensor& x, double t, const PrefixCache& prefix) {
    c10::InferenceMode inference_mode;
    auto v = expert().Velocity(x, torch::full({x.size(0)}, t), prefix);
    EXPECT_TRUE(v.ok()) << v.status().ToString();
    return v.ok() ? v->clone() : at::Tensor();
  }

  // Σ c·(f(x + εu) − f(x − εu)) / 2ε = cᵀ·J_f·u = (J_fᵀ·c)·u, central differences.
  static double DirectionalVjp(const at::Tensor& x, double t, const PrefixCache& prefix, const at::Tensor& c,
                               const at::Tensor& u, double eps) {
    const at::Tensor plus = VelocityAt(x + eps * u, t, prefix);
    const at::Tensor minus = VelocityAt(x - eps * u, t, prefix);
    return (c * (plus - minus)).sum().item<double>() / (2 * eps);
  }

  // The prior a previous chunk would give: a smooth tail over the real dims.
  static std::vector<float> Tail(int rows, float phase) {
    std::vector<float> tail(static_cast<size_t>(rows * manifest().real_action_dim));
    for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.6f * std::sin(0.07f * static_cast<float>(i) + phase);
    return tail;
  }

  static ModelBundle* bundle_;
};

ModelBundle* RtcSamplerTest::bundle_ = nullptr;

TEST_F(RtcSamplerTest, PullbackMatchesFiniteDifferences) {
  const PrefixCache prefix = EncodedPrefix();
  const at::Tensor x = RowNoise(3, manifest().horizon, manifest().action_dim).unsqueeze(0);
  const double t = 0.7;
  auto recorded = expert().VelocityWithPullback(x, torch::full({1}, t),
                                                PrefixForAutograd(prefix, torch::zeros({1}, torch::kInt64)));
  ASSERT_TRUE(recorded.ok()) << recorded.status().ToString();
  EXPECT_TRUE(torch::allclose(recorded->velocity, VelocityAt(x, t, prefix), 1e-5, 1e-6))
      << "the recorded forward is the inference forward";
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(11);
  const at::Tensor c = torch::randn(x.sizes(), generator);
  auto product = recorded->pullback(c);
  ASSERT_TRUE(product.ok()) << product.status().ToString();
  const double scale = product->norm().item<double>();
  ASSERT_GT(scale, 1e-3) << "a nontrivial Jacobian";
  for (int k = 0; k < 6; ++k) {
    const at::Tensor u = torch::randn(x.sizes(), generator);
    const double analytic = (*product * u).sum().item<double>();
    const double numeric = DirectionalVjp(x, t, prefix, c, u, 3e-3);
    EXPECT_NEAR(analytic, numeric, 2e-3 * scale) << "direction " << k;
  }
}

TEST_F(RtcSamplerTest, InferenceModeCacheCannotBeSavedForBackwardButItsCopyCan) {
  const PrefixCache prefix = EncodedPrefix();
  ASSERT_TRUE(prefix.keys.is_inference());
  const at::Tensor x = RowNoise(4, manifest().horizon, manifest().action_dim).unsqueeze(0);
  auto direct = expert().VelocityWithPullback(x, torch::full({1}, 0.5), prefix);
  ASSERT_FALSE(direct.ok()) << "LibTorch refuses to save inference tensors for backward";
  EXPECT_NE(direct.status().message().find("Inference tensors cannot be saved for backward"), std::string::npos)
      << direct.status().message();
  const PrefixCache copy = PrefixForAutograd(prefix, torch::zeros({1}, torch::kInt64));
  EXPECT_FALSE(copy.keys.is_inference());
  EXPECT_TRUE(torch::equal(copy.keys, prefix.keys));
  EXPECT_TRUE(expert().VelocityWithPullback(x, torch::full({1}, 0.5), copy).ok());
}

TEST_F(RtcSamplerTest, OneRtcStepMatchesTheFiniteDifferencePrediction) {
  // N = 1 from t = 1: chunk = x − v + β·g with g = r − J_fᵀ·r and r = W ⊙ (Y − (x − v)), so
  // (chunk_rtc − chunk_baseline)/β = g, which finite differences predict direction by
  // direction. The no-Jacobian variant gives g = r exactly.
  const PrefixCache prefix = EncodedPrefix();
  const int horizon = manifest().horizon, action_dim = manifest().action_dim;
  const int tail_rows = horizon - manifest().default_execute_steps;
  const at::Tensor x = RowNoise(5, horizon, action_dim).unsqueeze(0);
  RtcOptions options;
  options.beta = 5.0;
  auto rtc = RtcGuidance::Create(options, manifest().geometry(), Tail(tail_rows, 0.3f), tail_rows);
  options.use_jacobian = false;
  auto nojac = RtcGuidance::Create(options, manifest().geometry(), Tail(tail_rows, 0.3f), tail_rows);
  ASSERT_TRUE(rtc.ok() && nojac.ok());
  EulerSampler sampler(&expert());
  auto baseline = sampler.Sample(prefix, x, {nullptr}, 1);
  auto with = sampler.Sample(prefix, x, {rtc->get()}, 1);
  auto without = sampler.Sample(prefix, x, {nojac->get()}, 1);
  ASSERT_TRUE(baseline.ok() && with.ok() && without.ok()) << with.status().ToString();
  const at::Tensor g = (*with - *baseline) / options.beta;

  // r from the baseline's velocity, as the guidance computes it.
  const at::Tensor v = VelocityAt(x, 1.0, prefix);
  at::Tensor r = torch::zeros_like(x);
  const auto& w = (*rtc)->weights();
  const auto& y = (*rtc)->target();
  const int real_dims = manifest().real_action_dim;
  for (int h = 0; h < tail_rows; ++h) {
    for (int d = 0; d < real_dims; ++d) {
      const float estimate = x[0][h][d].item<float>() - v[0][h][d].item<float>();
      r[0][h][d] = w[static_cast<size_t>(h)] * (y[static_cast<size_t>(h * real_dims + d)] - estimate);
    }
  }
  EXPECT_TRUE(torch::allclose((*without - *baseline) / options.beta, r, 1e-4, 1e-5));
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(12);
  const double scale = g.norm().item<double>();
  const double jacobian_part = (g - r).norm().item<double>();
  EXPECT_GT(jacobian_part, 0.05 * r.norm().item<double>()) << "the Jacobian term matters on this model";
  for (int k = 0; k < 6; ++k) {
    const at::Tensor u = torch::randn(x.sizes(), generator);
    const double predicted = (r * u).sum().item<double>() - 1.0 * DirectionalVjp(x, 1.0, prefix, r, u, 3e-3);
    EXPECT_NEAR((g * u).sum().item<double>(), predicted, 3e-3 * scale) << "direction " << k;
  }
}

TEST_F(RtcSamplerTest, MixedBatchRowsEqualEachRowRunAlone) {
  const int horizon = manifest().horizon, action_dim = manifest().action_dim;
  const int tail_rows = horizon - manifest().default_execute_steps;
  PrefixCache prefix;
  {
    c10::InferenceMode inference_mode;
    prefix = bundle_->SyntheticPrefixCache(4, 21);
  }
  auto vls = VlsGuidance::Create({0.2, 10, {}, 2}, manifest().geometry(), Tail(tail_rows, 0.1f), tail_rows);
  RtcOptions options;
  options.inference_delay = 3;
  auto rtc = RtcGuidance::Create(options, manifest().geometry(), Tail(tail_rows, 0.2f), tail_rows);
  options.use_jacobian = false;
  options.schedule = PrefixSchedule::kLinear;
  auto nojac = RtcGuidance::Create(options, manifest().geometry(), Tail(tail_rows, 0.4f), tail_rows);
  ASSERT_TRUE(vls.ok() && rtc.ok() && nojac.ok());
  const std::vector<const Guidance*> methods = {rtc->get(), nullptr, nojac->get(), vls->get()};
  const std::vector<uint64_t> seeds = {31, 32, 33, 34};
  EulerSampler sampler(&expert());
  auto mixed = sampler.Sample(prefix, BatchNoise(seeds, horizon, action_dim), methods, 3);
  ASSERT_TRUE(mixed.ok()) << mixed.status().ToString();
  for (int64_t b = 0; b < 4; ++b) {
    const at::Tensor rows = torch::tensor({b}, torch::kInt64);
    PrefixCache one{prefix.keys.index_select(1, rows), prefix.values.index_select(1, rows),
                    prefix.mask.index_select(0, rows)};
    auto alone = sampler.Sample(one, BatchNoise({seeds[static_cast<size_t>(b)]}, horizon, action_dim),
                                {methods[static_cast<size_t>(b)]}, 3);
    ASSERT_TRUE(alone.ok()) << alone.status().ToString();
    EXPECT_LT(((*mixed)[b] - (*alone)[0]).abs().max().item<double>(), 1e-5) << "row " << b;
  }
}

}  // namespace
}  // namespace seam
