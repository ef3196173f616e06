#include "server/preprocess/observation_preprocessor.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>

#include "server/preprocess/image_decoder.h"
#include "server/preprocess/image_resize.h"

namespace seam {
namespace {

constexpr size_t kMaxImages = 64;  // far above any camera count; bounds the work per request

std::string ImageField(size_t i, const char* member) {
  std::string field = "observation.images[" + std::to_string(i) + "]";
  if (member != nullptr) {
    field += '.';
    field += member;
  }
  return field;
}

std::string ConfigError(const char* field, const std::string& what) {
  return std::string("preprocessor config field '") + field + "' " + what;
}

std::string DoubleText(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.17g", v);
  return text;
}

// An image whose short side would truncate to no pixels is refused: openpi cannot resize it
// either, and an all-black slot with mask 1 would be a silent lie.
Status CheckContentGeometry(const std::string& field, int width, int height, int size) {
  const PadGeometry g = ComputePadGeometry(width, height, size);
  if (g.content_width < 1 || g.content_height < 1) {
    return InvalidArgumentError(field + " is " + std::to_string(width) + "x" + std::to_string(height) +
                                " (width x height); at image_size " + std::to_string(size) +
                                " it keeps no pixels along its short side (aspect ratio too "
                                "extreme)");
  }
  return Status::Ok();
}

Status CheckPixels(const RawImage& image, size_t index, int size) {
  const std::string field = ImageField(index, "pixels");
  const std::string shape = "[" + std::to_string(image.height) + ", " + std::to_string(image.width) + ", " +
                            std::to_string(image.channels) + "]";
  if (image.channels != 3) {
    return InvalidArgumentError(field + " must be uint8 RGB of shape [height, width, 3], got " + shape);
  }
  if (image.height < 1 || image.height > kMaxDecodedSide || image.width < 1 || image.width > kMaxDecodedSide) {
    return InvalidArgumentError(field + " has shape " + shape + "; height and width must be in [1, " +
                                std::to_string(kMaxDecodedSide) + "]");
  }
  const size_t expected = static_cast<size_t>(image.height) * static_cast<size_t>(image.width) * 3;
  if (image.pixels_size != expected) {
    return InvalidArgumentError(field + " has " + std::to_string(image.pixels_size) + " bytes but shape " + shape +
                                " needs " + std::to_string(expected));
  }
  return CheckContentGeometry(field, static_cast<int>(image.width), static_cast<int>(image.height), size);
}

// Per-thread decode target, so steady-state JPEG/PNG decoding reuses one pixel buffer. A
// buffer grown by an unusually large image is released rather than pinned per thread.
RgbImage& ThreadDecodeBuffer() {
  thread_local RgbImage buffer;
  return buffer;
}
constexpr size_t kMaxRetainedDecodeBytes = 1920 * 1080 * 3;

}  // namespace

PreprocessorConfig PreprocessorConfig::FromManifest(const BundleManifest& manifest) {
  PreprocessorConfig config;
  config.cameras = manifest.cameras;
  config.image_size = manifest.image_size;
  config.max_tokens = manifest.max_tokens;
  config.state_dim = manifest.state_dim;
  config.state_input = manifest.state_input;
  config.state_q01 = manifest.state_stats.q01;
  config.state_q99 = manifest.state_stats.q99;
  config.state_lerobot_eps = manifest.state_stats.lerobot_eps;
  return config;
}

ObservationPreprocessor::ObservationPreprocessor(PreprocessorConfig config, QuantileNormalizer normalizer,
                                                 PromptBuilder prompt_builder)
    : config_(std::move(config)), normalizer_(std::move(normalizer)), prompt_builder_(std::move(prompt_builder)) {}

Result<std::unique_ptr<ObservationPreprocessor>> ObservationPreprocessor::Create(
    PreprocessorConfig config, std::shared_ptr<const Tokenizer> tokenizer) {
  if (config.cameras.empty()) {
    return InvalidArgumentError(ConfigError("cameras", "must name at least one camera"));
  }
  for (size_t i = 0; i < config.cameras.size(); ++i) {
    if (config.cameras[i].empty()) {
      return InvalidArgumentError(ConfigError("cameras", "has an empty name at index " + std::to_string(i)));
    }
    for (size_t j = 0; j < i; ++j) {
      if (config.cameras[j] == config.cameras[i]) {
        return InvalidArgumentError(ConfigError("cameras", "names '" + config.cameras[i] + "' twice"));
      }
    }
  }
  if (config.image_size < 1 || config.image_size > kMaxDecodedSide) {
    return InvalidArgumentError(ConfigError("image_size", "must be in [1, " + std::to_string(kMaxDecodedSide) +
                                                              "], got " + std::to_string(config.image_size)));
  }
  if (config.max_tokens < 1) {
    return InvalidArgumentError(ConfigError("max_tokens", "must be >= 1, got " + std::to_string(config.max_tokens)));
  }
  if (config.state_dim < 0) {
    return InvalidArgumentError(ConfigError("state_dim", "must be >= 0, got " + std::to_string(config.state_dim)));
  }
  auto state_input = ParseStateInput(config.state_input);
  if (!state_input.ok()) return state_input.status().WithContext("preprocessor config");
  const size_t dims = static_cast<size_t>(config.state_dim);
  if (config.state_q01.size() != dims || config.state_q99.size() != dims) {
    return InvalidArgumentError(
        ConfigError("state_q01/state_q99", "must have state_dim = " + std::to_string(dims) + " entries, got " +
                                               std::to_string(config.state_q01.size()) + " and " +
                                               std::to_string(config.state_q99.size())));
  }
  auto normalizer = QuantileNormalizer::Create(config.state_q01, config.state_q99, config.state_lerobot_eps);
  if (!normalizer.ok()) return normalizer.status().WithContext("preprocessor config state stats");
  auto prompt_builder = PromptBuilder::Create(std::move(tokenizer), *state_input, config.max_tokens);
  if (!prompt_builder.ok()) return prompt_builder.status().WithContext("preprocessor config");
  return std::unique_ptr<ObservationPreprocessor>(
      new ObservationPreprocessor(std::move(config), std::move(normalizer).value(), std::move(prompt_builder).value()));
}

int ObservationPreprocessor::CameraSlot(const std::string& name) const {
  for (size_t k = 0; k < config_.cameras.size(); ++k) {
    if (config_.cameras[k] == name) return static_cast<int>(k);
  }
  return -1;
}

std::string ObservationPreprocessor::CameraList() const {
  std::string list;
  for (size_t k = 0; k < config_.cameras.size(); ++k) {
    if (k > 0) list += ", ";
    list += config_.cameras[k];
  }
  return list;
}

Result<PreprocessedObservation> ObservationPreprocessor::Preprocess(const RawObservation& observation) const {
  PreprocessedObservation out;
  SEAM_RETURN_IF_ERROR(PreprocessInto(observation, &out));
  return out;
}

Status ObservationPreprocessor::PreprocessInto(const RawObservation& observation, PreprocessedObservation* out) const {
  const size_t num_cameras = config_.cameras.size();
  const int size = config_.image_size;

  // 1. Image names and shapes: cheap, so a bad request is refused before any decoding.
  if (observation.images.size() > kMaxImages) {
    return InvalidArgumentError("observation.images has " + std::to_string(observation.images.size()) +
                                " entries; the model has " + std::to_string(num_cameras) + " cameras (" + CameraList() +
                                ")");
  }
  std::vector<int> image_of_slot(num_cameras, -1);
  for (size_t i = 0; i < observation.images.size(); ++i) {
    const RawImage& image = observation.images[i];
    const int slot = CameraSlot(image.camera);
    if (slot < 0) {
      return InvalidArgumentError(ImageField(i, "camera") + " is \"" + image.camera +
                                  "\"; expected one of: " + CameraList());
    }
    const auto k = static_cast<size_t>(slot);
    if (image_of_slot[k] >= 0) {
      return InvalidArgumentError(ImageField(i, "camera") + " \"" + image.camera + "\" was already sent as " +
                                  ImageField(static_cast<size_t>(image_of_slot[k]), "camera"));
    }
    image_of_slot[k] = static_cast<int>(i);
    const bool has_pixels = image.pixels != nullptr;
    const bool has_encoded = image.encoded != nullptr;
    if (has_pixels == has_encoded) {
      return InvalidArgumentError(ImageField(i, nullptr) + (has_pixels ? " sets both pixels and encoded; send one"
                                                                       : " has neither pixels nor encoded"));
    }
    if (has_pixels) SEAM_RETURN_IF_ERROR(CheckPixels(image, i, size));
  }

  // 2. State: exact width, finite, float32-representable, then normalized.
  const size_t state_dim = static_cast<size_t>(config_.state_dim);
  if (observation.state.size() != state_dim) {
    return InvalidArgumentError("observation.state must have " + std::to_string(state_dim) +
                                " values (state_dim), got " + std::to_string(observation.state.size()));
  }
  out->normalized_state.resize(state_dim);
  for (size_t i = 0; i < state_dim; ++i) {
    const double v = observation.state[i];
    if (std::isfinite(v) && std::fabs(v) > std::numeric_limits<float>::max()) {
      return InvalidArgumentError("observation.state[" + std::to_string(i) + "] = " + DoubleText(v) +
                                  " is outside the float32 range");
    }
    // The model runs in float32, and openpi normalizes float32 states: do the same.
    out->normalized_state[i] = static_cast<float>(v);
  }
  SEAM_RETURN_IF_ERROR(normalizer_.Normalize(out->normalized_state, "observation.state"));

  // 3. Prompt.
  const size_t max_tokens = static_cast<size_t>(config_.max_tokens);
  out->tokens.resize(max_tokens);
  out->token_mask.resize(max_tokens);
  auto num_tokens = prompt_builder_.BuildInto(observation.prompt, out->normalized_state.data(), state_dim,
                                              out->tokens.data(), out->token_mask.data());
  if (!num_tokens.ok()) return num_tokens.status();

  // 4. Images, in slot order; missing cameras are black with mask 0.
  const size_t plane = static_cast<size_t>(size) * static_cast<size_t>(size) * 3;
  out->images.resize(num_cameras * plane);
  out->image_mask.assign(num_cameras, 0);
  for (size_t k = 0; k < num_cameras; ++k) {
    float* slot = out->images.data() + k * plane;
    const int i = image_of_slot[k];
    if (i < 0) {
      std::fill(slot, slot + plane, -1.0f);
      continue;
    }
    const RawImage& image = observation.images[static_cast<size_t>(i)];
    if (image.pixels != nullptr) {
      ResizeWithPad(image.pixels, static_cast<int>(image.width), static_cast<int>(image.height), size, slot);
    } else {
      const std::string field = ImageField(static_cast<size_t>(i), "encoded");
      RgbImage& decoded = ThreadDecodeBuffer();
      Status status = DecodeImageInto(image.encoded, image.encoded_size, &decoded);
      if (!status.ok()) {
        status = status.WithContext(field);
      } else {
        status = CheckContentGeometry(field, decoded.width, decoded.height, size);
      }
      if (status.ok()) {
        ResizeWithPad(decoded.pixels.data(), decoded.width, decoded.height, size, slot);
      }
      if (decoded.pixels.capacity() > kMaxRetainedDecodeBytes) {
        std::vector<uint8_t>().swap(decoded.pixels);
      }
      SEAM_RETURN_IF_ERROR(status);
    }
    out->image_mask[k] = 1;
  }
  return Status::Ok();
}

}  // namespace seam
