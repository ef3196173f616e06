// The frames seam-server sends on an openpi connection, as msgpack bytes: the metadata frame
// sent first, and the result map answering each observation (docs/openpi.md).
//
// Contract
// - EncodeOpenpiMetadata: a map with "model_name", "model_version", "horizon" (H),
//   "action_dim" (the robot's real dims), "execute_steps" (K on this connection),
//   "num_steps", "methods" (names), "default_method", "robot_profile",
//   "observation_keys" ({key: {"shape", "dtype", "required"}}; images' -1 dims mean "any
//   size"), "server" and "protocol": "openpi".
// - EncodeOpenpiResult: "actions" as openpi's msgpack_numpy array (a map with byte-string
//   keys __ndarray__, data, dtype "<f4", shape [H, real_action_dim]) in robot units;
//   "server_timing": {"infer_ms", and "prev_total_ms" when given}; "chunk_id"; "seam": the
//   guidance report (requested, applied, skipped_reason, lambda, window, episode).
// Thread-safety: pure functions.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "seam/v1/policy.pb.h"
#include "server/openpi/openpi_observation.h"

namespace seam {

struct OpenpiMetadataInfo {
  const seam::v1::ModelMetadata* model = nullptr;
  const std::vector<OpenpiKey>* keys = nullptr;
  std::string robot_profile;
  std::string default_method;
  int execute_steps = 0;
};

std::string EncodeOpenpiMetadata(const OpenpiMetadataInfo& info);

struct OpenpiResultTiming {
  double infer_ms = 0.0;
  std::optional<double> prev_total_ms;
};

// `episode`: why this chunk was (or was not) joined to the previous one, e.g. "continue"
// or "the prompt changed".
std::string EncodeOpenpiResult(const seam::v1::InferResponse& response, const OpenpiResultTiming& timing,
                               const std::string& episode);

// The name openpi clients and the URI use for a method ("seam", "baseline", ...).
const char* OpenpiMethodName(seam::v1::GuidanceMethod method);

}  // namespace seam
