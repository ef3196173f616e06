#include "server/preprocess/observation_preprocessor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <thread>

#include "server/preprocess/image_resize.h"
#include "server/preprocess/test_images.h"

namespace seam {
namespace {

constexpr int kSize = 16;
constexpr size_t kSlot = 3 * kSize * kSize;

PreprocessorConfig TestConfig() {
  PreprocessorConfig config;
  config.cameras = {"base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"};
  config.image_size = kSize;
  config.max_tokens = 64;
  config.state_dim = 2;
  config.state_input = "discrete_in_prompt";
  config.state_q01 = {-1.0f, 0.0f};
  config.state_q99 = {1.0f, 10.0f};
  return config;
}

std::unique_ptr<ObservationPreprocessor> MakePreprocessor(PreprocessorConfig config = TestConfig()) {
  auto created = ObservationPreprocessor::Create(std::move(config), std::make_shared<ByteTokenizer>());
  EXPECT_TRUE(created.ok()) << created.status().ToString();
  return std::move(created).value();
}

// Owns the bytes the RawImage views point into.
struct Images {
  std::vector<uint8_t> left = test_images::TestPattern(32, 16, 1);  // raw pixels, 2:1
  std::vector<uint8_t> base = test_images::TestPattern(20, 20, 2);  // sent as PNG
  std::vector<uint8_t> base_png = test_images::EncodePng(base.data(), 20, 20, 3).value();

