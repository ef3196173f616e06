#include "server/runtime/bundle_manifest.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace seam {
namespace {

using nlohmann::json;

json ValidManifest() {
  const std::string sha(64, 'a');
  return json{
      {"format_version", 1},
      {"name", "pi05-tiny"},
      {"config", "tiny"},
      {"seed", 0},
      {"dtype", "float32"},
      {"param_count", {{"prefix", 1000}, {"expert", 500}}},
      {"horizon", 50},
      {"action_dim", 32},
      {"real_action_dim", 7},
      {"default_num_steps", 10},
      {"default_execute_steps", 10},
      {"dim_groups", {{"position", {0, 1, 2}}, {"gripper", {6}}}},
      {"cameras", {"base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"}},
      {"image_size", 56},
      {"max_tokens", 16},
      {"state_dim", 8},
      {"state_input", "discrete_in_prompt"},
      {"num_layers", 2},
      {"num_kv_heads", 1},
      {"head_dim", 16},
      {"prefix_len", 64},
      {"files",
       {{"prefix", {{"path", "prefix.pt"}, {"sha256", sha}}}, {"expert", {{"path", "expert.pt"}, {"sha256", sha}}}}},
      {"normalization",
       {{"mode", "quantile"},
        {"state", {{"q01", std::vector<float>(8, -1.f)}, {"q99", std::vector<float>(8, 1.f)}}},
        {"actions", {{"q01", std::vector<float>(7, -1.f)}, {"q99", std::vector<float>(7, 1.f)}}}}},
  };
}

TEST(BundleManifestTest, ParsesAValidManifest) {
  auto m = ParseBundleManifest(ValidManifest().dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->horizon, 50);
  EXPECT_EQ(m->real_action_dim, 7);
  EXPECT_EQ(m->cameras.size(), 3u);
  EXPECT_EQ(m->dim_groups.at("position"), (std::vector<int>{0, 1, 2}));
  ASSERT_TRUE(m->prefix_file.has_value());
  EXPECT_EQ(m->expert_file.path, "expert.pt");
  EXPECT_EQ(m->action_stats.q99.size(), 7u);
  EXPECT_EQ(m->geometry().action_dim, 32);
}

TEST(BundleManifestTest, TokenizerDefaultsToBytesAndReadsSentencePiece) {
  auto plain = ParseBundleManifest(ValidManifest().dump());
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->tokenizer_type, "byte");
  json j = ValidManifest();
  j["tokenizer"] = {{"type", "sentencepiece"}, {"path", "tokenizer.model"}};
  auto sp = ParseBundleManifest(j.dump());
  ASSERT_TRUE(sp.ok()) << sp.status().ToString();
  EXPECT_EQ(sp->tokenizer_path, "tokenizer.model");
  j["tokenizer"] = {{"type", "sentencepiece"}};
  EXPECT_NE(ParseBundleManifest(j.dump()).status().message().find("'tokenizer.path' is missing"), std::string::npos);
  j["tokenizer"] = {{"type", "wordpiece"}};
  EXPECT_NE(ParseBundleManifest(j.dump()).status().message().find("'tokenizer.type'"), std::string::npos);
}

TEST(BundleManifestTest, StateTokensNeedTheByteTokenizer) {
  json j = ValidManifest();
  j["state_input"] = "state_tokens";
  auto bytes = ParseBundleManifest(j.dump());
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  EXPECT_EQ(bytes->state_input, "state_tokens");
  j["tokenizer"] = {{"type", "sentencepiece"}, {"path", "tokenizer.model"}};
  auto sp = ParseBundleManifest(j.dump());
  ASSERT_FALSE(sp.ok());
  EXPECT_NE(sp.status().message().find("needs the byte tokenizer"), std::string::npos) << sp.status().message();
}

TEST(BundleManifestTest, RobotProfileIsOptional) {
  json j = ValidManifest();
  auto none = ParseBundleManifest(j.dump());
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_EQ(none->robot_profile, "");
  j["robot_profile"] = "droid";
  auto droid = ParseBundleManifest(j.dump());
  ASSERT_TRUE(droid.ok()) << droid.status().ToString();
  EXPECT_EQ(droid->robot_profile, "droid");
  j["robot_profile"] = "kuka";
  auto unknown = ParseBundleManifest(j.dump());
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("'robot_profile'"), std::string::npos) << unknown.status().message();
}

