#include "server/preprocess/image_decoder.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <random>
#include <string>

#include "server/preprocess/test_images.h"

namespace seam {
namespace {

using test_images::EncodeJpeg;
using test_images::EncodePng;
using test_images::HandmadePng;
using test_images::TestPattern;

::testing::AssertionResult IsInvalidWith(const Status& status, std::initializer_list<const char*> parts) {
  if (status.code() != StatusCode::kInvalidArgument) {
    return ::testing::AssertionFailure() << "expected INVALID_ARGUMENT, got " << status.ToString();
  }
  for (const char* part : parts) {
    if (status.message().find(part) == std::string::npos) {
      return ::testing::AssertionFailure() << "'" << part << "' not in: " << status.message();
    }
  }
  return ::testing::AssertionSuccess();
}

double MeanAbsDifference(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += std::abs(int{a[i]} - int{b[i]});
  return sum / static_cast<double>(a.size());
}

// Rewrites the frame size in a JPEG's SOF0 segment, walking the marker segments properly.
void PatchJpegSize(std::vector<uint8_t>& jpeg, uint16_t width, uint16_t height) {
  size_t p = 2;  // after SOI
  while (p + 4 <= jpeg.size() && jpeg[p] == 0xFF) {
    const uint8_t marker = jpeg[p + 1];
    const size_t length = (size_t{jpeg[p + 2]} << 8) | jpeg[p + 3];
    if (marker == 0xC0) {
      jpeg[p + 5] = static_cast<uint8_t>(height >> 8);
      jpeg[p + 6] = static_cast<uint8_t>(height);
      jpeg[p + 7] = static_cast<uint8_t>(width >> 8);
      jpeg[p + 8] = static_cast<uint8_t>(width);
      return;
    }
    p += 2 + length;
  }
  FAIL() << "no SOF0 segment";
}

TEST(DetectImageFormatTest, ByMagicBytes) {
  const uint8_t jpeg[] = {0xFF, 0xD8, 0xFF, 0xE0};
  const uint8_t png[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  const uint8_t gif[] = {'G', 'I', 'F', '8', '9', 'a'};
  EXPECT_EQ(DetectImageFormat(jpeg, sizeof jpeg), ImageFormat::kJpeg);
  EXPECT_EQ(DetectImageFormat(png, sizeof png), ImageFormat::kPng);
  EXPECT_EQ(DetectImageFormat(gif, sizeof gif), ImageFormat::kUnknown);
  EXPECT_EQ(DetectImageFormat(png, 7), ImageFormat::kUnknown);  // signature cut short
  EXPECT_EQ(DetectImageFormat(nullptr, 0), ImageFormat::kUnknown);
}

TEST(DecodeImageTest, JpegRoundTrip) {
  const auto rgb = TestPattern(64, 48, 1);
  auto jpeg = EncodeJpeg(rgb.data(), 64, 48, 3, 95);
  ASSERT_TRUE(jpeg.ok()) << jpeg.status().ToString();
  auto image = DecodeImage(jpeg->data(), jpeg->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->width, 64);
  EXPECT_EQ(image->height, 48);
  ASSERT_EQ(image->pixels.size(), 64u * 48u * 3u);
  EXPECT_LT(MeanAbsDifference(image->pixels, rgb), 10.0);  // lossy (noise, 4:2:0), same picture
}

TEST(DecodeImageTest, GrayscaleJpegBecomesRgb) {
  std::vector<uint8_t> gray(32 * 16);
  for (size_t i = 0; i < gray.size(); ++i) gray[i] = static_cast<uint8_t>(i * 7);
  auto jpeg = EncodeJpeg(gray.data(), 32, 16, 1, 95);
  ASSERT_TRUE(jpeg.ok());
  auto image = DecodeImage(jpeg->data(), jpeg->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  ASSERT_EQ(image->pixels.size(), 32u * 16u * 3u);
  for (size_t i = 0; i < gray.size(); ++i) {
    EXPECT_EQ(image->pixels[3 * i], image->pixels[3 * i + 1]);
    EXPECT_EQ(image->pixels[3 * i], image->pixels[3 * i + 2]);
  }
}

TEST(DecodeImageTest, PngRgbIsExact) {
  const auto rgb = TestPattern(37, 21, 2);
  auto png = EncodePng(rgb.data(), 37, 21, 3);
  ASSERT_TRUE(png.ok()) << png.status().ToString();
  auto image = DecodeImage(png->data(), png->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->width, 37);
  EXPECT_EQ(image->height, 21);
  EXPECT_EQ(image->pixels, rgb);
}

TEST(DecodeImageTest, PngAlphaIsDroppedNotComposited) {
  // Colours under alpha 0, 128 and 255 come back as they are, as PIL's convert("RGB") does.
  const std::vector<uint8_t> rgba = {200, 100, 50, 0, 10, 20, 30, 128, 255, 255, 255, 255};
  auto png = EncodePng(rgba.data(), 3, 1, 4);
  ASSERT_TRUE(png.ok());
  auto image = DecodeImage(png->data(), png->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{200, 100, 50, 10, 20, 30, 255, 255, 255}));
}

TEST(DecodeImageTest, PngGrayAndGrayAlphaExpandToRgb) {
  const std::vector<uint8_t> gray = {0, 77, 255};
  auto png = EncodePng(gray.data(), 3, 1, 1);
  ASSERT_TRUE(png.ok());
  auto image = DecodeImage(png->data(), png->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{0, 0, 0, 77, 77, 77, 255, 255, 255}));

  const std::vector<uint8_t> gray_alpha = {90, 0, 180, 255};
  png = EncodePng(gray_alpha.data(), 2, 1, 2);
  ASSERT_TRUE(png.ok());
  image = DecodeImage(png->data(), png->size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{90, 90, 90, 180, 180, 180}));
}

TEST(DecodeImageTest, Png16BitWithoutGammaScalesToEightBits) {
  // One row of three RGB pixels, 16-bit big-endian samples; filter byte 0 first.
  const std::vector<uint8_t> raw = {0,    0x00, 0x00, 0x80, 0x00, 0xFF, 0xFF,  // 0, 0x8000, 0xFFFF
                                    0xFF, 0xFF, 0x00, 0x00, 0x80, 0x00, 0x40, 0x00, 0x40, 0x00, 0x40, 0x00};  // 0x4000
  const auto png = HandmadePng(3, 1, 16, /*color_type=RGB*/ 2, raw);
  auto image = DecodeImage(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  // Read as sRGB-encoded samples (not linear): the top byte, up to rounding.
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{0, 128, 255, 255, 0, 128, 64, 64, 64}));
}

