// What a client sends when its user gave no observation, and how it reports failed calls.
//
// Contract
// - DefaultPrompt(metadata): the model's first example prompt (ModelMetadata.example_prompts,
//   the task labels its bundle lists), else kFallbackPrompt. The fallback is short because
//   the model's tokenizer is unknown here; a bundle with a tight max_tokens lists its prompts.
// - SyntheticObservation(metadata, options): one uint8 RGB image per camera the metadata
//   lists (at most options.max_cameras), options.image_size square (0 = the metadata's
//   image_size), filled with a fixed pattern (the same bytes on every call); the state as
//   metadata.state_dim float32 values of options.state_value (robot units); the prompt
//   options.prompt, or DefaultPrompt when that is empty. INVALID_ARGUMENT for a metadata
//   image_size <= 0 with options.image_size 0, or a size above kMaxSyntheticImageSize.
// - ErrorDigest: counts failed calls by status code and keeps the first message of each
//   code, so a tool can say why its calls failed instead of only how many did. Lines()
//   gives one line per code in code order: "CODE (N requests): first message".
// Thread-safety: the free functions are pure. ErrorDigest's Record and reads may be called
// from any number of threads (one mutex).
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"
#include "seam/v1/policy.pb.h"

namespace seam {

inline constexpr char kFallbackPrompt[] = "do the task";
inline constexpr int kMaxSyntheticImageSize = 4096;

std::string DefaultPrompt(const seam::v1::ModelMetadata& metadata);

struct SyntheticObservationOptions {
  int image_size = 0;        // pixels per side; 0 = the model's image_size
  int max_cameras = 3;       // images for at most this many of the model's cameras
  float state_value = 0.0f;  // every state value, robot units
  std::string prompt;        // "" = DefaultPrompt(metadata)
};

Result<seam::v1::Observation> SyntheticObservation(const seam::v1::ModelMetadata& metadata,
                                                   const SyntheticObservationOptions& options = {});

class ErrorDigest {
 public:
  struct Entry {
    StatusCode code = StatusCode::kUnknown;
    int64_t count = 0;
    std::string first_message;  // the message of the first error with this code
  };

  void Record(const Status& error);  // an OK status is ignored
  // Merges another digest's counts; its first messages fill codes this one has not seen.
  void Merge(const ErrorDigest& other);
  std::vector<Entry> Entries() const;  // in code order
  int64_t total() const;
  // "CODE (N requests): message", one per code, in code order.
  std::vector<std::string> Lines() const;

 private:
  mutable std::mutex mutex_;
  std::map<int, Entry> by_code_;
};

}  // namespace seam