  RawImage Left() const {
    RawImage image;
    image.camera = "left_wrist_0_rgb";
    image.pixels = left.data();
    image.pixels_size = left.size();
    image.height = 16;
    image.width = 32;
    image.channels = 3;
    return image;
  }
  RawImage Base() const {
    RawImage image;
    image.camera = "base_0_rgb";
    image.encoded = base_png.data();
    image.encoded_size = base_png.size();
    return image;
  }
};

RawObservation GoodObservation(const Images& images) {
  RawObservation observation;
  observation.images = {images.Left(), images.Base()};
  observation.state = {0.3, 2.0};  // normalizes to ~0.3 and ~−0.6: bins 166 and 51
  observation.prompt = "  pick_up the cube\n";
  return observation;
}

std::vector<float> Resized(const std::vector<uint8_t>& rgb, int width, int height) {
  std::vector<float> out(kSlot);
  ResizeWithPad(rgb.data(), width, height, kSize, out.data());
  return out;
}

std::vector<float> SlotOf(const PreprocessedObservation& p, size_t k) {
  return std::vector<float>(p.images.begin() + static_cast<std::ptrdiff_t>(k * kSlot),
                            p.images.begin() + static_cast<std::ptrdiff_t>((k + 1) * kSlot));
}

TEST(PreprocessorConfigTest, FromManifest) {
  BundleManifest manifest;
  manifest.cameras = {"a", "b"};
  manifest.image_size = 224;
  manifest.max_tokens = 200;
  manifest.state_dim = 3;
  manifest.state_input = "none";
  manifest.state_stats.q01 = {1, 2, 3};
  manifest.state_stats.q99 = {4, 5, 6};
  const PreprocessorConfig config = PreprocessorConfig::FromManifest(manifest);
  EXPECT_EQ(config.cameras, manifest.cameras);
  EXPECT_EQ(config.image_size, 224);
  EXPECT_EQ(config.max_tokens, 200);
  EXPECT_EQ(config.state_dim, 3);
  EXPECT_EQ(config.state_input, "none");
  EXPECT_EQ(config.state_q01, (std::vector<float>{1, 2, 3}));
  EXPECT_EQ(config.state_q99, (std::vector<float>{4, 5, 6}));
}

TEST(ObservationPreprocessorTest, AssemblesTheModelInputs) {
  const Images images;
  const auto preprocessor = MakePreprocessor();
  auto out = preprocessor->Preprocess(GoodObservation(images));
  ASSERT_TRUE(out.ok()) << out.status().ToString();

  ASSERT_EQ(out->images.size(), 3 * kSlot);
  EXPECT_EQ(out->image_mask, (std::vector<uint8_t>{1, 1, 0}));
  EXPECT_EQ(SlotOf(*out, 0), Resized(images.base, 20, 20));  // PNG is lossless
  EXPECT_EQ(SlotOf(*out, 1), Resized(images.left, 32, 16));
  for (const float v : SlotOf(*out, 2)) ASSERT_EQ(v, -1.0f);  // missing camera: black

  ASSERT_EQ(out->normalized_state.size(), 2u);
  EXPECT_NEAR(out->normalized_state[0], 0.3f, 1e-5f);
  EXPECT_NEAR(out->normalized_state[1], -0.6f, 1e-5f);

  const std::string text = "Task: pick up the cube, State: 166 51;\nAction: ";
  const std::vector<int64_t> expected = ByteTokenizer().Encode(text, true).value();
  ASSERT_EQ(out->tokens.size(), 64u);
  ASSERT_EQ(out->token_mask.size(), 64u);
  for (size_t i = 0; i < 64; ++i) {
    EXPECT_EQ(out->tokens[i], i < expected.size() ? expected[i] : 0) << i;
    EXPECT_EQ(out->token_mask[i], i < expected.size() ? 1 : 0) << i;
  }
}

TEST(ObservationPreprocessorTest, JpegCameraIsDecodedAndResized) {
  const auto rgb = test_images::TestPattern(64, 48, 3);
  const auto jpeg = test_images::EncodeJpeg(rgb.data(), 64, 48, 3, 95).value();
  RawObservation observation;
  RawImage image;
  image.camera = "right_wrist_0_rgb";
  image.encoded = jpeg.data();
  image.encoded_size = jpeg.size();
  observation.images = {image};
  observation.state = {0.0, 0.0};
  const auto preprocessor = MakePreprocessor();
  auto out = preprocessor->Preprocess(observation);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->image_mask, (std::vector<uint8_t>{0, 0, 1}));
  const auto reference = Resized(rgb, 64, 48);  // the uncompressed original
  const auto slot = SlotOf(*out, 2);
  double error = 0;
  for (size_t i = 0; i < kSlot; ++i) error += std::abs(slot[i] - reference[i]);
  EXPECT_LT(error / kSlot, 0.05);  // JPEG at q95, in [−1, 1] units
  EXPECT_EQ(slot[0], -1.0f);       // 4:3 -> rows 0..1 are padding
}

TEST(ObservationPreprocessorTest, StateInputNoneIgnoresTheStateInThePrompt) {
  PreprocessorConfig config = TestConfig();
  config.state_input = "none";
  const auto preprocessor = MakePreprocessor(config);
  RawObservation observation;
  observation.state = {1.0, 10.0};
  observation.prompt = "go";
  auto out = preprocessor->Preprocess(observation);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(std::vector<int64_t>(out->tokens.begin(), out->tokens.begin() + 5),
            (std::vector<int64_t>{1, 3 + 'g', 3 + 'o', 3 + '\n', 0}));
  EXPECT_NEAR(out->normalized_state[1], 1.0f, 1e-5f);  // still normalized for the caller
  EXPECT_EQ(out->image_mask, (std::vector<uint8_t>{0, 0, 0}));
}

TEST(ObservationPreprocessorTest, ReusedOutputHasNoStaleData) {
  const Images images;
  const auto preprocessor = MakePreprocessor();
  PreprocessedObservation out;
  ASSERT_TRUE(preprocessor->PreprocessInto(GoodObservation(images), &out).ok());
  RawObservation second;
  second.state = {0.0, 0.0};
  second.prompt = "x";
  ASSERT_TRUE(preprocessor->PreprocessInto(second, &out).ok());
  EXPECT_EQ(out.image_mask, (std::vector<uint8_t>{0, 0, 0}));
  for (const float v : out.images) ASSERT_EQ(v, -1.0f);
  const auto expected = ByteTokenizer().Encode("Task: x, State: 127 0;\nAction: ", true).value();
  EXPECT_EQ(std::vector<int64_t>(out.tokens.begin(), out.tokens.begin() + static_cast<std::ptrdiff_t>(expected.size())),
            expected);
  EXPECT_EQ(out.tokens[expected.size()], 0);
  EXPECT_EQ(out.token_mask[expected.size()], 0);
}

TEST(ObservationPreprocessorTest, CheapErrorsComeBeforeDecoding) {
  // A corrupt image and a bad state: the state is reported, no decoding was attempted.
  const std::vector<uint8_t> junk = {0xFF, 0xD8, 0xFF, 0x00};
  RawObservation observation;
  RawImage image;
  image.camera = "base_0_rgb";
  image.encoded = junk.data();
  image.encoded_size = junk.size();
  observation.images = {image};
  observation.state = {0.0};
  auto out = MakePreprocessor()->Preprocess(observation);
  ASSERT_FALSE(out.ok());
  EXPECT_NE(out.status().message().find("observation.state must have 2 values"), std::string::npos)
      << out.status().message();
}

TEST(ObservationPreprocessorTest, ConcurrentCallsAgree) {
  const auto rgb = test_images::TestPattern(80, 60, 4);
  const auto jpeg = test_images::EncodeJpeg(rgb.data(), 80, 60).value();
  const Images images;
  RawObservation observation = GoodObservation(images);
  RawImage right;
  right.camera = "right_wrist_0_rgb";
  right.encoded = jpeg.data();
  right.encoded_size = jpeg.size();
  observation.images.push_back(right);
  const auto preprocessor = MakePreprocessor();
  const auto reference = preprocessor->Preprocess(observation);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();

  std::vector<int> mismatches(4, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 40; ++i) {
        auto out = preprocessor->Preprocess(observation);
        if (!out.ok() || out->images != reference->images || out->tokens != reference->tokens) {
          ++mismatches[static_cast<size_t>(t)];
        }
      }
    });
  }
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(mismatches, (std::vector<int>{0, 0, 0, 0}));
}

