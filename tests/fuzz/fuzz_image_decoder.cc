// fuzz_image_decoder: libFuzzer target over DecodeImage (server/preprocess/image_decoder.h)
// alone, i.e. the bytes of CameraImage.encoded as the JPEG and PNG libraries see them,
// followed by the resize the preprocessor applies to every decoded image.
//
// Checks, besides the sanitizers: a refusal is INVALID_ARGUMENT with a message; a decoded
// image has 1 <= width, height <= kMaxDecodedSide and exactly width·height·3 bytes; the
// reusing entry point (DecodeImageInto, as the preprocessor calls it with a per-thread
// buffer) agrees with DecodeImage byte for byte; and ResizeWithPad writes values in [-1, 1].
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "server/preprocess/image_decoder.h"
#include "server/preprocess/image_resize.h"

namespace {

// The input run before the current one. The decoder keeps per-thread state between calls
// (the TurboJPEG handle, the pixel buffer), so a failure may need both inputs to reproduce.
std::vector<uint8_t>& PreviousInput() {
  static std::vector<uint8_t> previous;
  return previous;
}

[[noreturn]] void ContractBroken(const std::string& what) {
  std::fprintf(stderr, "fuzz_image_decoder: contract broken: %s\n", what.c_str());
  const std::vector<uint8_t>& previous = PreviousInput();
  if (std::FILE* f = std::fopen("fuzz_image_decoder-previous-input", "wb")) {
    std::fwrite(previous.data(), 1, previous.size(), f);
    std::fclose(f);
    std::fprintf(stderr,
                 "fuzz_image_decoder: the input before this one (%zu bytes) is in "
                 "./fuzz_image_decoder-previous-input\n",
                 previous.size());
  }
  std::abort();
}

// Reused across inputs like ObservationPreprocessor's per-thread buffer, so a smaller image
// decoded into a larger image's leftover capacity is exercised too.
seam::RgbImage& ReusedBuffer() {
  static seam::RgbImage buffer;
  return buffer;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  struct RememberInput {
    const uint8_t* data;
    size_t size;
    ~RememberInput() { PreviousInput().assign(data, data + size); }
  } remember{data, size};
  seam::Result<seam::RgbImage> decoded = seam::DecodeImage(data, size);
  seam::RgbImage& reused = ReusedBuffer();
  const seam::Status reused_status = seam::DecodeImageInto(data, size, &reused);
  if (decoded.ok() != reused_status.ok()) {
    const std::string first = decoded.ok() ? "OK" : decoded.status().ToString();
    ContractBroken("DecodeImage and DecodeImageInto disagree: " + first + " then " + reused_status.ToString());
  }
  if (!decoded.ok()) {
    // Set by the seed replay test: every seed must decode, or the corpus has gone stale
    // (libFuzzer's own empty first input excepted).
    if (size > 0 && std::getenv("SEAM_FUZZ_REQUIRE_ACCEPT") != nullptr) ContractBroken("a seed was refused");
    if (decoded.status().code() != seam::StatusCode::kInvalidArgument || decoded.status().message().empty()) {
      ContractBroken("a refusal is not INVALID_ARGUMENT with a message");
    }
    return 0;
  }
  const seam::RgbImage& image = *decoded;
  if (image.width < 1 || image.height < 1 || image.width > seam::kMaxDecodedSide ||
      image.height > seam::kMaxDecodedSide) {
    ContractBroken("decoded size outside [1, kMaxDecodedSide]");
  }
  if (image.pixels.size() != static_cast<size_t>(image.width) * static_cast<size_t>(image.height) * 3) {
    ContractBroken("pixels is not width*height*3 bytes");
  }
  if (reused.width != image.width || reused.height != image.height || reused.pixels != image.pixels) {
    ContractBroken("DecodeImageInto's pixels differ from DecodeImage's");
  }
  // A small square keeps each run fast; the geometry still covers shrink and enlarge.
  constexpr int kSize = 32;
  std::vector<float> chw(3 * kSize * kSize);
  seam::ResizeWithPad(image.pixels.data(), image.width, image.height, kSize, chw.data());
  for (float v : chw) {
    if (!(v >= -1.0001f && v <= 1.0001f)) ContractBroken("a resized value lies outside [-1, 1]");
  }
  return 0;
}
