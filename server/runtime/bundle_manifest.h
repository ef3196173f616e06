// BundleManifest: the parsed, validated manifest.json of a model bundle (format 1).
//
// Contract
// - model_export/BUNDLE_FORMAT.md is the specification; this is its C++ mirror.
// - ParseBundleManifest checks every field's presence, type and range, and the
//   cross-field rules (real dims within the padded width, dim groups within the real
//   dims, normalization stats of the right length). Every error message names the
//   field, e.g. "manifest field 'horizon' must be an integer in [1, 4096], got "ten"".
// - `example_prompts` (optional): task prompts the model was trained on, which clients use
//   for a default observation. Each must be a string that is not blank, and under the byte
//   tokenizer must fit max_tokens for every state (ByteTokenizerPromptBound); a
//   sentencepiece bundle's prompts are not tokenized here.
// - No LibTorch here: the service and tools can read a manifest without loading models.
// Thread-safety: plain value type.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance_inputs.h"

namespace seam {

inline constexpr int kSupportedManifestVersion = 1;

struct ModuleFile {
  std::string path;    // relative to the bundle directory
  std::string sha256;  // lower-case hex
};

// Quantile normalization stats, one entry per dim: x_norm = (x − q01)/(q99 − q01 + 1e-6)·2 − 1
// (openpi's), or with `lerobot_eps` LeRobot's QUANTILES: x_norm = (x − q01)/d·2 − 1 with
// d = q99 − q01, or lerobot_eps where that is 0 (QuantileNormalizer::CreateLeRobot).
struct QuantileStats {
  static constexpr float kEpsilon = 1e-6f;  // the 1e-6 of both openpi formulas
  std::vector<float> q01;
  std::vector<float> q99;
  std::optional<float> lerobot_eps;  // set for mode "lerobot_quantiles"
};

struct BundleManifest {
  int format_version = 0;
  std::string name;
  std::string config;
  int64_t seed = 0;
  std::string dtype;  // stored weights: "float32" or "bfloat16" (norms kept float32); I/O is float32
  int64_t prefix_params = 0;
  int64_t expert_params = 0;

  int horizon = 0;                // H
  int action_dim = 0;             // D, padded
  int real_action_dim = 0;        // the robot's dims
  int default_num_steps = 0;      // N
  int default_execute_steps = 0;  // K
  std::map<std::string, std::vector<int>> dim_groups;

  std::vector<std::string> cameras;
  int image_size = 0;
  int max_tokens = 0;
  int state_dim = 0;
  std::string state_input;                   // "discrete_in_prompt", "state_tokens" (byte tokenizer only) or "none"
  std::string robot_profile;                 // optional: "libero", "droid" or "aloha" (openpi key layouts); "" = none
  std::vector<std::string> example_prompts;  // optional: prompts the model accepts, first = the default

  int num_layers = 0;
  int num_kv_heads = 0;
  int head_dim = 0;
  int prefix_len = 0;  // P

  std::optional<ModuleFile> prefix_file;  // absent in expert-only bundles
  ModuleFile expert_file;

  // Optional `tokenizer` object; absent means the byte tokenizer of the toy bundles.
  std::string tokenizer_type = "byte";  // "byte" or "sentencepiece"
  std::string tokenizer_path;           // relative to the bundle; sentencepiece only

  // "quantile", "lerobot_quantiles" (QuantileStats::lerobot_eps set), or "mean_std" (read
  // into the equivalent q01/q99: see ReadMeanStdStats).
  std::string normalization_mode;
  QuantileStats state_stats;
  QuantileStats action_stats;

  ChunkGeometry geometry() const { return {horizon, action_dim, real_action_dim}; }
};

// The guided dims a request names: "all" (every real dim, returned as an empty list, which
// VlsOptions reads as "all"), a manifest dim group ("position"), or explicit indices
// "0,1,2". INVALID_ARGUMENT naming the spec and the known groups otherwise.
Result<std::vector<int>> ResolveGuidedDims(const BundleManifest& manifest, const std::string& spec);

// The tokens a prompt of `prompt_bytes` bytes takes at most under the byte tokenizer, for
// any state: BOS, the prompt's bytes, and the text (or state tokens) PromptBuilder puts
// around it; a state bin written as text takes at most three digits and a space. Cleaning
// only ever shortens a prompt, so the bound holds for the cleaned prompt too.
int ByteTokenizerPromptBound(const BundleManifest& manifest, size_t prompt_bytes);

// `json_text` is the content of manifest.json.
Result<BundleManifest> ParseBundleManifest(const std::string& json_text);

// Reads and parses `<bundle_dir>/manifest.json`.
Result<BundleManifest> ReadBundleManifest(const std::string& bundle_dir);

}  // namespace seam
