// The frames seam-server sends on an openpi connection, from the service's messages: the
// metadata frame sent first, and the result map answering each observation, single or
// batched (docs/openpi.md). The wire layout is openpi_wire.h's; this file only fills it.
//
// Contract
// - EncodeOpenpiMetadata: OpenpiMetadataFrame from the model's metadata: "model_name",
//   "model_version", "horizon" (H), "action_dim" (the robot's real dims), "execute_steps"
//   (K on this connection), "num_steps", "methods" (names), "default_method",
//   "robot_profile", "observation_keys" ({key: {"shape", "dtype", "required"}}; images' -1
//   dims mean "any size"), "max_batch" (rows a batched frame may hold), "server" and
//   "protocol": "openpi".
// - EncodeOpenpiResult: "actions" float32 [H, real_action_dim] in robot units;
//   "server_timing": {"infer_ms", "prev_total_ms" when given, "model_batch"}; "chunk_id";
//   "seam": the guidance report (requested, applied, skipped_reason, lambda, window, episode).
// - EncodeOpenpiBatchResult: the same for B responses: "actions" [B, H, real_action_dim],
//   and "chunk_id", "server_timing.model_batch" and "seam" lists of B in row order. Every
//   response's actions must share one shape.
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
  int max_batch = 0;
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

// `responses` and `episodes` have one entry per row, in row order (the same count).
std::string EncodeOpenpiBatchResult(const std::vector<seam::v1::InferResponse>& responses,
                                    const std::vector<std::string>& episodes, const OpenpiResultTiming& timing);

// The name openpi clients and the URI use for a method ("seam", "baseline", ...).
const char* OpenpiMethodName(seam::v1::GuidanceMethod method);

}  // namespace seam
