// Test-only image makers: synthetic RGB patterns and real JPEG/PNG files encoded with the
// same libraries the decoder uses, plus a hand-assembled PNG writer for files libpng's
// writer will not produce (16-bit without gAMA, corrupt CRCs, absurd declared sizes).
//
// Contract: pixels are HWC uint8; every function is deterministic for its arguments.
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "common/status.h"

namespace seam::test_images {

// Smooth gradients plus seeded noise: compresses like a camera frame, not like a flat fill.
std::vector<uint8_t> TestPattern(int width, int height, uint32_t seed = 0);

// `channels` 3 (RGB) or 1 (gray, then `pixels` is width·height bytes). 4:2:0 for RGB.
Result<std::vector<uint8_t>> EncodeJpeg(const uint8_t* pixels, int width, int height, int channels = 3,
                                        int quality = 90);

// 8-bit PNG via libpng's simplified writer; `channels` 1 (G), 2 (GA), 3 (RGB) or 4 (RGBA).
Result<std::vector<uint8_t>> EncodePng(const uint8_t* pixels, int width, int height, int channels);

// A PNG assembled chunk by chunk: IHDR with the given fields, one IDAT holding `raw`
// (filtered scanlines, i.e. each row prefixed by its filter byte) in stored deflate blocks,
// then IEND. No gAMA/sRGB chunk is written.
std::vector<uint8_t> HandmadePng(uint32_t width, uint32_t height, uint8_t bit_depth, uint8_t color_type,
                                 const std::vector<uint8_t>& raw);

}  // namespace seam::test_images
