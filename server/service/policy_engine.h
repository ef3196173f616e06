// PolicyEngine: runs one validated request through the model: preprocess, prefix pass,
// guided Euler loop, unnormalize. The service's workers call it; the gRPC layer never
// touches tensors. This header is the service's side of the boundary: it is torch-free, and
// the LibTorch implementation (TorchPolicyEngine) lives in server/engine (seam_engine),
// which only the seam-server executable, the tools and the tests link.
//
// Contract
// - RunBatch() runs several requests as one batch: one prefix pass over all their
//   observations and one denoising loop per distinct num_steps (BID rows sample their
//   candidates as their own batch). Each row keeps its own observation, method, tail,
//   seed, noise and deadline, and its result is what Run() gives that row alone (within
//   float rounding: BLAS kernels may differ with the batch size). One row's error
//   (bad JPEG, expired deadline) fails that row only; results come back in row order.
//   Timings of batched rows are the batch's (prefix_us and denoise_us are shared);
//   EngineTimings::batch_size says how many rows shared the prefix pass.
// - Run() is RunBatch() with one row.
// - Workers call the engine concurrently only when the service runs several; the model's
//   threads are the scarce resource, so parallelism comes from batching and replicas.
// - A row's `keep_going` is polled before the prefix pass, between the prefix pass and
//   the loop, between Euler steps and after the loop; a non-OK status (deadline passed,
//   client cancelled) stops that row's work and is returned as is. A loop shared by
//   several rows stops at the first step where none of them is wanted, so an abandoned
//   request frees the worker within one step. No result is produced late.
// - `prior` is the previous chunk's unexecuted tail in the model's normalized space
//   (from the request's tail or the session), row 0 at the new chunk's row 0; absent
//   means no method has anything to join: every method but the baseline is skipped (the
//   plain policy runs, one sample) and the caller says why.
// - Methods: SEAM and RTC guide the loop; BID samples num_candidates chunks as one batch
//   and returns the most coherent one (GuidanceOutcome.chosen_candidate). BID has no
//   weak model for its forward contrast, so `skipped_reason` says that part was skipped
//   while `applied` is BID.
// - The request's inference_delay must not exceed the prior's rows (INVALID_ARGUMENT,
//   naming inference_delay); the outcome reports the d a method applied (0 otherwise).
// - Errors: INVALID_ARGUMENT for observation content that only decoding reveals (bad
//   JPEG, prompt over the token budget), INTERNAL for model failures; never throws.
// - WarmUp(batch_sizes) runs whole synthetic requests at those batch sizes so the first
//   real ones cost what later ones do; an engine with nothing to warm returns OK.
// - An EngineFactory builds the engine from an EngineConfig (SeamServer::Start calls it
//   once the ports are bound): it loads the bundle and refuses what it cannot serve, with
//   the loader's message. server/engine/engine_loader.h has the LibTorch one.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/engine/engine_options.h"
#include "server/runtime/bundle_load_options.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/inference_request.h"

namespace seam {

struct TailPrior {
  std::vector<float> normalized;  // [rows, real_action_dim]
  int rows = 0;
};

struct GuidanceOutcome {
  GuidanceKind requested = GuidanceKind::kNone;
  GuidanceKind applied = GuidanceKind::kNone;
  std::string skipped_reason;  // why the method (or, for BID, its forward contrast) was skipped
  double lambda = 0.0;
  int window = 0;            // effective M
  std::vector<int> dims;     // guided (RTC) or scored (BID) real dims
  double beta = 0.0;         // RTC β
  std::string schedule;      // SEAM "linear"; RTC / BID prefix-weight schedule
  int inference_delay = 0;   // the d the applied method used
  int num_candidates = 0;    // BID n
  int chosen_candidate = 0;  // BID: index of the returned candidate
  // SEAM's schedules as applied (schedule above holds its time schedule).
  std::string row_profile;
  double taper = 0.0;
  int window_start = 0;
  double gate = 0.0;
  int late_steps = 0;
};

struct EngineTimings {
  int64_t preprocess_us = 0;
  int64_t prefix_us = 0;
  int64_t denoise_us = 0;
  int64_t guidance_us = 0;
  int batch_size = 1;  // rows that shared the prefix pass
};

struct EngineResult {
  std::vector<float> actions;     // robot units, [horizon, real_action_dim]
  std::vector<float> normalized;  // the same chunk in normalized units, for sessions
  uint64_t seed = 0;
  int num_steps = 0;
  GuidanceOutcome guidance;
  EngineTimings timings;
};

// One row of a batch; the pointers are not owned and must outlive RunBatch.
struct EngineRow {
  const InferenceRequest* request = nullptr;
  const std::optional<TailPrior>* prior = nullptr;
  std::function<Status()> keep_going;
};

class PolicyEngine {
 public:
  virtual ~PolicyEngine() = default;
  virtual const BundleManifest& manifest() const = 0;
  virtual std::vector<Result<EngineResult>> RunBatch(const std::vector<EngineRow>& rows) = 0;
  virtual Status WarmUp(const std::vector<int>& /*batch_sizes*/) { return Status::Ok(); }

  Result<EngineResult> Run(const InferenceRequest& request, const std::optional<TailPrior>& prior,
                           std::function<Status()> keep_going) {
    std::vector<Result<EngineResult>> results = RunBatch({EngineRow{&request, &prior, std::move(keep_going)}});
    return std::move(results.front());
  }
};

// What the server asks of its engine: the bundle, how to load it and how to run it. Plain
// values; ServerOptions holds one and seam-server's flags are bound to its fields.
struct EngineConfig {
  std::string model_dir;
  BundleLoadOptions load;
  EngineOptions engine;
};

using EngineFactory = std::function<Result<std::unique_ptr<PolicyEngine>>(const EngineConfig&)>;

}  // namespace seam
