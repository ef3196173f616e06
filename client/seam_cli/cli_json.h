// seam-cli's JSON formats: observation and tail files in; responses, metadata and the model
// repository's state out.
//
// Contract
// - Observation file (robot units; every key but "prompt" optional; unknown keys are an
//   error so typos do not pass silently):
//     {"prompt": "pick up the cube",
//      "state": [0.1, -0.2, ...],                         float32 [state_dim]
//      "images": [
//        {"camera": "base_0_rgb", "file": "img.png"},     a PNG or JPEG, sent as `encoded`
//        {"camera": "left_wrist_0_rgb", "width": 224, "height": 224,
//         "rgb_base64": "..."}]}                          raw RGB bytes, sent as `pixels`
//   Relative "file" paths are taken from the observation file's directory.
// - Tail file: a 2-D array [[...], ...] of L rows, or an object with such an "actions"
//   array (what `seam-cli infer` prints), of which the first `skip_rows` rows (the ones
//   the robot executed) are dropped. Sent as float32 [L − skip_rows, dims].
// - Output: the Infer response (with the model and version that answered), the metadata,
//   and ModelControl's replies for `seam-cli models` (below).
// - Errors are INVALID_ARGUMENT naming the path inside the JSON ("images[1].width") or
//   the file; NOT_FOUND for a file that cannot be read.
// Thread-safety: pure functions (file reads aside). Nothing blocks beyond file reads.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "seam/v1/model_control.pb.h"
#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam {

// Standard-alphabet base64 (RFC 4648), padding optional, whitespace ignored.
Result<std::string> Base64Decode(std::string_view text, std::string_view field);
std::string Base64Encode(std::string_view bytes);

// The whole file; NOT_FOUND naming it when it cannot be opened.
Result<std::string> ReadFileBytes(const std::string& path);
// The file parsed as JSON; INVALID_ARGUMENT with the parser's position on bad JSON.
Result<nlohmann::json> ReadJsonFile(const std::string& path);

// `base_dir` resolves relative image paths ("" = the working directory).
Result<seam::v1::Observation> ObservationFromJson(const nlohmann::json& json, const std::string& base_dir);

Result<seam::v1::Tensor> TailFromJson(const nlohmann::json& json, int skip_rows);

// A method's name from proto/guidance_methods.h ("baseline", "seam", "rtc", ...), "default"
// for UNSPECIFIED and unknown values.
std::string_view GuidanceMethodName(seam::v1::GuidanceMethod method);
// What `seam-cli infer --method` takes: "baseline" (or "none"), "seam", "seam-paper" or
// "default" (unspecified); INVALID_ARGUMENT listing them otherwise.
Result<seam::v1::GuidanceMethod> ParseGuidanceMethod(std::string_view name);
// The names ParseGuidanceMethod takes, "default" last (for --help and CLI11's check).
std::vector<std::string> CliGuidanceMethodNames();

// The response with actions as a [H][D] array; `client_round_trip_us` is what the caller
// measured around the call.
Result<nlohmann::json> ResponseToJson(const seam::v1::InferResponse& response, int64_t client_round_trip_us);

// The metadata as protobuf's canonical JSON (proto field names, defaults included).
Result<nlohmann::json> MetadataToJson(const seam::v1::ModelMetadata& metadata);

// `seam-cli models`' output (ModelControl). Written by hand rather than by protobuf's JSON
// printer, which spells int64 fields as strings: byte counts and versions are numbers here.
// "LOADING", "READY", "FAILED", "UNLOADING"; "UNSPECIFIED" for 0 and unknown values.
std::string_view ModelVersionStateName(seam::v1::ModelVersionState state);
// {"model_name", "version", "state", "is_default", "labels": [...], "message",
//  "estimated_bytes", "path"}.
nlohmann::json ModelVersionStatusToJson(const seam::v1::ModelVersionStatus& status);
// {"models": [status...] (in the server's order),
//  "budget": {"memory_budget_bytes" (0 = no budget), "memory_used_bytes",
//             "memory_free_bytes" (null without a budget; negative when over it)}}.
nlohmann::json ListModelsToJson(const seam::v1::ListModelsResponse& response);
// {"models": [status...], "skipped": ["what the scan did not take, and why", ...]}.
nlohmann::json ReloadRepositoryToJson(const seam::v1::ReloadRepositoryResponse& response);

}  // namespace seam
