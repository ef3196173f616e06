// Prompt parity: the server's QuantileNormalizer + PromptBuilder against the Python trainer's
// preprocessing (model_export/seam_export/prompt.py), on the cases of
// model_export/tests/data/prompt_parity.json (written by tests/make_prompt_parity.py). A
// policy trained in Python sees exactly the tokens the server will send it only if every
// normalized state, bin and token id here is identical, bit for bit.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/preprocess/prompt_builder.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/preprocess/tokenizer.h"

namespace seam {
namespace {

using nlohmann::json;

json LoadCases() {
  std::ifstream in(SEAM_PROMPT_PARITY_FILE);
  if (!in) {
    ADD_FAILURE() << "cannot open " << SEAM_PROMPT_PARITY_FILE;
    return json::object();
  }
  return json::parse(in);
}

uint32_t Bits(float v) {
  uint32_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  return bits;
}

std::vector<float> Floats(const json& values) {
  std::vector<float> out;
  for (const auto& v : values) out.push_back(v.get<float>());
  return out;
}

class PromptParityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    doc_ = LoadCases();
    ASSERT_TRUE(doc_.contains("format") && doc_["format"].is_string());
    ASSERT_EQ(doc_["format"].get<std::string>(), "prompt-parity/1");
    ASSERT_FALSE(doc_["cases"].empty());
  }

  QuantileNormalizer Normalizer(const json& c) const {
    const json& stats = doc_["stats"].at(c["stats"].get<size_t>());
    auto normalizer = QuantileNormalizer::Create(Floats(stats["q01"]), Floats(stats["q99"]));
    EXPECT_TRUE(normalizer.ok()) << normalizer.status().ToString();
    return *normalizer;
  }

  json doc_;
};

TEST_F(PromptParityTest, NormalizedStatesAreBitIdentical) {
  for (size_t i = 0; i < doc_["cases"].size(); ++i) {
    const json& c = doc_["cases"][i];
    std::vector<float> state = Floats(c["state"]);
    ASSERT_TRUE(Normalizer(c).Normalize(state, "observation.state").ok()) << "case " << i;
    const std::vector<float> expected = Floats(c["normalized_state"]);
    ASSERT_EQ(state.size(), expected.size()) << "case " << i;
    for (size_t d = 0; d < state.size(); ++d) {
      EXPECT_EQ(Bits(state[d]), Bits(expected[d]))
          << "case " << i << " dim " << d << ": C++ " << state[d] << " vs Python " << expected[d];
      EXPECT_EQ(DiscretizeStateValue(state[d]), c["bins"][d].get<int>()) << "case " << i << " dim " << d;
    }
  }
}

TEST_F(PromptParityTest, PromptTextAndTokensAreIdentical) {
  auto tokenizer = std::make_shared<ByteTokenizer>();
  int checked = 0;
  int refused = 0;
  for (size_t i = 0; i < doc_["cases"].size(); ++i) {
    const json& c = doc_["cases"][i];
    const std::string prompt = c["prompt"].get<std::string>();
    std::vector<float> state = Floats(c["state"]);
    ASSERT_TRUE(Normalizer(c).Normalize(state, "observation.state").ok()) << "case " << i;
    auto state_input = ParseStateInput(c["state_input"].get<std::string>());
    ASSERT_TRUE(state_input.ok()) << "case " << i;
    if (*state_input == StateInput::kDiscreteInPrompt) {
      auto cleaned = CleanPrompt(prompt);
      ASSERT_TRUE(cleaned.ok()) << "case " << i;
      EXPECT_EQ(DiscreteStatePromptText(*cleaned, state.data(), state.size()), c["text"].get<std::string>())
          << "case " << i;
    }
    auto builder = PromptBuilder::Create(tokenizer, *state_input, c["max_tokens"].get<int>());
    ASSERT_TRUE(builder.ok()) << "case " << i;
    auto built = builder->Build(prompt, state);
    if (c.contains("error")) {
      ASSERT_FALSE(built.ok()) << "case " << i << " should not fit";
      EXPECT_EQ(built.status().code(), StatusCode::kInvalidArgument);
      EXPECT_NE(built.status().message().find(std::to_string(c["needed_tokens"].get<int>()) + " tokens"),
                std::string::npos)
          << built.status().ToString();
      ++refused;
      continue;
    }
    ASSERT_TRUE(built.ok()) << "case " << i << ": " << built.status().ToString();
    EXPECT_EQ(built->num_tokens, c["num_tokens"].get<int>()) << "case " << i;
    EXPECT_EQ(built->tokens, c["tokens"].get<std::vector<int64_t>>()) << "case " << i;
    const std::vector<uint8_t> expected_mask(c["mask"].begin(), c["mask"].end());
    EXPECT_EQ(built->mask, expected_mask) << "case " << i;
    ++checked;
  }
  // The file must exercise both outcomes, or this test could pass on an empty fixture.
  EXPECT_GT(checked, 50);
  EXPECT_GT(refused, 0);
}

}  // namespace
}  // namespace seam
