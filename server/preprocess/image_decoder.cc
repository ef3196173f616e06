#include "server/preprocess/image_decoder.h"

#include <png.h>
#include <turbojpeg.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

namespace seam {
namespace {

constexpr uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};

std::string LeadingBytesHex(const uint8_t* data, size_t size) {
  std::string hex;
  char byte[4];
  for (size_t i = 0; i < size && i < 4; ++i) {
    std::snprintf(byte, sizeof byte, i == 0 ? "%02X" : " %02X", data[i]);
    hex += byte;
  }
  return hex;
}

Status CheckDecodedSize(const char* format, long width, long height) {
  if (width < 1 || height < 1) {
    return InvalidArgumentError(std::string(format) + " header declares an empty image (" + std::to_string(width) +
                                "x" + std::to_string(height) + ")");
  }
  if (width > kMaxDecodedSide || height > kMaxDecodedSide) {
    return InvalidArgumentError(std::string(format) + " image is " + std::to_string(width) + "x" +
                                std::to_string(height) + " pixels; the limit is " + std::to_string(kMaxDecodedSide) +
                                "x" + std::to_string(kMaxDecodedSide));
  }
  return Status::Ok();
}

struct TjDestroyer {
  void operator()(void* handle) const { tjDestroy(handle); }
};

// A fresh decompressor per file. libjpeg keeps the quantization and Huffman tables in the
// decompress object from one image to the next (for JPEG's "abbreviated" streams), so a
// reused handle decodes a file that lacks DQT/DHT segments with the tables of whatever that
// thread decoded before: the same bytes were accepted or refused, and decoded differently,
// depending on an earlier request (found by tests/fuzz/fuzz_image_decoder). A handle that
// stopped mid-stream is also left unusable by libjpeg-turbo 2.1 ("Bogus DQT index"). The
// allocation costs microseconds against milliseconds of decoding.
using TjHandle = std::unique_ptr<void, TjDestroyer>;

Status DecodeJpeg(const uint8_t* data, size_t size, RgbImage* out) {
  const TjHandle decompressor(tjInitDecompress());
  tjhandle handle = decompressor.get();
  if (handle == nullptr) {
    return InternalError(std::string("cannot create a TurboJPEG decompressor: ") + tjGetErrorStr2(nullptr));
  }
  const auto jpeg_size = static_cast<unsigned long>(size);
  int width = 0;
  int height = 0;
  int subsampling = 0;
  int colorspace = 0;
  if (tjDecompressHeader3(handle, data, jpeg_size, &width, &height, &subsampling, &colorspace) != 0) {
    return InvalidArgumentError(std::string("corrupt or truncated JPEG header: ") + tjGetErrorStr2(handle));
  }
  SEAM_RETURN_IF_ERROR(CheckDecodedSize("JPEG", width, height));
  out->width = width;
  out->height = height;
  out->pixels.resize(static_cast<size_t>(width) * static_cast<size_t>(height) * 3);
  // STOPONWARNING: libjpeg "recovers" from a truncated or damaged stream by filling the rest
  // with grey and warning; for a robot observation that is an error. LIMITSCANS refuses
  // progressive files with absurd scan counts (a known CPU-exhaustion vector).
  const int flags = TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS;
  if (tjDecompress2(handle, data, jpeg_size, out->pixels.data(), width, /*pitch=*/0, height, TJPF_RGB, flags) != 0) {
    return InvalidArgumentError(std::string("corrupt or truncated JPEG: ") + tjGetErrorStr2(handle));
  }
  return Status::Ok();
}

// Frees libpng's state on every path out of DecodePng.
struct PngImageGuard {
  png_image* image;
  ~PngImageGuard() { png_image_free(image); }
};

Status DecodePng(const uint8_t* data, size_t size, RgbImage* out) {
  png_image image;
  std::memset(&image, 0, sizeof image);
  image.version = PNG_IMAGE_VERSION;
  PngImageGuard guard{&image};
  // The simplified API does its setjmp internally and reports through image.message, so no
  // longjmp ever crosses our frames.
  if (png_image_begin_read_from_memory(&image, data, size) == 0) {
    return InvalidArgumentError(std::string("corrupt or truncated PNG header: ") + image.message);
  }
  SEAM_RETURN_IF_ERROR(CheckDecodedSize("PNG", static_cast<long>(image.width), static_cast<long>(image.height)));
  const bool has_alpha = (image.format & PNG_FORMAT_FLAG_ALPHA) != 0;
  image.format = has_alpha ? PNG_FORMAT_RGBA : PNG_FORMAT_RGB;
  // Without this, libpng treats 16-bit samples lacking gAMA as linear light and applies the
  // sRGB curve on the way to 8 bits; cameras and PIL treat them as already encoded.
  image.flags |= PNG_IMAGE_FLAG_16BIT_sRGB;
  const size_t width = image.width;
  const size_t height = image.height;
  const size_t channels = has_alpha ? 4 : 3;
  out->width = static_cast<int>(width);
  out->height = static_cast<int>(height);
  out->pixels.resize(width * height * channels);
  // With RGBA output there is nothing to composite, so `background` is never consulted.
  if (png_image_finish_read(&image, /*background=*/nullptr, out->pixels.data(),
                            /*row_stride=*/0, /*colormap=*/nullptr) == 0) {
    return InvalidArgumentError(std::string("corrupt or truncated PNG: ") + image.message);
  }
  if (has_alpha) {
    // Drop alpha in place: the straight (not premultiplied) colour is what the camera saw.
    uint8_t* pixels = out->pixels.data();
    const size_t count = width * height;
    for (size_t i = 0; i < count; ++i) {
      pixels[3 * i + 0] = pixels[4 * i + 0];
      pixels[3 * i + 1] = pixels[4 * i + 1];
      pixels[3 * i + 2] = pixels[4 * i + 2];
    }
    out->pixels.resize(count * 3);
  }
  return Status::Ok();
}

}  // namespace

ImageFormat DetectImageFormat(const uint8_t* data, size_t size) {
  if (data == nullptr) return ImageFormat::kUnknown;
  if (size >= 3 && data[0] == 0xFF && data[1] == 0xD8 && data[2] == 0xFF) return ImageFormat::kJpeg;
  if (size >= sizeof kPngSignature && std::memcmp(data, kPngSignature, sizeof kPngSignature) == 0) {
    return ImageFormat::kPng;
  }
  return ImageFormat::kUnknown;
}

Status DecodeImageInto(const uint8_t* data, size_t size, RgbImage* out) {
  if (data == nullptr || size == 0) return InvalidArgumentError("image data is empty");
  switch (DetectImageFormat(data, size)) {
    case ImageFormat::kJpeg: return DecodeJpeg(data, size, out);
    case ImageFormat::kPng: return DecodePng(data, size, out);
    case ImageFormat::kUnknown: break;
  }
  return InvalidArgumentError("image data is neither JPEG nor PNG (" + std::to_string(size) + " bytes starting " +
                              LeadingBytesHex(data, size) + ")");
}

Result<RgbImage> DecodeImage(const uint8_t* data, size_t size) {
  RgbImage image;
  SEAM_RETURN_IF_ERROR(DecodeImageInto(data, size, &image));
  return image;
}

}  // namespace seam