// --- The error matrix: each bad request is INVALID_ARGUMENT naming the proto field. ---

struct BadRequest {
  const char* name;
  std::function<void(RawObservation&, const Images&)> mutate;
  std::vector<std::string> expected;  // substrings of the message
};

void PrintTo(const BadRequest& c, std::ostream* os) { *os << c.name; }

class ObservationPreprocessorRejectsTest : public ::testing::TestWithParam<BadRequest> {};

TEST_P(ObservationPreprocessorRejectsTest, NamesTheField) {
  const Images images;
  RawObservation observation = GoodObservation(images);
  GetParam().mutate(observation, images);
  auto out = MakePreprocessor()->Preprocess(observation);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kInvalidArgument) << out.status().ToString();
  for (const std::string& part : GetParam().expected) {
    EXPECT_NE(out.status().message().find(part), std::string::npos)
        << "'" << part << "' not in: " << out.status().message();
  }
}

const std::vector<uint8_t>& HugePng() {
  static const auto png = test_images::HandmadePng(5000, 20, 8, 2, {0});
  return png;
}
const std::vector<uint8_t>& ThinPng() {  // 300×1: no rows survive at size 16
  static const auto png = [] {
    std::vector<uint8_t> raw(1 + 300 * 3, 7);
    raw[0] = 0;
    return test_images::HandmadePng(300, 1, 8, 2, raw);
  }();
  return png;
}

INSTANTIATE_TEST_SUITE_P(
    BadRequests, ObservationPreprocessorRejectsTest,
    ::testing::Values(
        BadRequest{"UnknownCamera",
                   [](RawObservation& o, const Images&) { o.images[1].camera = "wrist"; },
                   {"observation.images[1].camera is \"wrist\"",
                    "expected one of: base_0_rgb, left_wrist_0_rgb, right_wrist_0_rgb"}},
        BadRequest{"DuplicateCamera",
                   [](RawObservation& o, const Images& i) {
                     o.images.push_back(i.Left());
                     o.images[2].camera = "base_0_rgb";
                   },
                   {"observation.images[2].camera \"base_0_rgb\" was already sent as "
                    "observation.images[1].camera"}},
        BadRequest{"BothPixelsAndEncoded",
                   [](RawObservation& o, const Images& i) { o.images[0].encoded = i.base_png.data(); },
                   {"observation.images[0] sets both pixels and encoded"}},
        BadRequest{"NeitherPixelsNorEncoded",
                   [](RawObservation& o, const Images&) { o.images[1].encoded = nullptr; },
                   {"observation.images[1] has neither pixels nor encoded"}},
        BadRequest{"FourChannels",
                   [](RawObservation& o, const Images&) {
                     o.images[0].channels = 4;
                     o.images[0].width = 24;
                   },
                   {"observation.images[0].pixels", "[height, width, 3]", "[16, 24, 4]"}},
        BadRequest{"ZeroWidth",
                   [](RawObservation& o, const Images&) { o.images[0].width = 0; },
                   {"observation.images[0].pixels has shape [16, 0, 3]", "[1, 4096]"}},
        BadRequest{"TooTall",
                   [](RawObservation& o, const Images&) { o.images[0].height = 5000; },
                   {"observation.images[0].pixels has shape [5000, 32, 3]"}},
        BadRequest{"ShapeOverflowsInt",
                   [](RawObservation& o, const Images&) { o.images[0].height = (int64_t{1} << 32) + 16; },
                   {"observation.images[0].pixels has shape [4294967312, 32, 3]"}},
        BadRequest{"ByteCountMismatch",
                   [](RawObservation& o, const Images&) { o.images[0].pixels_size -= 1; },
                   {"observation.images[0].pixels has 1535 bytes but shape [16, 32, 3] needs 1536"}},
        BadRequest{"TooElongatedPixels",
                   [](RawObservation& o, const Images&) {
                     o.images[0].width = 512;
                     o.images[0].height = 1;
                   },
                   {"observation.images[0].pixels is 512x1", "aspect ratio"}},
        BadRequest{"CorruptEncoded",
                   [](RawObservation& o, const Images&) { o.images[1].encoded_size = 60; },
                   {"observation.images[1].encoded: corrupt or truncated PNG"}},
        BadRequest{"EmptyEncoded",
                   [](RawObservation& o, const Images&) { o.images[1].encoded_size = 0; },
                   {"observation.images[1].encoded: image data is empty"}},
        BadRequest{"UnknownEncoding",
                   [](RawObservation& o, const Images& i) {
                     o.images[1].encoded = i.left.data();
                     o.images[1].encoded_size = 16;
                   },
                   {"observation.images[1].encoded: image data is neither JPEG nor PNG"}},
        BadRequest{"HugeEncoded",
                   [](RawObservation& o, const Images&) {
                     o.images[1].encoded = HugePng().data();
                     o.images[1].encoded_size = HugePng().size();
                   },
                   {"observation.images[1].encoded: PNG image is 5000x20 pixels", "limit is 4096x4096"}},
        BadRequest{"TooElongatedEncoded",
                   [](RawObservation& o, const Images&) {
                     o.images[1].encoded = ThinPng().data();
                     o.images[1].encoded_size = ThinPng().size();
                   },
                   {"observation.images[1].encoded is 300x1", "aspect ratio"}},
        BadRequest{"StateTooShort",
                   [](RawObservation& o, const Images&) { o.state = {1.0}; },
                   {"observation.state must have 2 values (state_dim), got 1"}},
        BadRequest{"StateTooLong",
                   [](RawObservation& o, const Images&) {
                     o.state = {1.0, 2.0, 3.0};
                   },
                   {"observation.state must have 2 values (state_dim), got 3"}},
        BadRequest{"StateNaN",
                   [](RawObservation& o, const Images&) { o.state[1] = std::numeric_limits<double>::quiet_NaN(); },
                   {"observation.state[1] must be finite, got nan"}},
        BadRequest{"StateInf",
                   [](RawObservation& o, const Images&) { o.state[0] = -std::numeric_limits<double>::infinity(); },
                   {"observation.state[0] must be finite, got -inf"}},
        BadRequest{"StateOutsideFloat",
                   [](RawObservation& o, const Images&) { o.state[0] = 1e300; },
                   {"observation.state[0] = 1.0000000000000001e+300 is outside the float32 range"}},
        BadRequest{"PromptTooLong",
                   [](RawObservation& o, const Images&) { o.prompt = std::string(40, 'a'); },
                   {"observation.prompt needs 72 tokens", "at most 64"}},
        BadRequest{"PromptNotUtf8",
                   [](RawObservation& o, const Images&) { o.prompt = "go\xFF"; },
                   {"observation.prompt must be valid UTF-8"}}),
    [](const auto& p) { return std::string(p.param.name); });