TEST(DecodeImageTest, Png16BitRgbaAndGray) {
  const std::vector<uint8_t> rgba = {0, 0xFF, 0xFF, 0x80, 0x00, 0x00, 0x00, 0x00, 0x00};  // alpha 0
  auto png = HandmadePng(1, 1, 16, /*color_type=RGBA*/ 6, rgba);
  auto image = DecodeImage(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{255, 128, 0}));

  const std::vector<uint8_t> gray = {0, 0x80, 0x00, 0xFF, 0xFF};
  png = HandmadePng(2, 1, 16, /*color_type=gray*/ 0, gray);
  image = DecodeImage(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{128, 128, 128, 255, 255, 255}));
}

TEST(DecodeImageTest, RejectsEmptyInput) {
  const uint8_t byte = 0xFF;
  EXPECT_TRUE(IsInvalidWith(DecodeImage(nullptr, 0).status(), {"empty"}));
  EXPECT_TRUE(IsInvalidWith(DecodeImage(&byte, 0).status(), {"empty"}));
}

TEST(DecodeImageTest, RejectsUnknownFormat) {
  const uint8_t gif[] = {'G', 'I', 'F', '8', '9', 'a', 1, 0};
  EXPECT_TRUE(IsInvalidWith(DecodeImage(gif, sizeof gif).status(), {"neither JPEG nor PNG", "8 bytes", "47 49 46 38"}));
}

