#include "server/preprocess/prompt_builder.h"

#include "server/runtime/bundle_manifest.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace seam {
namespace {

// Records every Encode call and returns one id per byte (like ByteTokenizer) so tests can
// check both the exact strings handed to the tokenizer and the assembled sequence.
class RecordingTokenizer : public Tokenizer {
 public:
  Result<std::vector<int64_t>> Encode(std::string_view text, bool add_bos) const override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      calls_.emplace_back(std::string(text), add_bos);
    }
    return ByteTokenizer().Encode(text, add_bos);
  }
  int64_t pad_id() const override { return 0; }

  std::vector<std::pair<std::string, bool>> calls() const {
    std::lock_guard<std::mutex> lock(mu_);
    return calls_;
  }

 private:
  mutable std::mutex mu_;
  mutable std::vector<std::pair<std::string, bool>> calls_;
};

class FailingTokenizer : public Tokenizer {
 public:
  Result<std::vector<int64_t>> Encode(std::string_view, bool) const override {
    return InvalidArgumentError("tokenizer refused");
  }
  int64_t pad_id() const override { return 0; }
};

std::vector<int64_t> Bytes(const std::string& text, bool bos) { return ByteTokenizer().Encode(text, bos).value(); }

TEST(CleanPromptTest, StripsAndReplacesLikeOpenpi) {
  EXPECT_EQ(CleanPrompt("  pick_up the\nblock \t\r\n").value(), "pick up the block");
  EXPECT_EQ(CleanPrompt("\nfoo\n").value(), "foo");
  EXPECT_EQ(CleanPrompt("a\n\nb").value(), "a  b");
  // strip() runs first, and "_" is not whitespace: edge underscores become spaces.
  EXPECT_EQ(CleanPrompt("_x_").value(), " x ");
  EXPECT_EQ(CleanPrompt("").value(), "");
  EXPECT_EQ(CleanPrompt(" \t\n ").value(), "");
}

TEST(CleanPromptTest, StripsUnicodeWhitespaceAsPythonDoes) {
  // U+00A0 no-break space, U+3000 ideographic space, U+2028 line separator, U+0085 NEL.
  EXPECT_EQ(CleanPrompt("\xC2\xA0hi\xE3\x80\x80").value(), "hi");
  EXPECT_EQ(CleanPrompt("\xE2\x80\xA8\xC2\x85grasp\x1F").value(), "grasp");
  // Inside the text it stays; non-space letters such as "é" are kept at the edges.
  EXPECT_EQ(CleanPrompt(" a\xC2\xA0"
                        "b ")
                .value(),
            "a\xC2\xA0"
            "b");
  EXPECT_EQ(CleanPrompt("\xC3\xA9t\xC3\xA9").value(), "\xC3\xA9t\xC3\xA9");
  // U+200B zero-width space is not whitespace to Python.
  EXPECT_EQ(CleanPrompt("\xE2\x80\x8Bx").value(), "\xE2\x80\x8Bx");
}

