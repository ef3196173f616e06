// ValidateInferRequest: checks a seam.v1.InferRequest against the loaded bundle and turns
// it into an InferenceRequest, before anything is queued.
//
// Contract
// - Cheap and model-free (no decoding, no tensors): it runs on the gRPC handler thread,
//   so bad requests are refused at once without taking a queue slot.
// - Every error is INVALID_ARGUMENT with a message that names the proto field and says
//   what was expected, e.g. "previous_tail: shape [40, 6] does not match [L, 7] ...".
// - Fills defaults from ServiceDefaults (method, λ, M, dims, β, schedule, n, N) for
//   fields left unset. Ranges: λ in [0, 0.5], M in [1, H], β > 0 finite, n in [1, 64],
//   N in [1, max_num_steps], inference_delay in [0, H] and, with a previous_tail, at most
//   its rows. schedule: SEAM takes "linear", "quadratic" or "late"; RTC and BID take "exp"
//   (default), "linear", "ones", "zeros"; the baseline accepts any of those names. SEAM's
//   row_profile, taper, window_start, gate and late_steps are checked as VlsOptions are
//   (errors name guidance.FIELD); GUIDANCE_METHOD_SEAM_PAPER is SEAM whose unset fields
//   take PaperSeamDefaults instead of the server's.
//   guidance.dims may not name a dim twice. A tensor's dims are each in [1, 2^24] and
//   its element count at most 2^32 (checked before any multiplication can wrap).
//   initial_noise is in the model's normalized space: each value within
//   ±kMaxNormalizedMagnitude.
// - NormalizePreviousTail: the tail into the model's space, row by row, and the same bound
//   on every normalized value, so a finite but absurd tail (3e38 with identity stats) is
//   refused naming previous_tail[row][dim] instead of failing later on the chunk.
// Thread-safety: pure function of its inputs.
#pragma once

#include <algorithm>

#include <string>
#include <vector>

#include "common/status.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/inference_request.h"
#include "seam/v1/policy.pb.h"

namespace seam {

struct ServiceDefaults {
  GuidanceKind method = GuidanceKind::kSeam;
  double lambda = 0.1;
  // M. kAutoWindow: the paper's 20, capped at the bundle's horizon (LIBERO bundles have
  // H = 10), resolved by ResolveAutoWindow when the engine is attached.
  static constexpr int kAutoWindow = 0;
  static constexpr int kPaperWindow = 20;
  int window = kAutoWindow;
  std::string dims = "all";
  double beta = 5.0;                               // RTC β, the paper's setting
  PrefixSchedule schedule = PrefixSchedule::kExp;  // RTC / BID prefix weights
  int num_candidates = 16;                         // BID n
  int max_num_steps = 128;                         // a request may not ask for more Euler steps than this
  // SEAM's schedules (--seam-window-start, --seam-profile, --seam-taper, --seam-schedule,
  // --seam-late-steps, --seam-gate); the member initializers are the paper's setting.
  int window_start = 0;
  VlsRowProfile row_profile = VlsRowProfile::kFlat;
  double taper = 0.0;
  VlsTimeSchedule seam_schedule = VlsTimeSchedule::kLinear;
  int late_steps = 0;
  double gate = 0.0;
};

// The seed paper's SEAM setting (λ 0.1, M 20 capped at H, all dims, flat rows, the linear
// schedule, no gate), for GUIDANCE_METHOD_SEAM_PAPER and --default-method seam-paper; the
// other methods' fields are taken from `base`.
ServiceDefaults PaperSeamDefaults(const ServiceDefaults& base);
// SEAM's setting recommended by the bifurcation benchmark (docs/methods.md): what the
// server's SEAM uses unless its flags say otherwise.
ServiceDefaults RecommendedSeamDefaults(const ServiceDefaults& base);

// The window to use for the bundle: `window` itself unless it is kAutoWindow.
inline int ResolveAutoWindow(int window, int horizon) {
  return window == ServiceDefaults::kAutoWindow ? std::min(ServiceDefaults::kPaperWindow, horizon) : window;
}

// The defaults themselves, checked once at startup against the bundle: errors name the
// seam-server flag (--lambda, --window, --dims, --rtc-beta, --bid-candidates).
Status ValidateServiceDefaults(const ServiceDefaults& defaults, const BundleManifest& manifest);

Result<InferenceRequest> ValidateInferRequest(const seam::v1::InferRequest& request, const BundleManifest& manifest,
                                              const ServiceDefaults& defaults);

// The largest magnitude an input may have in the model's normalized space, where the
// bundle's q01..q99 is [-1, 1] and the initial noise is standard normal. No robot comes
// near it; a value far beyond it (up to the float32 limit) overflows the model's float32
// arithmetic, and the request is refused naming the input instead.
inline constexpr float kMaxNormalizedMagnitude = 1e6f;

// A validated previous_tail, `rows` x actions.dims() in robot units, in the model's
// normalized space (QuantileNormalizer::Normalize row by row). INVALID_ARGUMENT naming
// previous_tail[row][dim] when a value normalizes to a non-finite value or beyond
// ±kMaxNormalizedMagnitude.
Result<std::vector<float>> NormalizePreviousTail(const std::vector<float>& tail, int rows,
                                                 const QuantileNormalizer& actions);

}  // namespace seam
