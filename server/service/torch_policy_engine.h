// TorchPolicyEngine: the PolicyEngine over a loaded ModelBundle (LibTorch runtime).
//
// Contract: see policy_engine.h. Per request it decodes and resizes the images, builds
// the π0.5 prompt (discretized state when the bundle says so), runs prefix.pt once, then
// the Euler loop with the row's guidance, and unnormalizes the chunk's real dims with the
// bundle's quantile stats. Noise: the request's initial noise, else RowNoise(seed), with a
// seed drawn by the server when none was given (and reported back).
// Thread-safety: Run may be called from several workers; the bundle and preprocessor are
// immutable, and LibTorch modules support concurrent inference.
#pragma once

#include <memory>

#include "server/preprocess/observation_preprocessor.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/model_bundle.h"
#include "server/service/policy_engine.h"

namespace seam {

class TorchPolicyEngine final : public PolicyEngine {
 public:
  // Needs a bundle with prefix.pt; builds the tokenizer the manifest names.
  static Result<std::unique_ptr<TorchPolicyEngine>> Create(std::unique_ptr<ModelBundle> bundle);

  const BundleManifest& manifest() const override { return bundle_->manifest(); }
  Result<EngineResult> Run(const InferenceRequest& request, const std::optional<TailPrior>& prior,
                           const std::function<Status()>& keep_going) override;

 private:
  TorchPolicyEngine(std::unique_ptr<ModelBundle> bundle, std::unique_ptr<ObservationPreprocessor> preprocessor,
                    QuantileNormalizer action_normalizer)
      : bundle_(std::move(bundle)),
        preprocessor_(std::move(preprocessor)),
        action_normalizer_(std::move(action_normalizer)),
        sampler_(&bundle_->expert()) {}

  std::unique_ptr<ModelBundle> bundle_;
  std::unique_ptr<ObservationPreprocessor> preprocessor_;
  QuantileNormalizer action_normalizer_;
  EulerSampler sampler_;
};

}  // namespace seam
