// ResizeWithPad: one RGB camera image -> the model's square float input, as π0.5 sees it.
//
// Contract (openpi's image_tools.resize_with_pad_torch on the float image, which is also
// LeRobot's π0.5 preprocessing)
// - Geometry: ratio = max(width/size, height/size) in double; the content is
//   int(width/ratio) × int(height/ratio) pixels (truncated, exactly as openpi computes it,
//   so the long side is `size` except for a few sizes where floating point leaves it at
//   size−1, e.g. 9×9 -> 223 for size 224; we keep openpi's numbers, not a tidier rule).
//   It is centred: left = (size − content_w)/2 (floor), top likewise; the odd pixel of
//   padding goes right/bottom. Padding is black, i.e. −1 after scaling.
// - Resampling: bilinear with pixel centres aligned (PyTorch F.interpolate, mode bilinear,
//   align_corners=False, no antialias): src = (dst + 0.5)·(in/out) − 0.5, clamped at 0,
//   taps floor(src) and the next pixel (repeated at the edge). When the content size equals
//   the input size (e.g. 224×224 into 224) pixels are copied, not resampled.
//   Known difference: openpi's JAX transform (jax.image.resize) and its client helper (PIL
//   BILINEAR) low-pass filter when shrinking, so for e.g. 640×480 -> 224 they are smoother
//   than this 2-tap kernel; images already at `size` are identical on every path.
// - Values: x/255·2 − 1 in float, so [0, 255] -> [−1, 1]; exactly that for copied pixels,
//   within 1 ulp of it for resampled ones. The resampled value is not rounded back to uint8
//   (the PyTorch path resizes the float image).
// - Layout: input HWC uint8 RGB, row-major, width·height·3 bytes; output CHW float32
//   [3, size, size], every element written.
// - An image so elongated that its short side truncates to 0 pixels (e.g. 4096×1 into 224)
//   comes out all black; openpi would fail there, and ObservationPreprocessor refuses it.
// Preconditions (checked by the caller, asserted in debug builds): non-null pointers,
// 1 ≤ width, height, size ≤ 4096, `out_chw` does not overlap the input.
// Cost: O(size²) plus one horizontal pass per source row used (preprocess_benchmark times
// it). Allocates only the tap tables and two row buffers.
// Thread-safety: pure function; safe to call concurrently.
#pragma once

#include <cstdint>

namespace seam {

struct PadGeometry {
  int content_width = 0;
  int content_height = 0;
  int left = 0;  // padding columns before the content
  int top = 0;   // padding rows before the content
};

// The openpi placement of a width×height image in a size×size square.
PadGeometry ComputePadGeometry(int width, int height, int size);

void ResizeWithPad(const uint8_t* rgb_hwc, int width, int height, int size, float* out_chw);

}  // namespace seam