TEST(BundleManifestTest, ExamplePromptsAreOptionalAndMustFitMaxTokens) {
  json j = ValidManifest();
  j["max_tokens"] = 67;
  auto none = ParseBundleManifest(j.dump());
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_TRUE(none->example_prompts.empty());
  j["example_prompts"] = json::array();
  ASSERT_TRUE(ParseBundleManifest(j.dump()).ok());

  // discrete_in_prompt, 8 state values: 1 + 6 + len + 9 + (4 * 8 - 1) + 10 = 57 + len.
  j["example_prompts"] = {"reach past", "pick up"};
  auto listed = ParseBundleManifest(j.dump());
  ASSERT_TRUE(listed.ok()) << listed.status().ToString();
  EXPECT_EQ(listed->example_prompts, (std::vector<std::string>{"reach past", "pick up"}));
  EXPECT_EQ(ByteTokenizerPromptBound(*listed, 7), 64);

  j["example_prompts"] = {"pick up", "reach past it"};  // 70 tokens at most; "reach past" takes 67
  auto too_long = ParseBundleManifest(j.dump());
  ASSERT_FALSE(too_long.ok());
  EXPECT_NE(too_long.status().message().find("'example_prompts[1]'"), std::string::npos) << too_long.status().message();
  EXPECT_NE(too_long.status().message().find("max_tokens 67"), std::string::npos) << too_long.status().message();

  // A sentencepiece bundle's prompts are not tokenized here: only their text is checked.
  j["tokenizer"] = {{"type", "sentencepiece"}, {"path", "tokenizer.model"}};
  ASSERT_TRUE(ParseBundleManifest(j.dump()).ok());
  for (const json& bad : {json{"ok", "  \t"}, json{""}, json{1}, json("one string")}) {
    j["example_prompts"] = bad;
    EXPECT_NE(ParseBundleManifest(j.dump()).status().message().find("'example_prompts"), std::string::npos)
        << bad.dump();
  }
}

TEST(BundleManifestTest, ReadsBfloat16Weights) {
  json j = ValidManifest();
  j["dtype"] = "bfloat16";
  auto m = ParseBundleManifest(j.dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->dtype, "bfloat16");
}