// --- Config validation. ---

struct BadConfig {
  const char* name;
  std::function<void(PreprocessorConfig&)> mutate;
  const char* expected;
};

void PrintTo(const BadConfig& c, std::ostream* os) { *os << c.name; }

class PreprocessorConfigRejectsTest : public ::testing::TestWithParam<BadConfig> {};

TEST_P(PreprocessorConfigRejectsTest, NamesTheField) {
  PreprocessorConfig config = TestConfig();
  GetParam().mutate(config);
  auto created = ObservationPreprocessor::Create(config, std::make_shared<ByteTokenizer>());
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(created.status().message().find(GetParam().expected), std::string::npos) << created.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    BadConfigs, PreprocessorConfigRejectsTest,
    ::testing::Values(
        BadConfig{"NoCameras", [](PreprocessorConfig& c) { c.cameras.clear(); }, "'cameras'"},
        BadConfig{"DuplicateCamera", [](PreprocessorConfig& c) { c.cameras[2] = c.cameras[0]; },
                  "names 'base_0_rgb' twice"},
        BadConfig{"ZeroImageSize", [](PreprocessorConfig& c) { c.image_size = 0; }, "'image_size'"},
        BadConfig{"ZeroMaxTokens", [](PreprocessorConfig& c) { c.max_tokens = 0; }, "'max_tokens'"},
        BadConfig{"UnknownStateInput", [](PreprocessorConfig& c) { c.state_input = "continuous"; }, "state_input"},
        BadConfig{"StatsLength", [](PreprocessorConfig& c) { c.state_q99.pop_back(); }, "'state_q01/state_q99'"},
        BadConfig{"ReversedStats", [](PreprocessorConfig& c) { c.state_q99[0] = -2.0f; }, "q99[0]"}),
    [](const auto& p) { return std::string(p.param.name); });

TEST(PreprocessorConfigRejectsNullTokenizerTest, NeedsATokenizer) {
  auto created = ObservationPreprocessor::Create(TestConfig(), nullptr);
  ASSERT_FALSE(created.ok());
  EXPECT_NE(created.status().message().find("tokenizer"), std::string::npos);
}

}  // namespace
}  // namespace seam
