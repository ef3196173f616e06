// InferenceRequest: a validated Infer call as plain C++ values, the boundary type between
// the gRPC layer (which builds it) and the engine (which runs it). No proto, no tensors.
//
// Contract
// - Produced only by ValidateInferRequest, so every field is in range: shapes match the
//   bundle, values are finite, guidance parameters are valid, dims are resolved.
// - `observation` holds views into the InferRequest proto's bytes; the proto must outlive
//   this struct (the gRPC callback API keeps it alive until the call is finished).
// - Units: `tail` is in robot units (the wire's), [tail_rows, real_action_dim]; its row 0
//   is the new chunk's row 0 (the observation's step).
// - inference_delay d (asynchronous execution): the new chunk's first d rows will not be
//   executed. 0 ≤ d ≤ horizon here; the engine's caller also checks d ≤ the tail's rows
//   once it knows the tail (a session's tail is only known after the session lookup).
// Thread-safety: a value type.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/guidance/prefix_weights.h"
#include "server/guidance/vls_guidance.h"
#include "server/preprocess/observation_preprocessor.h"

namespace seam {

enum class GuidanceKind { kNone, kSeam, kRtc, kRtcNoJacobian, kBid };

// Every method, in the order GetMetadata lists them.
inline constexpr GuidanceKind kAllGuidanceKinds[] = {GuidanceKind::kNone, GuidanceKind::kSeam, GuidanceKind::kRtc,
                                                     GuidanceKind::kRtcNoJacobian, GuidanceKind::kBid};

// Request method names as they appear in metrics, logs and benchmarks: "baseline",
// "seam", "rtc", "rtc-nojac", "bid".
const char* GuidanceKindName(GuidanceKind kind);
// The inverse of GuidanceKindName; nullopt for any other name.
std::optional<GuidanceKind> GuidanceKindFromName(std::string_view name);

struct GuidanceRequest {
  GuidanceKind method = GuidanceKind::kSeam;
  double lambda = 0.1;    // SEAM λ
  int window = 20;        // SEAM M
  std::vector<int> dims;  // resolved real dims; empty = all
  std::string dims_spec = "all";
  double beta = 5.0;                               // RTC β
  PrefixSchedule schedule = PrefixSchedule::kExp;  // RTC and BID prefix weights
  int num_candidates = 16;                         // BID n
  // SEAM's schedules (VlsOptions; the paper's: start 0, flat, linear, no gate).
  int window_start = 0;
  VlsRowProfile row_profile = VlsRowProfile::kFlat;
  double taper = 0.0;
  VlsTimeSchedule seam_schedule = VlsTimeSchedule::kLinear;
  int late_steps = 0;
  double gate = 0.0;
};

struct SessionRef {
  std::string session_id;
  uint64_t chunk_id = 0;
  int executed_actions = 0;
};

struct InferenceRequest {
  RawObservation observation;
  std::vector<float> tail;  // stateless mode; empty when none was sent
  int tail_rows = 0;
  std::optional<SessionRef> session;
  GuidanceRequest guidance;
  int inference_delay = 0;           // d
  std::optional<uint64_t> seed;      // absent: the server draws one
  std::vector<float> initial_noise;  // empty or [horizon * action_dim]
  int num_steps = 10;
  std::string request_id;
};

}  // namespace seam
