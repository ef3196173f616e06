#include "server/preprocess/image_resize.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "server/preprocess/test_images.h"

namespace seam {
namespace {

float Scaled(float x) { return x / 255.0f * 2.0f - 1.0f; }

// out[c][y][x] of a CHW [3, size, size] buffer.
float At(const std::vector<float>& out, int size, int c, int y, int x) {
  return out[(static_cast<size_t>(c) * static_cast<size_t>(size) + static_cast<size_t>(y)) * static_cast<size_t>(size) +
             static_cast<size_t>(x)];
}

std::vector<float> Resize(const std::vector<uint8_t>& rgb, int width, int height, int size) {
  std::vector<float> out(3 * static_cast<size_t>(size) * static_cast<size_t>(size),
                         std::numeric_limits<float>::quiet_NaN());
  ResizeWithPad(rgb.data(), width, height, size, out.data());
  return out;
}

void ExpectEveryElementWritten(const std::vector<float>& out) {
  for (size_t i = 0; i < out.size(); ++i) {
    ASSERT_FALSE(std::isnan(out[i])) << "element " << i << " never written";
    ASSERT_GE(out[i], -1.0f);
    ASSERT_LE(out[i], 1.0f);
  }
}

TEST(PadGeometryTest, OpenpiPlacement) {
  const PadGeometry wide = ComputePadGeometry(448, 224, 224);
  EXPECT_EQ(wide.content_width, 224);
  EXPECT_EQ(wide.content_height, 112);
  EXPECT_EQ(wide.left, 0);
  EXPECT_EQ(wide.top, 56);

  const PadGeometry vga = ComputePadGeometry(640, 480, 224);
  EXPECT_EQ(vga.content_width, 224);
  EXPECT_EQ(vga.content_height, 168);
  EXPECT_EQ(vga.top, 28);

  const PadGeometry portrait = ComputePadGeometry(480, 640, 224);
  EXPECT_EQ(portrait.content_width, 168);
  EXPECT_EQ(portrait.content_height, 224);
  EXPECT_EQ(portrait.left, 28);
  EXPECT_EQ(portrait.top, 0);

  // The odd row of padding goes to the bottom: divmod(224 − 126, 2) = (49, 0) for 720p,
  // and for 1×4 into 4 the single content row sits at top = 1 with two rows below.
  const PadGeometry hd = ComputePadGeometry(1280, 720, 224);
  EXPECT_EQ(hd.content_height, 126);
  EXPECT_EQ(hd.top, 49);
  const PadGeometry thin = ComputePadGeometry(4, 1, 4);
  EXPECT_EQ(thin.content_height, 1);
  EXPECT_EQ(thin.top, 1);

  // openpi's int(w / (w / 224)) truncates 223.99999999999997 for a 9×9 image; we keep it.
  const PadGeometry nine = ComputePadGeometry(9, 9, 224);
  EXPECT_EQ(nine.content_width, 223);
  EXPECT_EQ(nine.content_height, 223);
  EXPECT_EQ(nine.left, 0);
}

TEST(ResizeWithPadTest, TwoToOneImageGetsBlackBarsTopAndBottom) {
  std::vector<uint8_t> rgb(448 * 224 * 3);
  for (size_t i = 0; i < rgb.size(); i += 3) {
    rgb[i] = 200;
    rgb[i + 1] = 100;
    rgb[i + 2] = 0;
  }
  const auto out = Resize(rgb, 448, 224, 224);
  ExpectEveryElementWritten(out);
  for (int c = 0; c < 3; ++c) {
    const float inside = Scaled(c == 0 ? 200.0f : c == 1 ? 100.0f : 0.0f);
    for (int y = 0; y < 224; ++y) {
      const bool bar = y < 56 || y >= 168;
      for (int x = 0; x < 224; ++x) {
        if (bar) {
          ASSERT_EQ(At(out, 224, c, y, x), -1.0f) << c << "," << y << "," << x;
        } else {
          ASSERT_NEAR(At(out, 224, c, y, x), inside, 1e-6f) << c << "," << y << "," << x;
        }
      }
    }
  }
}

TEST(ResizeWithPadTest, HandComputedDownsample) {
  // 4×2 -> size 2: content 2×1 at the top, one black row below. Scale 2 in both axes puts
  // every output centre between four input pixels with weights 1/4 each.
  const std::vector<uint8_t> rgb = {0,   255, 10, 40,  215, 10, 80,  175, 10, 120, 135, 10,   // row 0
                                    160, 95,  10, 200, 55,  10, 240, 15,  10, 255, 0,   10};  // row 1
  const auto out = Resize(rgb, 4, 2, 2);
  ExpectEveryElementWritten(out);
  EXPECT_FLOAT_EQ(At(out, 2, 0, 0, 0), Scaled((0 + 40 + 160 + 200) / 4.0f));    // 100
  EXPECT_FLOAT_EQ(At(out, 2, 0, 0, 1), Scaled((80 + 120 + 240 + 255) / 4.0f));  // 173.75
  EXPECT_FLOAT_EQ(At(out, 2, 1, 0, 0), Scaled((255 + 215 + 95 + 55) / 4.0f));   // 155
  EXPECT_FLOAT_EQ(At(out, 2, 1, 0, 1), Scaled((175 + 135 + 15 + 0) / 4.0f));    // 81.25
  EXPECT_FLOAT_EQ(At(out, 2, 2, 0, 0), Scaled(10.0f));
  EXPECT_FLOAT_EQ(At(out, 2, 2, 0, 1), Scaled(10.0f));
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(At(out, 2, c, 1, 0), -1.0f);
    EXPECT_EQ(At(out, 2, c, 1, 1), -1.0f);
  }
}

TEST(ResizeWithPadTest, HandComputedUpsample) {
  // 2×1 (black, white) -> size 4: content 4×2 at rows 1..2. Source x = (dst + 0.5)/2 − 0.5
  // = −0.25 (clamped to 0), 0.25, 0.75, 1.25 (edge-repeated): 0, 63.75, 191.25, 255.
  const std::vector<uint8_t> rgb = {0, 0, 0, 255, 255, 255};
  const auto out = Resize(rgb, 2, 1, 4);
  ExpectEveryElementWritten(out);
  const float expected[4] = {-1.0f, -0.5f, 0.5f, 1.0f};
  for (int c = 0; c < 3; ++c) {
    for (int x = 0; x < 4; ++x) {
      EXPECT_EQ(At(out, 4, c, 0, x), -1.0f);  // padding
      EXPECT_FLOAT_EQ(At(out, 4, c, 1, x), expected[x]);
      EXPECT_FLOAT_EQ(At(out, 4, c, 2, x), expected[x]);
      EXPECT_EQ(At(out, 4, c, 3, x), -1.0f);  // padding
    }
  }
}

TEST(ResizeWithPadTest, SameSizeIsAnExactCopy) {
  const auto rgb = test_images::TestPattern(224, 224, 11);
  const auto out = Resize(rgb, 224, 224, 224);
  for (int y = 0; y < 224; ++y) {
    for (int x = 0; x < 224; ++x) {
      for (int c = 0; c < 3; ++c) {
        const uint8_t v = rgb[(static_cast<size_t>(y) * 224 + static_cast<size_t>(x)) * 3 + static_cast<size_t>(c)];
        ASSERT_EQ(At(out, 224, c, y, x), Scaled(static_cast<float>(v)));  // bit for bit
      }
    }
  }
}

TEST(ResizeWithPadTest, ContentAtInputSizeIsCopiedIntoThePaddedSquare) {
  // 224×100 into 224: ratio 1, so no resampling, just padding (top = 62).
  const auto rgb = test_images::TestPattern(224, 100, 12);
  const auto out = Resize(rgb, 224, 100, 224);
  ExpectEveryElementWritten(out);
  EXPECT_EQ(At(out, 224, 0, 61, 5), -1.0f);
  EXPECT_EQ(At(out, 224, 0, 162, 5), -1.0f);
  EXPECT_EQ(At(out, 224, 1, 62, 7), Scaled(rgb[7 * 3 + 1]));
  EXPECT_EQ(At(out, 224, 2, 161, 223), Scaled(rgb[(99 * 224 + 223) * 3 + 2]));
}

// A direct per-pixel evaluation of the contract, to check the cached two-pass kernel.
float ReferencePixel(const std::vector<uint8_t>& rgb, int width, int height, int cw, int ch, int x, int y, int c) {
  auto taps = [](int in, int out, int d, int* i0, int* i1, float* w1) {
    const float scale = static_cast<float>(in) / static_cast<float>(out);
    const float src = std::max(scale * (static_cast<float>(d) + 0.5f) - 0.5f, 0.0f);
    *i0 = std::min(static_cast<int>(src), in - 1);
    *i1 = std::min(*i0 + 1, in - 1);
    *w1 = src - static_cast<float>(*i0);
  };
  int x0, x1, y0, y1;
  float wx, wy;
  taps(width, cw, x, &x0, &x1, &wx);
  taps(height, ch, y, &y0, &y1, &wy);
  auto px = [&](int xx, int yy) {
    return static_cast<float>(rgb[(static_cast<size_t>(yy) * static_cast<size_t>(width) + static_cast<size_t>(xx)) * 3 +
                                  static_cast<size_t>(c)]);
  };
  const float top = (1 - wx) * px(x0, y0) + wx * px(x1, y0);
  const float bottom = (1 - wx) * px(x0, y1) + wx * px(x1, y1);
  return Scaled((1 - wy) * top + wy * bottom);
}

TEST(ResizeWithPadTest, MatchesADirectEvaluationOnCameraSizes) {
  struct Case {
    int width, height, size;
  };
  for (const Case k : {Case{640, 480, 224}, Case{480, 640, 224}, Case{100, 37, 64}, Case{17, 29, 64},
                       Case{1280, 720, 96}, Case{1, 1, 5}}) {
    const auto rgb = test_images::TestPattern(k.width, k.height, 13);
    const auto out = Resize(rgb, k.width, k.height, k.size);
    ExpectEveryElementWritten(out);
    const PadGeometry g = ComputePadGeometry(k.width, k.height, k.size);
    for (int c = 0; c < 3; ++c) {
      for (int y = 0; y < g.content_height; ++y) {
        for (int x = 0; x < g.content_width; ++x) {
          ASSERT_NEAR(At(out, k.size, c, g.top + y, g.left + x),
                      ReferencePixel(rgb, k.width, k.height, g.content_width, g.content_height, x, y, c), 2e-6f)
              << k.width << "x" << k.height << " -> " << k.size << " at " << c << "," << y << "," << x;
        }
      }
    }
  }
}

TEST(ResizeWithPadTest, TooThinToKeepARowIsAllBlack) {
  const std::vector<uint8_t> rgb(300 * 3, 255);
  const auto out = Resize(rgb, 300, 1, 224);  // content height int(1/(300/224)) = 0
  for (const float v : out) ASSERT_EQ(v, -1.0f);
}

}  // namespace
}  // namespace seam