TEST(DecodeImageTest, RejectsEveryTruncationOfAJpeg) {
  const auto rgb = TestPattern(40, 30, 3);
  auto jpeg = EncodeJpeg(rgb.data(), 40, 30);
  ASSERT_TRUE(jpeg.ok());
  // Every prefix short of the end-of-image marker, a few bytes apart: an error, never a crash
  // and never a half-grey "success".
  for (size_t n = 1; n + 2 < jpeg->size(); n += n < 64 ? 1 : 13) {
    std::vector<uint8_t> cut(jpeg->begin(), jpeg->begin() + static_cast<std::ptrdiff_t>(n));
    auto image = DecodeImage(cut.data(), cut.size());
    ASSERT_FALSE(image.ok()) << "prefix of " << n << " bytes decoded";
    EXPECT_TRUE(IsInvalidWith(image.status(), {"JPEG"})) << n;
  }
  const std::vector<uint8_t> half(jpeg->begin(), jpeg->begin() + static_cast<std::ptrdiff_t>(jpeg->size() / 2));
  EXPECT_TRUE(IsInvalidWith(DecodeImage(half.data(), half.size()).status(), {"corrupt or truncated JPEG"}));
}

TEST(DecodeImageTest, RejectsEveryTruncationOfAPng) {
  const auto rgb = TestPattern(40, 30, 4);
  auto png = EncodePng(rgb.data(), 40, 30, 3);
  ASSERT_TRUE(png.ok());
  for (size_t n = 1; n < png->size(); n += n < 64 ? 1 : 7) {
    std::vector<uint8_t> cut(png->begin(), png->begin() + static_cast<std::ptrdiff_t>(n));
    auto image = DecodeImage(cut.data(), cut.size());
    // The last 12 bytes are IEND: a file cut inside it still holds every pixel, and libpng
    // (like every viewer) accepts it. Anything shorter must fail.
    if (n + 12 > png->size()) continue;
    ASSERT_FALSE(image.ok()) << "prefix of " << n << " bytes decoded";
    EXPECT_TRUE(IsInvalidWith(image.status(), {"PNG"})) << n;
  }
}

TEST(DecodeImageTest, CorruptBytesNeverCrash) {
  const auto rgb = TestPattern(48, 32, 5);
  auto jpeg = EncodeJpeg(rgb.data(), 48, 32);
  auto png = EncodePng(rgb.data(), 48, 32, 3);
  ASSERT_TRUE(jpeg.ok() && png.ok());
  std::mt19937 rng(7);
  for (const std::vector<uint8_t>* file : {&*jpeg, &*png}) {
    for (int trial = 0; trial < 300; ++trial) {
      std::vector<uint8_t> bad = *file;
      std::uniform_int_distribution<size_t> where(8, bad.size() - 1);
      for (int k = 0; k < 1 + trial % 4; ++k) bad[where(rng)] ^= static_cast<uint8_t>(1 + rng() % 255);
      auto image = DecodeImage(bad.data(), bad.size());
      if (image.ok()) {
        // JPEG entropy data survives many flips; what decodes must still be well formed.
        EXPECT_EQ(image->pixels.size(), static_cast<size_t>(image->width) * static_cast<size_t>(image->height) * 3);
      } else {
        EXPECT_EQ(image.status().code(), StatusCode::kInvalidArgument);
      }
    }
  }
}

TEST(DecodeImageTest, PngWithBadCrcIsRejected) {
  const auto rgb = TestPattern(8, 8, 6);
  auto png = EncodePng(rgb.data(), 8, 8, 3);
  ASSERT_TRUE(png.ok());
  std::vector<uint8_t> bad = *png;
  bad[8 + 8 + 13 + 2] ^= 0x01;  // inside IHDR's CRC
  EXPECT_TRUE(IsInvalidWith(DecodeImage(bad.data(), bad.size()).status(), {"PNG", "CRC"}));
}

TEST(DecodeImageTest, RejectsHugeJpegFromItsHeader) {
  const auto rgb = TestPattern(16, 16, 7);
  auto jpeg = EncodeJpeg(rgb.data(), 16, 16);
  ASSERT_TRUE(jpeg.ok());
  PatchJpegSize(*jpeg, 5000, 5000);
  EXPECT_TRUE(IsInvalidWith(DecodeImage(jpeg->data(), jpeg->size()).status(),
                            {"JPEG image is 5000x5000 pixels", "limit is 4096x4096"}));
  PatchJpegSize(*jpeg, 4097, 16);
  EXPECT_TRUE(IsInvalidWith(DecodeImage(jpeg->data(), jpeg->size()).status(), {"4097x16"}));
}

