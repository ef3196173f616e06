#include "server/preprocess/image_resize.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cstddef>
#include <vector>

namespace seam {
namespace {

constexpr float kPadValue = -1.0f;  // black after x/255·2 − 1

// openpi's uint8 -> [-1, 1] conversion, in the same float operations (x/255·2 − 1).
inline float ScalePixel(float x) { return x / 255.0f * 2.0f - 1.0f; }
constexpr float kScale = 2.0f / 255.0f;

const std::array<float, 256>& ScaledPixelTable() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[static_cast<size_t>(i)] = ScalePixel(static_cast<float>(i));
    return t;
  }();
  return table;
}

// One output coordinate's two source taps, with PyTorch's upsample_bilinear2d formulas in the
// same float arithmetic (scale = in/out, src = scale·(dst + 0.5) − 0.5 clamped at 0).
struct Tap {
  int i0;
  int i1;
  float w0;
  float w1;
};

std::vector<Tap> LinearTaps(int in, int out) {
  std::vector<Tap> taps(static_cast<size_t>(out));
  const float scale = static_cast<float>(in) / static_cast<float>(out);
  for (int d = 0; d < out; ++d) {
    float src = scale * (static_cast<float>(d) + 0.5f) - 0.5f;
    if (src < 0.0f) src = 0.0f;
    const int i0 = std::min(static_cast<int>(src), in - 1);
    const int i1 = i0 < in - 1 ? i0 + 1 : i0;
    const float w1 = std::min(std::max(src - static_cast<float>(i0), 0.0f), 1.0f);
    taps[static_cast<size_t>(d)] = Tap{i0, i1, 1.0f - w1, w1};
  }
  return taps;
}

// One source row resampled horizontally into three planar rows (R, G, B; unscaled), so
// the vertical pass below reads and writes contiguous memory and vectorizes.
void HorizontalPass(const uint8_t* row, const std::vector<Tap>& taps, float* out) {
  const size_t n = taps.size();
  float* r = out;
  float* g = out + n;
  float* b = out + 2 * n;
  for (size_t j = 0; j < n; ++j) {
    const Tap& t = taps[j];
    const uint8_t* p0 = row + 3 * static_cast<size_t>(t.i0);
    const uint8_t* p1 = row + 3 * static_cast<size_t>(t.i1);
    r[j] = t.w0 * static_cast<float>(p0[0]) + t.w1 * static_cast<float>(p1[0]);
    g[j] = t.w0 * static_cast<float>(p0[1]) + t.w1 * static_cast<float>(p1[1]);
    b[j] = t.w0 * static_cast<float>(p0[2]) + t.w1 * static_cast<float>(p1[2]);
  }
}

// Writes −1 everywhere outside the content rectangle, so no element is left unwritten and
// the content is never written twice.
void FillPadding(const PadGeometry& g, int size, float* out_chw) {
  const size_t s = static_cast<size_t>(size);
  for (size_t c = 0; c < 3; ++c) {
    float* plane = out_chw + c * s * s;
    for (int y = 0; y < size; ++y) {
      float* row = plane + static_cast<size_t>(y) * s;
      if (y < g.top || y >= g.top + g.content_height) {
        std::fill(row, row + s, kPadValue);
      } else {
        std::fill(row, row + g.left, kPadValue);
        std::fill(row + g.left + g.content_width, row + s, kPadValue);
      }
    }
  }
}

void CopyContent(const uint8_t* rgb_hwc, const PadGeometry& g, int size, float* out_chw) {
  const auto& table = ScaledPixelTable();
  const size_t s = static_cast<size_t>(size);
  const size_t w = static_cast<size_t>(g.content_width);
  for (int y = 0; y < g.content_height; ++y) {
    const uint8_t* src = rgb_hwc + static_cast<size_t>(y) * w * 3;
    const size_t offset = static_cast<size_t>(g.top + y) * s + static_cast<size_t>(g.left);
    float* r = out_chw + offset;
    float* gr = out_chw + s * s + offset;
    float* b = out_chw + 2 * s * s + offset;
    for (size_t x = 0; x < w; ++x) {
      r[x] = table[src[3 * x + 0]];
      gr[x] = table[src[3 * x + 1]];
      b[x] = table[src[3 * x + 2]];
    }
  }
}

void ResampleContent(const uint8_t* rgb_hwc, int width, int height, const PadGeometry& g, int size, float* out_chw) {
  const std::vector<Tap> col_taps = LinearTaps(width, g.content_width);
  const std::vector<Tap> row_taps = LinearTaps(height, g.content_height);
  const size_t row_floats = static_cast<size_t>(g.content_width) * 3;
  const size_t src_stride = static_cast<size_t>(width) * 3;

  // Two horizontally resampled source rows, tagged with the source row they hold; adjacent
  // output rows usually share one, so each source row is resampled about once.
  std::vector<float> storage(2 * row_floats);
  float* buffers[2] = {storage.data(), storage.data() + row_floats};
  int tags[2] = {-1, -1};
  auto source_row = [&](int r, int keep) -> const float* {
    for (int k = 0; k < 2; ++k) {
      if (tags[k] == r) return buffers[k];
    }
    const int k = tags[0] == keep ? 1 : 0;
    HorizontalPass(rgb_hwc + static_cast<size_t>(r) * src_stride, col_taps, buffers[k]);
    tags[k] = r;
    return buffers[k];
  };

  const size_t s = static_cast<size_t>(size);
  const size_t w = static_cast<size_t>(g.content_width);
  for (int y = 0; y < g.content_height; ++y) {
    const Tap& t = row_taps[static_cast<size_t>(y)];
    const float* top = source_row(t.i0, /*keep=*/-1);
    const float* bottom = source_row(t.i1, /*keep=*/t.i0);
    const size_t offset = static_cast<size_t>(g.top + y) * s + static_cast<size_t>(g.left);
    for (size_t c = 0; c < 3; ++c) {
      const float* a = top + c * w;
      const float* b = bottom + c * w;
      float* dst = out_chw + c * s * s + offset;
      for (size_t x = 0; x < w; ++x) {
        // A multiply rather than openpi's /255·2: cheaper, and within 1 ulp of it (copies,
        // which are exact, keep the division through the table).
        dst[x] = (t.w0 * a[x] + t.w1 * b[x]) * kScale - 1.0f;
      }
    }
  }
}

}  // namespace

PadGeometry ComputePadGeometry(int width, int height, int size) {
  // Double precision and truncation, exactly openpi's
  //   ratio = max(cur_width / width, cur_height / height); resized = int(cur / ratio)
  const double ratio = std::max(static_cast<double>(width) / size, static_cast<double>(height) / size);
  PadGeometry g;
  g.content_width = static_cast<int>(static_cast<double>(width) / ratio);
  g.content_height = static_cast<int>(static_cast<double>(height) / ratio);
  g.left = (size - g.content_width) / 2;
  g.top = (size - g.content_height) / 2;
  return g;
}

void ResizeWithPad(const uint8_t* rgb_hwc, int width, int height, int size, float* out_chw) {
  assert(rgb_hwc != nullptr && out_chw != nullptr);
  assert(width >= 1 && height >= 1 && size >= 1);
  const PadGeometry g = ComputePadGeometry(width, height, size);
  FillPadding(g, size, out_chw);
  if (g.content_width < 1 || g.content_height < 1) return;  // too thin to keep a pixel row
  if (g.content_width == width && g.content_height == height) {
    CopyContent(rgb_hwc, g, size, out_chw);
  } else {
    ResampleContent(rgb_hwc, width, height, g, size, out_chw);
  }
}

}  // namespace seam
