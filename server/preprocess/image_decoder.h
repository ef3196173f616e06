// DecodeImage: JPEG or PNG file bytes -> 8-bit RGB pixels, for CameraImage.encoded.
//
// Contract
// - The format is detected by magic bytes (JPEG: FF D8 FF; PNG: the 8-byte PNG signature),
//   never by a name or a caller's hint.
// - Output: RgbImage, `pixels` row-major HWC uint8 RGB, exactly width·height·3 bytes.
//   JPEG: libjpeg-turbo (TurboJPEG API), grayscale expanded to RGB. PNG: libpng's simplified
//   API; palette and gray are expanded to RGB, 16-bit samples are scaled to 8 bits (a 16-bit
//   file without gAMA/sRGB is read as sRGB-encoded, not linear, so 0x8000 -> 128 as PIL
//   and OpenCV read it), and an alpha channel is dropped, not composited (as PIL's
//   Image.convert("RGB") does).
// - Errors, all INVALID_ARGUMENT with a message saying what was wrong: empty input, an
//   unknown format, a declared size over kMaxDecodedSide in either dimension (checked from
//   the header before any pixel memory is allocated), and any truncated or corrupt file
//   (libjpeg warnings such as "premature end of data" count as errors: a half-grey image
//   is not a valid observation). Neither library can longjmp past us or read beyond
//   `size` bytes; no exception is thrown.
// - The result depends on the bytes alone, never on what the thread decoded before (each
//   call has its own decoder handle; tables are never carried over between files).
// Thread-safety: reentrant; concurrent calls are safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/status.h"

namespace seam {

// Larger images are refused so a 50-byte header cannot demand gigabytes (4096² RGB = 48 MiB).
inline constexpr int kMaxDecodedSide = 4096;

struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;  // HWC, RGB, width·height·3 bytes
};

enum class ImageFormat { kUnknown, kJpeg, kPng };

// The format the leading bytes announce; kUnknown when neither (or too short to tell).
ImageFormat DetectImageFormat(const uint8_t* data, size_t size);

Result<RgbImage> DecodeImage(const uint8_t* data, size_t size);

// As DecodeImage, into `out`, reusing its pixel buffer's capacity (the preprocessor keeps
// one per thread so steady-state decoding allocates nothing). On error `out` is unspecified.
Status DecodeImageInto(const uint8_t* data, size_t size, RgbImage* out);

}  // namespace seam