// mean/std stats become the quantile bounds whose map is the z-score (x − mean)/(std + 1e-6).
TEST(BundleManifestTest, MeanStdStatsBecomeEquivalentQuantileBounds) {
  json j = ValidManifest();
  j["normalization"]["mode"] = "mean_std";
  j["normalization"]["state"] = {{"mean", std::vector<float>(8, 0.5f)}, {"std", std::vector<float>(8, 2.f)}};
  j["normalization"]["actions"] = {{"mean", {0.f, 1.f, -1.f, 0.f, 0.f, 0.f, 3.f}},
                                   {"std", {1.f, 0.5f, 0.25f, 1.f, 1.f, 1.f, 0.f}}};
  auto m = ParseBundleManifest(j.dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();  // std = 0 (a constant dim) is allowed
  EXPECT_EQ(m->normalization_mode, "mean_std");
  ASSERT_EQ(m->action_stats.q01.size(), 7u);
  const std::vector<double> mean{0, 1, -1, 0, 0, 0, 3}, stddev{1, 0.5, 0.25, 1, 1, 1, 1e-3};
  j["normalization"]["actions"]["std"][6] = 1e-3f;
  m = ParseBundleManifest(j.dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  for (size_t i = 0; i < 7; ++i) {
    // The bounds are float32: the map is exact up to their rounding, ulp(|mean| + std)
    // relative to std + 1e-6 (2e-4 for the last dim, 6e-8 for the others).
    const double tolerance = 4 * std::ldexp(1.0, -24) * (std::abs(mean[i]) + stddev[i]) / (stddev[i] + 1e-6);
    const double q01 = m->action_stats.q01[i], q99 = m->action_stats.q99[i];
    for (const double x : {-2.0, 0.3, 4.0}) {
      const double quantile = (x - q01) / (q99 - q01 + 1e-6) * 2 - 1;
      const double zscore = (x - mean[i]) / (stddev[i] + 1e-6);
      EXPECT_NEAR(quantile, zscore, tolerance * std::max(1.0, std::abs(zscore))) << "dim " << i << " x " << x;
    }
  }
  j["normalization"]["actions"]["std"][2] = -0.1f;
  auto bad = ParseBundleManifest(j.dump());
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("normalization.actions.std"), std::string::npos) << bad.status().message();
  j["normalization"]["mode"] = "minmax";
  EXPECT_FALSE(ParseBundleManifest(j.dump()).ok());
}

// LeRobot's QUANTILES keep their stats as written and carry the eps of its normalizer steps.
TEST(BundleManifestTest, ReadsLeRobotQuantiles) {
  json j = ValidManifest();
  j["normalization"]["mode"] = "lerobot_quantiles";
  j["normalization"]["actions"]["eps"] = 2e-8;
  auto m = ParseBundleManifest(j.dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->normalization_mode, "lerobot_quantiles");
  ASSERT_TRUE(m->state_stats.lerobot_eps.has_value());
  EXPECT_EQ(*m->state_stats.lerobot_eps, 1e-8f);  // LeRobot's default when the file says none
  EXPECT_EQ(*m->action_stats.lerobot_eps, 2e-8f);
  EXPECT_EQ(m->state_stats.q99, std::vector<float>(8, 1.f));  // the bounds as written
  EXPECT_FALSE(ParseBundleManifest(ValidManifest().dump())->state_stats.lerobot_eps.has_value());
  for (const json& bad : {json(0), json(-1e-8), json("1e-8"), json(1e300)}) {
    j["normalization"]["actions"]["eps"] = bad;
    auto refused = ParseBundleManifest(j.dump());
    ASSERT_FALSE(refused.ok()) << bad.dump();
    EXPECT_NE(refused.status().message().find("'normalization.actions.eps'"), std::string::npos)
        << refused.status().message();
  }
}

TEST(BundleManifestTest, ExpertOnlyBundleHasNoPrefixFile) {
  json j = ValidManifest();
  j["files"]["prefix"] = nullptr;
  auto m = ParseBundleManifest(j.dump());
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_FALSE(m->prefix_file.has_value());
}

struct BrokenCase {
  const char* name;
  std::function<void(json&)> edit;
  const char* expected;  // substring of the error
};

// Short names in test listings instead of a byte dump of the struct.
void PrintTo(const BrokenCase& c, std::ostream* os) { *os << c.name; }

class BundleManifestRejectsTest : public ::testing::TestWithParam<BrokenCase> {};

TEST_P(BundleManifestRejectsTest, NamesTheField) {
  json j = ValidManifest();
  GetParam().edit(j);
  auto m = ParseBundleManifest(j.dump());
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find(GetParam().expected), std::string::npos) << m.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    Fields, BundleManifestRejectsTest,
    ::testing::Values(
        BrokenCase{"UnknownVersion", [](json& j) { j["format_version"] = 7; }, "'format_version' is 7"},
        BrokenCase{"MissingVersion", [](json& j) { j.erase("format_version"); }, "'format_version' is missing"},
        BrokenCase{"MissingHorizon", [](json& j) { j.erase("horizon"); }, "'horizon' is missing"},
        BrokenCase{"HorizonNotInt", [](json& j) { j["horizon"] = "ten"; }, "'horizon' must be an integer"},
        BrokenCase{"ZeroActionDim", [](json& j) { j["action_dim"] = 0; }, "'action_dim'"},
        BrokenCase{"RealDimsTooWide", [](json& j) { j["real_action_dim"] = 40; }, "'real_action_dim' (40) exceeds"},
        BrokenCase{"WrongDtype", [](json& j) { j["dtype"] = "float16"; }, "'dtype' must be one of"},
        BrokenCase{"BadStateInput", [](json& j) { j["state_input"] = "token"; }, "'state_input'"},
        BrokenCase{"TwoKvHeads", [](json& j) { j["num_kv_heads"] = 2; }, "'num_kv_heads'"},
        BrokenCase{"NoCameras", [](json& j) { j["cameras"] = json::array(); }, "'cameras'"},
        BrokenCase{"MissingExpertFile", [](json& j) { j["files"].erase("expert"); }, "'files.expert' is missing"},
        BrokenCase{"ShortChecksum", [](json& j) { j["files"]["expert"]["sha256"] = "abc"; }, "'files.expert.sha256'"},
        BrokenCase{"DimGroupOutOfRange", [](json& j) { j["dim_groups"]["gripper"] = {9}; }, "'dim_groups.gripper'"},
        BrokenCase{"ActionStatsWrongLength",
                   [](json& j) {
                     j["normalization"]["actions"]["q01"] = {1, 2};
                   },
                   "'normalization.actions.q01'"},
        BrokenCase{"QuantilesInverted", [](json& j) { j["normalization"]["state"]["q99"][3] = -5; },
                   "'normalization.state.q99'"},
        BrokenCase{"UnknownNormalization", [](json& j) { j["normalization"]["mode"] = "zscore"; },
                   "'normalization.mode'"},
        BrokenCase{"ExecutePastHorizon", [](json& j) { j["default_execute_steps"] = 60; }, "'default_execute_steps'"}),
    [](const auto& p) { return std::string(p.param.name); });

TEST(BundleManifestTest, ResolvesGuidedDimsByGroupIndicesOrAll) {
  auto m = ParseBundleManifest(ValidManifest().dump());
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(*ResolveGuidedDims(*m, "all"), std::vector<int>{});
  EXPECT_EQ(*ResolveGuidedDims(*m, "position"), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(*ResolveGuidedDims(*m, "0,4,6"), (std::vector<int>{0, 4, 6}));
  for (const char* bad : {"elbow", "7", "1,x", "-1", "", "2.5"}) {
    auto r = ResolveGuidedDims(*m, bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  }
  EXPECT_NE(ResolveGuidedDims(*m, "elbow").status().message().find("gripper, position"), std::string::npos);
}

TEST(BundleManifestTest, RejectsInvalidJson) {
  auto m = ParseBundleManifest("{ not json");
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("not valid JSON"), std::string::npos);
}

TEST(BundleManifestTest, MissingDirectoryIsNotFound) {
  auto m = ReadBundleManifest("/nonexistent/bundle");
  EXPECT_EQ(m.status().code(), StatusCode::kNotFound);
  EXPECT_NE(m.status().message().find("/nonexistent/bundle"), std::string::npos);
}

}  // namespace
}  // namespace seam