TEST(CleanPromptTest, RejectsInvalidUtf8NamingThePrompt) {
  for (const std::string& bad : {std::string("ab\xFF"), std::string("\xC3"),
                                 std::string("\xC0\xAF"),             // overlong "/"
                                 std::string("\xED\xA0\x80"),         // surrogate U+D800
                                 std::string("\xF4\x90\x80\x80")}) {  // above U+10FFFF
    auto cleaned = CleanPrompt(bad);
    ASSERT_FALSE(cleaned.ok()) << bad;
    EXPECT_EQ(cleaned.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(cleaned.status().message().find("observation.prompt must be valid UTF-8"), std::string::npos);
  }
}

TEST(DiscretizeStateTest, NumpyDigitizeEdgeCases) {
  EXPECT_EQ(DiscretizeStateValue(-1.0f), 0);
  EXPECT_EQ(DiscretizeStateValue(0.0f), 128);
  EXPECT_EQ(DiscretizeStateValue(0.999f), 255);
  EXPECT_EQ(DiscretizeStateValue(1.0f), 255);  // digitize gives 256 − 1: no clip needed
  EXPECT_EQ(DiscretizeStateValue(1.5f), 255);
  EXPECT_EQ(DiscretizeStateValue(-1.5f), 0);  // digitize gives 0 − 1 = −1, clipped to 0
  // The prompt's text keeps upstream's −1 below −1 (a state under q01), and 255 at the top.
  EXPECT_EQ(PromptStateBin(-1.5f), -1);
  EXPECT_EQ(PromptStateBin(-1.0000001f), -1);
  EXPECT_EQ(PromptStateBin(-1.0f), 0);
  EXPECT_EQ(PromptStateBin(7.0f), 255);
  const float below[] = {-1.25f, 0.0f};
  EXPECT_EQ(DiscreteStatePromptText("pick", below, 2), "Task: pick, State: -1 128;\nAction: ");
  EXPECT_EQ(DiscretizeStateValue(-1.0000001f), 0);
  // Bin edges are −1 + i/128 and belong to the bin above (bins[i−1] <= x < bins[i]).
  EXPECT_EQ(DiscretizeStateValue(-0.9921875f), 1);
  EXPECT_EQ(DiscretizeStateValue(std::nextafter(-0.9921875f, -1.0f)), 0);
  EXPECT_EQ(DiscretizeStateValue(0.9921875f), 255);
  EXPECT_EQ(DiscretizeStateValue(std::nextafter(0.9921875f, 0.0f)), 254);
  EXPECT_EQ(DiscretizeStateValue(0.5f), 192);
  // Tiny values either side of 0: a (s + 1)·128 shortcut would put −1e-30 in bin 128.
  EXPECT_EQ(DiscretizeStateValue(-1e-30f), 127);
  EXPECT_EQ(DiscretizeStateValue(1e-30f), 128);
  EXPECT_EQ(DiscretizeStateValue(-0.0f), 128);
}

TEST(PromptTextTest, DiscreteStateFormat) {
  const float state[] = {-1.0f, 0.0f, 1.0f, 0.3f};
  EXPECT_EQ(DiscreteStatePromptText("pick up the block", state, 4),
            "Task: pick up the block, State: 0 128 255 166;\nAction: ");
  EXPECT_EQ(DiscreteStatePromptText("x", nullptr, 0), "Task: x, State: ;\nAction: ");
}

TEST(PromptBuilderTest, DiscreteInPromptTokensAndPadding) {
  auto recorder = std::make_shared<RecordingTokenizer>();
  auto builder = PromptBuilder::Create(recorder, StateInput::kDiscreteInPrompt, 64);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build(" pick_up\nthe cube  ", {0.0f, -1.5f});
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();

  // −1.5 is below the q01 edge: openpi writes its bin as −1, unclipped.
  const std::string text = "Task: pick up the cube, State: 128 -1;\nAction: ";
  ASSERT_EQ(recorder->calls().size(), 1u);
  EXPECT_EQ(recorder->calls()[0].first, text);
  EXPECT_TRUE(recorder->calls()[0].second);  // add_bos

  const std::vector<int64_t> expected = Bytes(text, true);
  ASSERT_EQ(prompt->num_tokens, static_cast<int>(expected.size()));
  ASSERT_EQ(prompt->tokens.size(), 64u);
  ASSERT_EQ(prompt->mask.size(), 64u);
  for (size_t i = 0; i < 64; ++i) {
    if (i < expected.size()) {
      EXPECT_EQ(prompt->tokens[i], expected[i]) << i;
      EXPECT_EQ(prompt->mask[i], 1) << i;
    } else {
      EXPECT_EQ(prompt->tokens[i], 0) << i;
      EXPECT_EQ(prompt->mask[i], 0) << i;
    }
  }
}

TEST(PromptBuilderTest, StateTokensPutOneIdPerBinBetweenTheTextPieces) {
  auto builder = PromptBuilder::Create(std::make_shared<ByteTokenizer>(), StateInput::kStateTokens, 64);
  ASSERT_TRUE(builder.ok()) << builder.status().ToString();
  auto prompt = builder->Build(" pick_up ", {-1.0f, 0.0f, 1.0f, 0.3f});
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();

  std::vector<int64_t> expected = Bytes("Task: pick up, State: ", true);
  for (int64_t bin : {0, 128, 255, 166}) expected.push_back(kFirstStateTokenId + bin);
  for (int64_t id : Bytes(";\nAction: ", false)) expected.push_back(id);
  ASSERT_EQ(prompt->num_tokens, static_cast<int>(expected.size()));
  EXPECT_EQ(std::vector<int64_t>(prompt->tokens.begin(), prompt->tokens.begin() + prompt->num_tokens), expected);
  EXPECT_EQ(prompt->tokens[expected.size()], ByteTokenizer::kPadId);
  EXPECT_EQ(prompt->mask[expected.size() - 1], 1);
  EXPECT_EQ(prompt->mask[expected.size()], 0);
  // The state ids lie past every byte id, inside the 256-bin block.
  EXPECT_EQ(kFirstStateTokenId, ByteTokenizer::kVocabSize);
  EXPECT_EQ(prompt->tokens[23], kFirstStateTokenId);
  EXPECT_EQ(prompt->tokens[25], kFirstStateTokenId + kNumStateBins - 1);
}

TEST(PromptBuilderTest, StateTokensNeedTheByteTokenizer) {
  auto builder = PromptBuilder::Create(std::make_shared<RecordingTokenizer>(), StateInput::kStateTokens, 64);
  ASSERT_FALSE(builder.ok());
  EXPECT_EQ(builder.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(builder.status().message().find("byte tokenizer"), std::string::npos) << builder.status().message();
}

TEST(PromptBuilderTest, NoneEncodesTheNewlineSeparately) {
  auto recorder = std::make_shared<RecordingTokenizer>();
  auto builder = PromptBuilder::Create(recorder, StateInput::kNone, 16);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("  go_left\n", {0.7f});  // the state is not used
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();
  const auto calls = recorder->calls();
  ASSERT_EQ(calls.size(), 2u);
  EXPECT_EQ(calls[0], std::make_pair(std::string("go left"), true));
  EXPECT_EQ(calls[1], std::make_pair(std::string("\n"), false));
  const std::vector<int64_t> expected = {1, 3 + 'g', 3 + 'o', 3 + ' ', 3 + 'l', 3 + 'e', 3 + 'f', 3 + 't', 3 + '\n'};
  EXPECT_EQ(prompt->num_tokens, 9);
  EXPECT_EQ(std::vector<int64_t>(prompt->tokens.begin(), prompt->tokens.begin() + 9), expected);
  EXPECT_EQ(prompt->tokens[9], 0);
  EXPECT_EQ(prompt->mask[8], 1);
  EXPECT_EQ(prompt->mask[9], 0);
}

TEST(PromptBuilderTest, ExactlyMaxTokensFits) {
  auto builder = PromptBuilder::Create(std::make_shared<ByteTokenizer>(), StateInput::kNone, 5);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("abc", {});  // BOS a b c \n
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();
  EXPECT_EQ(prompt->num_tokens, 5);
  EXPECT_EQ(prompt->mask, (std::vector<uint8_t>{1, 1, 1, 1, 1}));
}

TEST(PromptBuilderTest, TooLongIsRefusedNotTruncated) {
  auto builder = PromptBuilder::Create(std::make_shared<ByteTokenizer>(), StateInput::kNone, 5);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("abcd", {});  // 6 tokens
  ASSERT_FALSE(prompt.ok());
  EXPECT_EQ(prompt.status().code(), StatusCode::kInvalidArgument);
  const std::string& message = prompt.status().message();
  EXPECT_NE(message.find("observation.prompt"), std::string::npos) << message;
  EXPECT_NE(message.find("needs 6 tokens"), std::string::npos) << message;
  EXPECT_NE(message.find("at most 5"), std::string::npos) << message;
}

TEST(PromptBuilderTest, TokenizerErrorsNameThePrompt) {
  auto builder = PromptBuilder::Create(std::make_shared<FailingTokenizer>(), StateInput::kDiscreteInPrompt, 8);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("x", {});
  ASSERT_FALSE(prompt.ok());
  EXPECT_EQ(prompt.status().message(), "observation.prompt: tokenizer refused");
}

TEST(PromptBuilderTest, CreateValidates) {
  EXPECT_FALSE(PromptBuilder::Create(nullptr, StateInput::kNone, 8).ok());
  auto zero = PromptBuilder::Create(std::make_shared<ByteTokenizer>(), StateInput::kNone, 0);
  ASSERT_FALSE(zero.ok());
  EXPECT_NE(zero.status().message().find("max_tokens"), std::string::npos);
}

// The manifest's bound on an example prompt's tokens is the builder's worst case: exact for
// state tokens and "none", reached under discrete_in_prompt by states whose bins have three
// digits.
TEST(PromptBuilderTest, TheManifestsByteTokenizerBoundIsTheWorstCase) {
  const std::string prompt = "reach_past pillar";
  for (const char* mode : {"state_tokens", "discrete_in_prompt", "none"}) {
    BundleManifest manifest;
    manifest.state_input = mode;
    manifest.state_dim = 4;
    auto builder = PromptBuilder::Create(std::make_shared<ByteTokenizer>(), *ParseStateInput(mode), 512);
    ASSERT_TRUE(builder.ok());
    size_t most = 0;
    for (float s : {-1.0f, -0.9f, 0.0f, 0.5f, 1.0f}) {
      auto ids = builder->Tokenize(prompt, std::vector<float>(4, s).data(), 4);
      ASSERT_TRUE(ids.ok());
      most = std::max(most, ids->size());
    }
    EXPECT_EQ(ByteTokenizerPromptBound(manifest, prompt.size()), static_cast<int>(most)) << mode;
  }
}

TEST(ParseStateInputTest, ManifestSpellings) {
  EXPECT_EQ(ParseStateInput("discrete_in_prompt").value(), StateInput::kDiscreteInPrompt);
  EXPECT_EQ(ParseStateInput("state_tokens").value(), StateInput::kStateTokens);
  EXPECT_EQ(ParseStateInput("none").value(), StateInput::kNone);
  auto bad = ParseStateInput("continuous");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("state_input"), std::string::npos);
}

}  // namespace
}  // namespace seam
