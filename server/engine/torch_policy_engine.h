// TorchPolicyEngine: the PolicyEngine over a loaded ModelBundle (LibTorch runtime). It lives in
// seam_engine, apart from the gRPC service, which sees it only as a PolicyEngine.
//
// Contract: see policy_engine.h. Per row it decodes and resizes the images, builds
// the π0.5 prompt (discretized state when the bundle says so), runs prefix.pt once, then
// the Euler loop with the row's guidance, and unnormalizes the chunk's real dims with the
// bundle's quantile stats.
// Batching: the rows' observations are gathered into one prefix pass (a single row is
// viewed in place, without a copy); loop rows with the same N share one Euler loop over
// their cache rows (the whole cache when that is every row, else an index_select copy);
// per-row guidance keeps each row's own method (euler_sampler.h). Noise: the request's initial noise, else
// RowNoise(seed), with a seed drawn by the server when none was given (and reported back). Methods:
// - SEAM (VlsGuidance) and RTC (RtcGuidance, both variants) are the row's guidance in one
//   loop. RTC with the Jacobian runs its row with autograd over a copy of the prefix
//   cache made outside inference mode (euler_sampler.h: 6 MB for pi05-small, 36 MB for
//   pi05, once per request), plus a backward pass per step.
// - BID (BidSelector): n candidates in ONE batch of n rows over the prefix cache expanded
//   to n rows (a stride-0 view: no copy). Candidate 0 uses the request's noise; candidate
//   j ≥ 1 uses RowNoise(BidSelector::CandidateSeed(seed, j)), where seed is the request's
//   (or the drawn) seed, reported back, so a request with a seed is reproducible. The
//   candidates are scored by backward coherence against the prior with the RTC weights
//   and the best is returned; its index is GuidanceOutcome.chosen_candidate. The scoring
//   counts as guidance time. No weak model is configured, so there is no forward
//   contrast; the outcome's skipped_reason says so.
// Thread-safety: RunBatch may be called from several workers; the bundle and preprocessor are
// immutable, and LibTorch modules support concurrent inference.
#pragma once

#include <memory>

#include "server/preprocess/observation_preprocessor.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/runtime/device_loop.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/model_bundle.h"
#include "server/service/policy_engine.h"

namespace seam {

class TorchPolicyEngine final : public PolicyEngine {
 public:
  // Needs a bundle with prefix.pt; builds the tokenizer the manifest names. Also warms up
  // the expert's autograd path (two forward + backward passes at batch 1), so the first
  // RTC request does not pay TorchScript's re-specialisation; a bundle whose expert cannot
  // be differentiated is refused here.
  static Result<std::unique_ptr<TorchPolicyEngine>> Create(std::unique_ptr<ModelBundle> bundle,
                                                           EngineOptions options = {});

  const BundleManifest& manifest() const override { return bundle_->manifest(); }
  std::vector<Result<EngineResult>> RunBatch(const std::vector<EngineRow>& rows) override;

  // Runs whole synthetic requests (every camera, a prompt, SEAM with a tail) at each batch
  // size in `batch_sizes`, twice each, so TorchScript's profiling executor has specialised
  // the graphs for those shapes before the server says SERVING: the first real requests at
  // those sizes then cost what later ones do. Errors are the model's.
  Status WarmUp(const std::vector<int>& batch_sizes) override;

 private:
  TorchPolicyEngine(std::unique_ptr<ModelBundle> bundle, std::unique_ptr<ObservationPreprocessor> preprocessor,
                    QuantileNormalizer action_normalizer, int max_prefix_rows, bool device_loop, bool cuda_graphs)
      : max_prefix_rows_(max_prefix_rows),
        bundle_(std::move(bundle)),
        preprocessor_(std::move(preprocessor)),
        action_normalizer_(std::move(action_normalizer)),
        sampler_(&bundle_->expert()) {
    if (device_loop)
      device_sampler_ = std::make_unique<DeviceLoopSampler>(&bundle_->expert(), DeviceLoopOptions{cuda_graphs});
  }

  const int max_prefix_rows_;  // resolved: >= 1
  std::unique_ptr<ModelBundle> bundle_;
  std::unique_ptr<ObservationPreprocessor> preprocessor_;
  QuantileNormalizer action_normalizer_;
  EulerSampler sampler_;
  std::unique_ptr<DeviceLoopSampler> device_sampler_;  // null: every loop runs in sampler_
};

}  // namespace seam
