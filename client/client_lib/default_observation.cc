#include "client/client_lib/default_observation.h"

#include <algorithm>

#include "client/client_lib/tensor_codec.h"

namespace seam {

std::string DefaultPrompt(const seam::v1::ModelMetadata& metadata) {
  for (const std::string& prompt : metadata.example_prompts()) {
    if (!prompt.empty()) return prompt;
  }
  return kFallbackPrompt;
}

Result<seam::v1::Observation> SyntheticObservation(const seam::v1::ModelMetadata& metadata,
                                                   const SyntheticObservationOptions& options) {
  const int size = options.image_size > 0 ? options.image_size : metadata.image_size();
  if (size <= 0 || size > kMaxSyntheticImageSize) {
    return InvalidArgumentError("synthetic observation: image size " + std::to_string(size) + " is not in [1, " +
                                std::to_string(kMaxSyntheticImageSize) + "] (the model's image_size is " +
                                std::to_string(metadata.image_size()) + ")");
  }
  seam::v1::Observation observation;
  observation.set_prompt(options.prompt.empty() ? DefaultPrompt(metadata) : options.prompt);
  const int state_dim = std::max(metadata.state_dim(), 0);
  const std::vector<float> state(static_cast<size_t>(state_dim), options.state_value);
  SEAM_ASSIGN_OR_RETURN(*observation.mutable_state(), MakeFloatTensor(state, {state_dim}, "observation.state"));
  // A fixed gradient rather than a flat colour, so an image path that drops or swaps rows
  // still changes what the model sees.
  std::vector<uint8_t> pixels(static_cast<size_t>(size) * static_cast<size_t>(size) * 3);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>((i * 31) % 253);
  const int cameras = std::min(metadata.cameras_size(), std::max(options.max_cameras, 0));
  for (int c = 0; c < cameras; ++c) {
    seam::v1::CameraImage* image = observation.add_images();
    image->set_camera(metadata.cameras(c));
    SEAM_ASSIGN_OR_RETURN(*image->mutable_pixels(), MakeImageTensor(pixels, size, size, "observation.images"));
  }
  return observation;
}

void ErrorDigest::Record(const Status& error) {
  if (error.ok()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  Entry& entry = by_code_[static_cast<int>(error.code())];
  if (entry.count++ == 0) {
    entry.code = error.code();
    entry.first_message = error.message();
  }
}

void ErrorDigest::Merge(const ErrorDigest& other) {
  if (&other == this) return;
  const std::vector<Entry> theirs = other.Entries();
  std::lock_guard<std::mutex> lock(mutex_);
  for (const Entry& e : theirs) {
    Entry& mine = by_code_[static_cast<int>(e.code)];
    if (mine.count == 0) {
      mine.code = e.code;
      mine.first_message = e.first_message;
    }
    mine.count += e.count;
  }
}

std::vector<ErrorDigest::Entry> ErrorDigest::Entries() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<Entry> out;
  out.reserve(by_code_.size());
  for (const auto& [code, entry] : by_code_) out.push_back(entry);
  return out;
}

int64_t ErrorDigest::total() const {
  std::lock_guard<std::mutex> lock(mutex_);
  int64_t n = 0;
  for (const auto& [code, entry] : by_code_) n += entry.count;
  return n;
}

std::vector<std::string> ErrorDigest::Lines() const {
  std::vector<std::string> lines;
  for (const Entry& e : Entries()) {
    lines.push_back(std::string(StatusCodeName(e.code)) + " (" + std::to_string(e.count) +
                    (e.count == 1 ? " request): " : " requests): ") + e.first_message);
  }
  return lines;
}

}  // namespace seam
