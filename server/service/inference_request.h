// InferenceRequest: a validated Infer call as plain C++ values, the boundary type between
// the gRPC layer (which builds it) and the engine (which runs it). No proto, no tensors.
//
// Contract
// - Produced only by ValidateInferRequest, so every field is in range: shapes match the
//   bundle, values are finite, guidance parameters are valid, dims are resolved.
// - `observation` holds views into the InferRequest proto's bytes; the proto must outlive
//   this struct (the gRPC callback API keeps it alive until the call is finished).
// - Units: `tail` is in robot units (the wire's), [tail_rows, real_action_dim].
// Thread-safety: a value type.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/preprocess/observation_preprocessor.h"

namespace seam {

enum class GuidanceKind { kNone, kSeam };

// Request method names as they appear in metrics, logs and benchmarks.
const char* GuidanceKindName(GuidanceKind kind);

struct GuidanceRequest {
  GuidanceKind method = GuidanceKind::kSeam;
  double lambda = 0.1;
  int window = 20;
  std::vector<int> dims;  // resolved real dims; empty = all
  std::string dims_spec = "all";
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
  std::optional<uint64_t> seed;     // absent: the server draws one
  std::vector<float> initial_noise;  // empty or [horizon * action_dim]
  int num_steps = 10;
  std::string request_id;
};

}  // namespace seam
