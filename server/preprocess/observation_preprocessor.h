// ObservationPreprocessor: one robot observation (camera images, state, prompt) -> the
// prefix module's inputs, torch-free.
//
// Contract
// - Images: output slot k is config.cameras[k]. A sent camera is decoded (if encoded),
//   resized with padding to image_size (image_resize.h) and scaled to [−1, 1]; its mask
//   is 1. A camera not sent is all −1 (black) with mask 0, as π0.5 masks a missing camera.
//   Each camera name must be one of config.cameras (case-sensitive) and appear at most once.
//   Each RawImage carries exactly one of `pixels` (uint8 HWC, shape [height, width,
//   channels] with channels == 3 and 1 ≤ height, width ≤ 4096, pixels_size equal to
//   height·width·3) or `encoded` (a JPEG or PNG file, image_decoder.h).
// - State: exactly state_dim finite values in robot units (float32-representable);
//   normalized with the bundle's quantile stats (openpi's or LeRobot's formula, as the
//   manifest says) into `normalized_state`. With
//   state_input "discrete_in_prompt" (as digits) or "state_tokens" (one token per bin) the
//   normalized state is also written into the prompt.
// - Prompt: prompt_builder.h; tokens padded to max_tokens with the tokenizer's pad id.
// - Output shapes (all row-major, batch dimension left to the caller):
//     images [C, 3, S, S] float32, image_mask [C] (0/1), tokens [T] int64,
//     token_mask [T] (0/1), normalized_state [state_dim] float32,
//   with C = cameras.size(), S = image_size, T = max_tokens.
// - Errors are INVALID_ARGUMENT naming the field as the proto spells it, e.g.
//   "observation.images[2].camera", "observation.images[0].pixels",
//   "observation.images[1].encoded", "observation.state", "observation.state[3]",
//   "observation.prompt". Cheap checks (names, shapes, state, prompt) run before any decoding.
// Lifetimes: RawImage's pointers are views into the caller's request buffers; they must stay
// valid for the duration of the Preprocess call only. Nothing is retained afterwards.
// Thread-safety: immutable after Create; Preprocess may be called concurrently from any
// number of threads (per-thread scratch buffers, no locks). The tokenizer is shared, and
// must itself be safe for concurrent Encode (every Tokenizer in this library is).
// Cost: single-threaded; see preprocess_benchmark.cc for figures.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/preprocess/prompt_builder.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/preprocess/tokenizer.h"
#include "server/runtime/bundle_manifest.h"

namespace seam {

struct PreprocessorConfig {
  std::vector<std::string> cameras;  // slot order
  int image_size = 0;                // S
  int max_tokens = 0;                // T
  int state_dim = 0;
  std::string state_input;       // "discrete_in_prompt", "state_tokens" or "none"
  std::vector<float> state_q01;  // [state_dim]
  std::vector<float> state_q99;  // [state_dim]
  // Set: LeRobot's QUANTILES with this eps (QuantileNormalizer::CreateLeRobot); unset: openpi's.
  std::optional<float> state_lerobot_eps;

  static PreprocessorConfig FromManifest(const BundleManifest& manifest);
};

// One CameraImage of the request. Set either `pixels` or `encoded`, leave the other null.
struct RawImage {
  std::string camera;
  // Tensor pixels: uint8 data and its shape [height, width, channels] as sent (int64 so a
  // bogus shape is refused rather than truncated by the caller).
  const uint8_t* pixels = nullptr;
  size_t pixels_size = 0;  // bytes available at `pixels`
  int64_t height = 0;
  int64_t width = 0;
  int64_t channels = 0;
  // bytes encoded: a JPEG or PNG file.
  const uint8_t* encoded = nullptr;
  size_t encoded_size = 0;
};

struct RawObservation {
  std::vector<RawImage> images;
  std::vector<double> state;  // robot units
  std::string prompt;
};

struct PreprocessedObservation {
  std::vector<float> images;            // [C, 3, S, S], in [−1, 1]
  std::vector<uint8_t> image_mask;      // [C], 1 = camera present
  std::vector<int64_t> tokens;          // [T]
  std::vector<uint8_t> token_mask;      // [T], 1 = real token
  std::vector<float> normalized_state;  // [state_dim]
};

class ObservationPreprocessor {
 public:
  // Validates the config (errors name the config field) and keeps the tokenizer.
  static Result<std::unique_ptr<ObservationPreprocessor>> Create(PreprocessorConfig config,
                                                                 std::shared_ptr<const Tokenizer> tokenizer);

  Result<PreprocessedObservation> Preprocess(const RawObservation& observation) const;

  // As Preprocess, into `out`, reusing its buffers' capacity (e.g. a batch slot kept by the
  // caller). On error `*out` is unspecified.
  Status PreprocessInto(const RawObservation& observation, PreprocessedObservation* out) const;

  const PreprocessorConfig& config() const { return config_; }

 private:
  ObservationPreprocessor(PreprocessorConfig config, QuantileNormalizer normalizer, PromptBuilder prompt_builder);

  // Index into config_.cameras, or -1.
  int CameraSlot(const std::string& name) const;
  std::string CameraList() const;

  PreprocessorConfig config_;
  QuantileNormalizer normalizer_;
  PromptBuilder prompt_builder_;
};

}  // namespace seam