TEST(DecodeImageTest, RejectsHugePngFromItsHeader) {
  // The IDAT holds 1 byte: the size check must come before libpng allocates or inflates.
  const auto png = HandmadePng(5000, 5000, 8, 2, {0});
  EXPECT_TRUE(IsInvalidWith(DecodeImage(png.data(), png.size()).status(),
                            {"PNG image is 5000x5000 pixels", "limit is 4096x4096"}));
  const auto tall = HandmadePng(1, 4097, 8, 2, {0});
  EXPECT_TRUE(IsInvalidWith(DecodeImage(tall.data(), tall.size()).status(), {"1x4097"}));
}

TEST(DecodeImageTest, AcceptsTheLimitItself) {
  std::vector<uint8_t> raw;
  raw.push_back(0);
  raw.resize(1 + 4096 * 3, 9);
  const auto png = HandmadePng(4096, 1, 8, 2, raw);
  auto image = DecodeImage(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status().ToString();
  EXPECT_EQ(image->width, 4096);
  EXPECT_EQ(image->height, 1);
}

TEST(DecodeImageTest, DecoderStaysUsableAfterAnError) {
  const auto rgb = TestPattern(20, 10, 8);
  auto jpeg = EncodeJpeg(rgb.data(), 20, 10);
  ASSERT_TRUE(jpeg.ok());
  const std::vector<uint8_t> cut(jpeg->begin(), jpeg->begin() + 100);
  ASSERT_FALSE(DecodeImage(cut.data(), cut.size()).ok());
  RgbImage image;
  ASSERT_TRUE(DecodeImageInto(jpeg->data(), jpeg->size(), &image).ok());
  EXPECT_EQ(image.width, 20);
  EXPECT_EQ(image.height, 10);
}

// The bytes of `jpeg` without its DQT (quantization table) segments: a valid "abbreviated"
// stream that only decodes with tables left over from an earlier image.
std::vector<uint8_t> WithoutQuantizationTables(const std::vector<uint8_t>& jpeg) {
  std::vector<uint8_t> out(jpeg.begin(), jpeg.begin() + 2);  // SOI
  size_t p = 2;
  while (p + 4 <= jpeg.size() && jpeg[p] == 0xFF && jpeg[p + 1] != 0xDA) {
    const size_t length = (size_t{jpeg[p + 2]} << 8) | jpeg[p + 3];
    if (jpeg[p + 1] != 0xDB) out.insert(out.end(), jpeg.begin() + p, jpeg.begin() + p + 2 + length);
    p += 2 + length;
  }
  out.insert(out.end(), jpeg.begin() + p, jpeg.end());  // SOS, the scan, EOI
  return out;
}

// Regression (found by tests/fuzz/fuzz_image_decoder): a reused decoder handle kept the
// previous file's tables, so a table-less JPEG was refused on a fresh thread but decoded with
// another request's tables after it.
TEST(DecodeImageTest, NoTablesCarryOverFromThePreviousFile) {
  const auto rgb = TestPattern(24, 16, 3);
  auto jpeg = EncodeJpeg(rgb.data(), 24, 16);
  ASSERT_TRUE(jpeg.ok());
  const std::vector<uint8_t> abbreviated = WithoutQuantizationTables(*jpeg);
  ASSERT_LT(abbreviated.size(), jpeg->size()) << "the encoder wrote no DQT segment";
  const Status alone = DecodeImage(abbreviated.data(), abbreviated.size()).status();
  EXPECT_TRUE(IsInvalidWith(alone, {"JPEG"}));
  ASSERT_TRUE(DecodeImage(jpeg->data(), jpeg->size()).ok());
  const Status after_valid = DecodeImage(abbreviated.data(), abbreviated.size()).status();
  EXPECT_TRUE(IsInvalidWith(after_valid, {"JPEG"})) << "decoded with the tables of the file before it";
}

}  // namespace
}  // namespace seam
