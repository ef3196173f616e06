// The load generator: --mix / --concurrency / --mode parsing, option checks against the
// metadata, and the virtual robots against an in-process fake server (what each request
// carries in tail and session mode, error counting, pacing, reproducible method draws).
#include "tools/seam_bench/load_generator.h"

#include "client/client_lib/default_observation.h"

#include <algorithm>
#include <atomic>
#include <cstring>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"
#include "client/client_lib/testing/fake_policy_server.h"

namespace seam::load {
namespace {

using seam::testing::FakeAction;
using seam::testing::FakePolicyServer;

// ---------------------------------------------------------------------------------------
// Parsing

TEST(LoadMixTest, ValidMixes) {
  Result<std::vector<MixEntry>> mix = ParseMix("seam=0.5,baseline=0.5");
  ASSERT_TRUE(mix.ok()) << mix.status().ToString();
  ASSERT_EQ(mix->size(), 2u);
  EXPECT_EQ((*mix)[0].method, LoadMethod::kSeam);
  EXPECT_DOUBLE_EQ((*mix)[0].fraction, 0.5);
  EXPECT_EQ((*mix)[1].method, LoadMethod::kBaseline);
  EXPECT_EQ(MixString(*mix), "seam=0.5,baseline=0.5");

  mix = ParseMix(" rtc = 0.25 , rtc-nojac=0.25,bid=0.2, seam=0.3 ,baseline=0");
  ASSERT_TRUE(mix.ok()) << mix.status().ToString();
  ASSERT_EQ(mix->size(), 5u);
  EXPECT_EQ((*mix)[1].method, LoadMethod::kRtcNoJacobian);
  EXPECT_EQ((*mix)[4].fraction, 0.0);  // kept, never drawn

  mix = ParseMix("bid");  // a lone name is the whole traffic
  ASSERT_TRUE(mix.ok());
  EXPECT_EQ((*mix)[0].method, LoadMethod::kBid);
  EXPECT_EQ((*mix)[0].fraction, 1.0);

  // Thirds: within the 1e-6 tolerance.
  EXPECT_TRUE(ParseMix("seam=0.3333333,baseline=0.3333333,rtc=0.3333334").ok());
  EXPECT_TRUE(ParseMix("seam=0.5000004,baseline=0.5").ok());
}

TEST(LoadMixTest, UnknownNameIsAClearError) {
  Result<std::vector<MixEntry>> mix = ParseMix("seam=0.5,vls=0.5");
  ASSERT_FALSE(mix.ok());
  EXPECT_EQ(mix.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(mix.status().message().find("unknown method 'vls'"), std::string::npos) << mix.status().message();
  EXPECT_NE(mix.status().message().find("baseline, seam, seam-paper, rtc, rtc-nojac, bid"), std::string::npos)
      << mix.status().message();
}

TEST(LoadMixTest, FractionsMustSumToOne) {
  Result<std::vector<MixEntry>> mix = ParseMix("seam=0.5,baseline=0.4");
  ASSERT_FALSE(mix.ok());
  EXPECT_EQ(mix.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(mix.status().message().find("sum to 0.9"), std::string::npos) << mix.status().message();
  EXPECT_FALSE(ParseMix("seam=0.6,baseline=0.6").ok());
  EXPECT_FALSE(ParseMix("seam=0.500002,baseline=0.5").ok());  // outside 1e-6
}

TEST(LoadMixTest, MalformedEntries) {
  for (const char* bad : {"", " ", "seam=", "seam=abc", "seam=0.5,,baseline=0.5", "seam=-0.5,bid=1.5", "seam=2",
                          "seam=0.5,seam=0.5", "seam=nan", "seam=inf"}) {
    Result<std::vector<MixEntry>> mix = ParseMix(bad);
    EXPECT_FALSE(mix.ok()) << "'" << bad << "'";
    if (!mix.ok()) {
      EXPECT_EQ(mix.status().code(), StatusCode::kInvalidArgument) << bad;
    }
  }
  EXPECT_NE(ParseMix("seam=0.5,seam=0.5").status().message().find("listed twice"), std::string::npos);
}

TEST(LoadDrawMethodTest, FollowsCumulativeFractions) {
  const std::vector<MixEntry> mix = {{LoadMethod::kBaseline, 0.0}, {LoadMethod::kSeam, 0.25}, {LoadMethod::kRtc, 0.75}};
  EXPECT_EQ(DrawMethod(mix, 0.0), LoadMethod::kSeam);  // a zero fraction is never drawn
  EXPECT_EQ(DrawMethod(mix, 0.2499), LoadMethod::kSeam);
  EXPECT_EQ(DrawMethod(mix, 0.25), LoadMethod::kRtc);
  EXPECT_EQ(DrawMethod(mix, 0.9999999999), LoadMethod::kRtc);
  // Fractions summing to slightly under 1: the top goes to the last positive entry.
  const std::vector<MixEntry> short_mix = {
      {LoadMethod::kSeam, 0.5}, {LoadMethod::kBid, 0.4999999}, {LoadMethod::kRtc, 0.0}};
  EXPECT_EQ(DrawMethod(short_mix, 0.99999995), LoadMethod::kBid);
}

TEST(LoadVersionMixTest, ValidMixesNeedNotSumToOne) {
  Result<std::vector<VersionWeight>> mix = ParseVersionMix("12=0.9,13=0.1");
  ASSERT_TRUE(mix.ok()) << mix.status().ToString();
  ASSERT_EQ(mix->size(), 2u);
  EXPECT_EQ((*mix)[0].version, 12);
  EXPECT_DOUBLE_EQ((*mix)[0].weight, 0.9);
  EXPECT_EQ((*mix)[1].version, 13);
  mix = ParseVersionMix(" 3 = 3 , 7 ");  // whitespace, a lone version weighs 1, sum 4
  ASSERT_TRUE(mix.ok()) << mix.status().ToString();
  ASSERT_EQ(mix->size(), 2u);
  EXPECT_DOUBLE_EQ((*mix)[0].weight, 3.0);
  EXPECT_EQ((*mix)[1].version, 7);
  EXPECT_DOUBLE_EQ((*mix)[1].weight, 1.0);
  EXPECT_EQ(VersionMixString(*mix), "3=3,7=1");
  mix = ParseVersionMix("12");
  ASSERT_TRUE(mix.ok());
  EXPECT_EQ(mix->size(), 1u);
}

TEST(LoadVersionMixTest, BadSpecsNameTheFlagAndTheBadPart) {
  EXPECT_NE(ParseVersionMix("").status().message().find("--version-mix"), std::string::npos);
  const std::pair<const char*, const char*> cases[] = {
      {"12=0.9,13=0", "'13=0': weight must be > 0"},        {"12=-1", "'12=-1': weight must be > 0"},
      {"12=abc", "weight 'abc' is not a number"},           {"12=inf", "weight 'inf' is not a number"},
      {"12=nan", "weight 'nan' is not a number"},           {"12=", "weight '' is not a number"},
      {"x=1", "version 'x' is not a positive integer"},     {"0=1", "version '0' is not a positive integer"},
      {"-3=1", "version '-3' is not a positive integer"},   {"+12=1", "version '+12' is not a positive integer"},
      {"1.5=1", "version '1.5' is not a positive integer"}, {"99999999999999999999=1", "is not a positive integer"},
      {"12,12=2", "'12=2': version listed twice"},          {"12=1,,13=1", "empty entry"},
      {"=1", "version '' is not a positive integer"},
  };
  for (const auto& [spec, why] : cases) {
    const Result<std::vector<VersionWeight>> mix = ParseVersionMix(spec);
    ASSERT_FALSE(mix.ok()) << spec;
    EXPECT_EQ(mix.status().code(), StatusCode::kInvalidArgument) << spec;
    EXPECT_NE(mix.status().message().find("--version-mix '" + std::string(spec) + "'"), std::string::npos)
        << mix.status().message();
    EXPECT_NE(mix.status().message().find(why), std::string::npos) << spec << ": " << mix.status().message();
  }
}

TEST(LoadVersionMixTest, DrawFollowsNormalizedCumulativeWeights) {
  const std::vector<VersionWeight> mix = {{12, 3.0}, {13, 1.0}};  // 0.75, 0.25
  EXPECT_EQ(DrawVersion(mix, 0.0), 12);
  EXPECT_EQ(DrawVersion(mix, 0.7499), 12);
  EXPECT_EQ(DrawVersion(mix, 0.75), 13);
  EXPECT_EQ(DrawVersion(mix, 0.9999999999999999), 13);
  EXPECT_EQ(DrawVersion({}, 0.5), 0);
  EXPECT_EQ(DrawVersion({{5, 0.2}}, 0.99), 5);
}

TEST(LoadVersionMixTest, SamplerMatchesTheWeightsAndIsReproducible) {
  const auto draw = [](const std::vector<VersionWeight>& mix, uint64_t seed, int n) {
    VersionSampler sampler(mix, seed);
    std::vector<int64_t> out;
    out.reserve(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) out.push_back(sampler.Next());
    return out;
  };
  const std::vector<VersionWeight> mix = {{12, 0.9}, {13, 0.1}};
  const std::vector<int64_t> first = draw(mix, 42, 100000);
  EXPECT_EQ(draw(mix, 42, 100000), first);  // same seed, same sequence
  EXPECT_NE(draw(mix, 43, 100000), first);
  const double share_13 = static_cast<double>(std::count(first.begin(), first.end(), 13)) / 1e5;
  EXPECT_EQ(std::count(first.begin(), first.end(), 12) + std::count(first.begin(), first.end(), 13), 100000);
  // Binomial sd at p = 0.1, n = 1e5 is 0.00095: 0.005 is over five of them.
  EXPECT_NEAR(share_13, 0.1, 0.005);

  // Unnormalized weights 1 : 2 : 5.
  const std::vector<int64_t> three = draw({{1, 1.0}, {2, 2.0}, {3, 5.0}}, 7, 80000);
  EXPECT_NEAR(static_cast<double>(std::count(three.begin(), three.end(), 1)) / 80000, 1.0 / 8, 0.006);
  EXPECT_NEAR(static_cast<double>(std::count(three.begin(), three.end(), 2)) / 80000, 2.0 / 8, 0.008);
  EXPECT_NEAR(static_cast<double>(std::count(three.begin(), three.end(), 3)) / 80000, 5.0 / 8, 0.009);

  // The first draws of seed 0 are fixed by mt19937_64 and the 53-bit mapping alone: a
  // change of RNG or mapping would change which version a published run asked for.
  VersionSampler fixed({{12, 0.5}, {13, 0.5}}, 0);
  std::mt19937_64 reference(0);
  for (int i = 0; i < 20; ++i) {
    const double u = static_cast<double>(reference() >> 11) * (1.0 / 9007199254740992.0);
    EXPECT_EQ(fixed.Next(), u < 0.5 ? 12 : 13) << i;
  }

  VersionSampler none({}, 1);
  EXPECT_EQ(none.Next(), 0);

  // Each robot and level draws its own stream.
  std::set<uint64_t> seeds;
  for (int level = 0; level < 3; ++level) {
    for (int robot = 0; robot < 4; ++robot) seeds.insert(VersionDrawSeed(9, level, robot));
  }
  EXPECT_EQ(seeds.size(), 12u);
  EXPECT_EQ(VersionDrawSeed(9, 1, 2), VersionDrawSeed(9, 1, 2));
  EXPECT_NE(VersionDrawSeed(9, 1, 2), VersionDrawSeed(10, 1, 2));
}

TEST(LoadConcurrencyListTest, ValidAndInvalid) {
  Result<std::vector<int>> levels = ParseConcurrencyList("1,2,4, 8,16");
  ASSERT_TRUE(levels.ok());
  EXPECT_EQ(*levels, (std::vector<int>{1, 2, 4, 8, 16}));
  EXPECT_EQ(*ParseConcurrencyList("3"), std::vector<int>{3});
  for (const char* bad : {"", "0", "-1", "1,,2", "a", "1.5", "4097", "2,x"}) {
    EXPECT_FALSE(ParseConcurrencyList(bad).ok()) << bad;
  }
}

TEST(LoadModeTest, SessionOrTail) {
  EXPECT_EQ(*ParseChainMode("session"), ChainMode::kSession);
  EXPECT_EQ(*ParseChainMode("tail"), ChainMode::kTail);
  EXPECT_FALSE(ParseChainMode("stateless").ok());
  EXPECT_EQ(ChainModeName(ChainMode::kSession), "session");
}

seam::v1::ModelMetadata FakeMetadata() {
  seam::v1::ModelMetadata m = testing::FakePolicyService().metadata();  // H = 6, 2 dims, K = 2
  m.clear_guidance_methods();
  for (const char* name : {"baseline", "seam", "rtc", "rtc-nojac", "bid"}) {
    m.add_guidance_methods()->set_name(name);
  }
  return m;
}

TEST(LoadOptionsTest, ChecksAgainstTheModel) {
  seam::v1::ModelMetadata m = FakeMetadata();
  LoadOptions o;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  EXPECT_EQ(EffectiveExecuteSteps(o, m), 2);
  o.execute_steps = 7;  // > H = 6
  EXPECT_EQ(ValidateLoadOptions(o, m).code(), StatusCode::kInvalidArgument);
  o.execute_steps = 6;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  o.concurrency.clear();
  EXPECT_FALSE(ValidateLoadOptions(o, m).ok());
  o.concurrency = {1};
  o.duration_s = 0;
  EXPECT_FALSE(ValidateLoadOptions(o, m).ok());
  o.requests_per_level = 5;  // a request count needs no duration
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  // 0 is the model's image size, which must itself be in range.
  o.image_size = 0;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  EXPECT_EQ(EffectiveImageSize(o, m), 224);
  m.set_image_size(0);
  EXPECT_EQ(ValidateLoadOptions(o, m).code(), StatusCode::kInvalidArgument);
  o.image_size = 32;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  EXPECT_EQ(EffectiveImageSize(o, m), 32);
  o.image_size = -1;
  EXPECT_EQ(ValidateLoadOptions(o, m).code(), StatusCode::kInvalidArgument);
  m.set_image_size(224);
  o.image_size = 0;

  // The prompt defaults to the model's first example prompt.
  EXPECT_EQ(EffectivePrompt(o, m), kFallbackPrompt);
  m.add_example_prompts("reach past pillar");
  EXPECT_EQ(EffectivePrompt(o, m), "reach past pillar");
  o.prompt = "mine";
  EXPECT_EQ(EffectivePrompt(o, m), "mine");
  o.prompt.clear();

  m.clear_guidance_methods();
  m.add_guidance_methods()->set_name("baseline");
  m.add_guidance_methods()->set_name("seam");
  o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBid, 0.5}};
  const Status refused = ValidateLoadOptions(o, m);
  EXPECT_EQ(refused.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("does not offer 'bid' (it offers baseline, seam)"), std::string::npos)
      << refused.message();
  m.clear_guidance_methods();  // a server that lists nothing is not second-guessed
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
}

TEST(LoadOptionsTest, ModelAndVersionMixCombinations) {
  const seam::v1::ModelMetadata m = FakeMetadata();
  LoadOptions o;
  o.model.model_name = "bifurcation";
  o.model.model_version = 12;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  o.version_mix = {{12, 0.9}, {13, 0.1}};
  Status refused = ValidateModelOptions(o);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("leave out --model-version"), std::string::npos) << refused.message();
  o.model.model_version = 0;
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  o.mode = ChainMode::kSession;
  refused = ValidateLoadOptions(o, m);
  EXPECT_NE(refused.message().find("use --mode tail"), std::string::npos) << refused.message();
  o.mode = ChainMode::kTail;
  o.version_mix = {{12, 0.0}};
  EXPECT_EQ(ValidateModelOptions(o).code(), StatusCode::kInvalidArgument);
  o.version_mix = {{12, 1.0}};
  o.protocol = LoadProtocol::kOpenpi;
  o.openpi_target = "127.0.0.1:8000";
  refused = ValidateLoadOptions(o, m);
  EXPECT_NE(refused.message().find("openpi's protocol names no model"), std::string::npos) << refused.message();
  o.version_mix.clear();
  EXPECT_FALSE(ValidateModelOptions(o).ok());  // the name alone is gRPC's too
  o.model.model_name.clear();
  EXPECT_TRUE(ValidateLoadOptions(o, m).ok());
  o.protocol = LoadProtocol::kGrpc;
  o.model.model_version = -2;
  EXPECT_EQ(ValidateModelOptions(o).code(), StatusCode::kInvalidArgument);
}

TEST(LoadOptionsTest, AMixsVersionsMustTakeTheSameRequests) {
  const seam::v1::ModelMetadata a = FakeMetadata();
  seam::v1::ModelMetadata b = a;
  EXPECT_TRUE(CheckSameRequestShape(a, 12, b, 13).ok());
  b.set_horizon(a.horizon() + 4);
  Status differ = CheckSameRequestShape(a, 12, b, 13);
  EXPECT_EQ(differ.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(differ.message().find("version 13 has horizon 10 but version 12 6"), std::string::npos) << differ.message();
  b = a;
  b.add_cameras("extra_rgb");
  differ = CheckSameRequestShape(a, 12, b, 13);
  EXPECT_NE(differ.message().find("cameras"), std::string::npos) << differ.message();
  b = a;
  b.set_state_dim(a.state_dim() + 1);
  EXPECT_NE(CheckSameRequestShape(a, 12, b, 13).message().find("state_dim"), std::string::npos);
  b = a;
  b.set_real_action_dim(a.real_action_dim() + 1);
  EXPECT_NE(CheckSameRequestShape(a, 12, b, 13).message().find("real_action_dim"), std::string::npos);
}

TEST(LoadSettingsJsonTest, ResolvesKAndListsTheMix) {
  LoadOptions o;
  o.concurrency = {1, 4};
  o.requests_per_level = 10;
  o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBaseline, 0.5}};
  const nlohmann::ordered_json s = SettingsJson(o, FakeMetadata(), {"a:1", "b:2"});
  EXPECT_EQ(s["targets"], (std::vector<std::string>{"a:1", "b:2"}));
  EXPECT_EQ(s["mode"], "tail");
  EXPECT_EQ(s["concurrency"], (std::vector<int>{1, 4}));
  EXPECT_EQ(s["requests_per_level"], 10);
  EXPECT_TRUE(s["duration_s"].is_null());
  EXPECT_EQ(s["execute_steps"], 2);
  EXPECT_EQ(s["mix"]["seam"], 0.5);
  EXPECT_EQ(s["cameras"].size(), 2u);
  EXPECT_EQ(ModelJson(FakeMetadata())["horizon"], 6);
  EXPECT_EQ(s["model_name"], "");
  EXPECT_EQ(s["model_version"], 0);
  EXPECT_TRUE(s["version_mix"].is_null());
  o.model.model_name = "bifurcation";
  o.version_mix = {{12, 0.9}, {13, 0.1}};
  const nlohmann::ordered_json v = SettingsJson(o, FakeMetadata(), {"a:1"});
  EXPECT_EQ(v["model_name"], "bifurcation");
  EXPECT_EQ(v["version_mix"]["12"], 0.9);
  EXPECT_EQ(v["version_mix"]["13"], 0.1);
  EXPECT_EQ(v["version_mix"].begin().key(), "12");  // in the order given
}

// ---------------------------------------------------------------------------------------
// Virtual robots against a fake server (H = 6, 2 real dims, K = 2, two cameras, state_dim 2).

class LoadGeneratorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = FakePolicyServer::Start();
    ASSERT_NE(server_, nullptr);
    server_->service().set_metadata(FakeMetadata());
    PolicyClientOptions options;
    options.targets = {server_->address()};
    options.retry.max_retries = 0;
    auto client = PolicyClient::Create(options);
    ASSERT_TRUE(client.ok()) << client.status().ToString();
    client_ = std::move(client).value();
    metadata_ = FakeMetadata();
  }

  LoadOptions Options(std::vector<int> concurrency, int64_t requests, int warmup) {
    LoadOptions o;
    o.concurrency = std::move(concurrency);
    o.requests_per_level = requests;
    o.warmup = warmup;
    o.deadline = std::chrono::milliseconds(5000);
    return o;
  }

  std::unique_ptr<FakePolicyServer> server_;
  std::unique_ptr<PolicyClient> client_;
  seam::v1::ModelMetadata metadata_;
};

TEST_F(LoadGeneratorTest, TailModeSendsRowsKOnwardOfThePreviousChunk) {
  LoadOptions o = Options({1}, 5, 1);
  o.mode = ChainMode::kTail;
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_EQ(level->requests, 5);
  EXPECT_EQ(level->ok, 5);
  EXPECT_EQ(level->warmup_requests, 1);
  EXPECT_GT(level->wall_s, 0.0);

  const std::vector<seam::v1::InferRequest> sent = server_->service().infer_requests();
  ASSERT_EQ(sent.size(), 6u);
  EXPECT_FALSE(sent[0].has_previous_tail());  // nothing to join yet
  EXPECT_FALSE(sent[0].has_session());
  std::set<uint64_t> seeds;
  for (size_t i = 0; i < sent.size(); ++i) {
    const seam::v1::InferRequest& r = sent[i];
    ASSERT_EQ(r.observation().images_size(), 2);
    EXPECT_EQ(r.observation().images(0).camera(), "base_0_rgb");
    EXPECT_EQ(r.observation().images(1).camera(), "left_wrist_0_rgb");
    EXPECT_EQ(ShapeOf(r.observation().images(0).pixels()), (std::vector<int64_t>{224, 224, 3}));
    EXPECT_EQ(ShapeOf(r.observation().state()), std::vector<int64_t>{2});
    EXPECT_FALSE(r.observation().prompt().empty());
    EXPECT_EQ(r.guidance().method(), seam::v1::GUIDANCE_METHOD_SEAM);
    EXPECT_TRUE(r.has_seed());
    seeds.insert(r.seed());
    if (i > 0) {
      // The fake answers chunk i (1-based) to request i − 1: request i carries its rows [2, 6).
      ASSERT_TRUE(r.has_previous_tail()) << i;
      Result<std::vector<float>> tail = ReadFloatTensor(r.previous_tail(), "tail", {4, 2});
      ASSERT_TRUE(tail.ok()) << tail.status().ToString();
      for (int row = 0; row < 4; ++row) {
        for (int d = 0; d < 2; ++d) {
          EXPECT_FLOAT_EQ((*tail)[static_cast<size_t>(row * 2 + d)], FakeAction(i, 2 + row, d));
        }
      }
      // The pixels move a little from request to request; most stay.
      const std::string& now = r.observation().images(0).pixels().data();
      const std::string& before = sent[i - 1].observation().images(0).pixels().data();
      ASSERT_EQ(now.size(), before.size());
      size_t differing = 0;
      for (size_t b = 0; b < now.size(); ++b) differing += now[b] != before[b] ? 1 : 0;
      EXPECT_GT(differing, 0u);
      EXPECT_LT(differing, 100u);
    }
  }
  EXPECT_EQ(seeds.size(), sent.size());
  ASSERT_EQ(level->methods.size(), 1u);
  EXPECT_EQ(level->methods[0].second.guidance_skipped, 0);  // the warm-up had no tail, not these
}

TEST_F(LoadGeneratorTest, AMeasuredRequestWithoutAPriorCountsAsGuidanceSkipped) {
  Result<LevelStats> level = RunLevel(*client_, metadata_, Options({1}, 3, 0), 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  ASSERT_EQ(level->methods.size(), 1u);
  EXPECT_EQ(level->methods[0].second.ok, 3);
  EXPECT_EQ(level->methods[0].second.guidance_skipped, 1);  // the fake applies NONE without a tail
}

TEST_F(LoadGeneratorTest, SessionModeReportsChunkIdAndExecutedActions) {
  LoadOptions o = Options({1}, 4, 0);
  o.mode = ChainMode::kSession;
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_EQ(level->ok, 4);
  // The fake applies guidance whenever a session is named, even a fresh one.
  ASSERT_EQ(level->methods.size(), 1u);
  EXPECT_EQ(level->methods[0].second.guidance_skipped, 0);

  const std::vector<seam::v1::InferRequest> sent = server_->service().infer_requests();
  ASSERT_EQ(sent.size(), 4u);
  for (size_t i = 0; i < sent.size(); ++i) {
    ASSERT_TRUE(sent[i].has_session()) << i;
    EXPECT_EQ(sent[i].session().session_id(), "session-1");
    EXPECT_EQ(sent[i].session().chunk_id(), i);  // 0 first, then the reply's chunk id
    EXPECT_EQ(sent[i].session().executed_actions(), i == 0 ? 0 : 2);
  }
  EXPECT_EQ(server_->service().start_session_calls(), 1);
  EXPECT_EQ(server_->service().ended_sessions(), std::vector<std::string>{"session-1"});
}

TEST_F(LoadGeneratorTest, ASessionTheServerLostIsStartedAgain) {
  std::atomic<int> calls{0};
  server_->service().set_infer_handler(
      [&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        if (++calls == 2) return grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown session");
        return server_->service().DefaultInfer(r, out);
      });
  LoadOptions o = Options({1}, 4, 0);
  o.mode = ChainMode::kSession;
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_EQ(level->ok, 3);
  EXPECT_EQ(level->errors, 1);
  EXPECT_EQ(server_->service().start_session_calls(), 2);
  const std::vector<seam::v1::InferRequest> sent = server_->service().infer_requests();
  ASSERT_EQ(sent.size(), 4u);
  EXPECT_EQ(sent[2].session().session_id(), "session-2");
  EXPECT_EQ(sent[2].session().chunk_id(), 0u);
}

TEST_F(LoadGeneratorTest, FailedRequestsAreCountedByStatusCode) {
  std::atomic<int> calls{0};
  server_->service().set_infer_handler(
      [&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        if (++calls % 3 == 0) return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "queue full");
        return server_->service().DefaultInfer(r, out);
      });
  Result<LevelStats> level = RunLevel(*client_, metadata_, Options({2}, 12, 0), 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_EQ(level->requests, 12);
  EXPECT_EQ(level->ok, 8);
  EXPECT_EQ(level->errors, 4);
  std::map<std::string, int64_t> codes(level->status_codes.begin(), level->status_codes.end());
  EXPECT_EQ(codes, (std::map<std::string, int64_t>{{"OK", 8}, {"RESOURCE_EXHAUSTED", 4}}));
  EXPECT_EQ(server_->service().infer_calls(), 12);
  EXPECT_DOUBLE_EQ(level->server.total_ms, 1.234);  // the fake's timing
}

TEST_F(LoadGeneratorTest, MethodDrawsAreReproducibleFromTheSeed) {
  const auto methods_sent = [&](uint64_t seed) {
    server_ = FakePolicyServer::Start();
    server_->service().set_metadata(FakeMetadata());
    PolicyClientOptions options;
    options.targets = {server_->address()};
    auto client = PolicyClient::Create(options);
    LoadOptions o = Options({1}, 40, 0);
    o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBaseline, 0.5}};
    o.seed = seed;
    Result<LevelStats> level = RunLevel(**client, metadata_, o, 0);
    EXPECT_TRUE(level.ok());
    std::vector<int> methods;
    for (const auto& r : server_->service().infer_requests()) methods.push_back(r.guidance().method());
    if (level.ok()) {
      EXPECT_EQ(level->methods[0].first, "seam");
      EXPECT_EQ(level->methods[0].second.requests + level->methods[1].second.requests, 40);
      EXPECT_EQ(level->methods[0].second.requests,
                std::count(methods.begin(), methods.end(), seam::v1::GUIDANCE_METHOD_SEAM));
    }
    return methods;
  };
  const std::vector<int> first = methods_sent(7);
  EXPECT_EQ(methods_sent(7), first);
  EXPECT_NE(methods_sent(8), first);
  const auto seam_count = std::count(first.begin(), first.end(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_GT(seam_count, 8);
  EXPECT_LT(seam_count, 32);
}

TEST_F(LoadGeneratorTest, EveryRequestNamesTheModelVersion) {
  LoadOptions o = Options({2}, 10, 1);
  o.model.model_name = "bifurcation";
  o.model.model_version = 12;
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  const auto sent = server_->service().infer_requests();
  ASSERT_EQ(sent.size(), 12u);  // warm-up included
  for (const auto& r : sent) {
    EXPECT_EQ(r.model_name(), "bifurcation");
    EXPECT_EQ(r.model_version(), 12);
  }
  // The fake answers without saying which version: every OK reply is counted as version 0,
  // and each one that named 12 as a mismatch.
  ASSERT_EQ(level->versions.size(), 2u);
  EXPECT_EQ(level->versions[0].first, 0);
  EXPECT_EQ(level->versions[0].second.ok, 10);
  EXPECT_EQ(level->versions[1].first, 12);
  EXPECT_EQ(level->versions[1].second.requested, 10);
  EXPECT_EQ(level->versions[1].second.requests, 0);
  EXPECT_EQ(level->version_mismatches, 10);
}

TEST_F(LoadGeneratorTest, VersionMixDrawsAreReproducibleAndLeaveTheOtherDrawsAlone) {
  struct Sent {
    std::vector<int64_t> versions;
    std::vector<uint64_t> seeds;
    std::vector<int> methods;
  };
  const auto run = [&](uint64_t seed, std::vector<VersionWeight> mix, LevelStats* stats) {
    server_ = FakePolicyServer::Start();
    server_->service().set_metadata(FakeMetadata());
    // Answers as the version named, except that version 13 fails every third call.
    std::atomic<int> calls{0};
    server_->service().set_infer_handler(
        [&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
          if (r.model_version() == 13 && ++calls % 3 == 0)
            return grpc::Status(grpc::StatusCode::UNAVAILABLE, "loading");
          grpc::Status status = server_->service().DefaultInfer(r, out);
          out->set_model_version(r.model_version());
          return status;
        });
    PolicyClientOptions options;
    options.targets = {server_->address()};
    options.retry.max_retries = 0;
    auto client = PolicyClient::Create(options);
    LoadOptions o = Options({1}, 200, 0);
    o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBaseline, 0.5}};
    o.seed = seed;
    o.version_mix = std::move(mix);
    Result<LevelStats> level = RunLevel(**client, metadata_, o, 0);
    EXPECT_TRUE(level.ok()) << level.status().ToString();
    if (level.ok() && stats != nullptr) *stats = *level;
    Sent sent;
    for (const auto& r : server_->service().infer_requests()) {
      sent.versions.push_back(r.model_version());
      sent.seeds.push_back(r.seed());
      sent.methods.push_back(r.guidance().method());
    }
    return sent;
  };
  LevelStats stats;
  const Sent first = run(5, {{12, 3.0}, {13, 1.0}}, &stats);
  ASSERT_EQ(first.versions.size(), 200u);
  const Sent again = run(5, {{12, 3.0}, {13, 1.0}}, nullptr);
  EXPECT_EQ(again.versions, first.versions);
  EXPECT_NE(run(6, {{12, 3.0}, {13, 1.0}}, nullptr).versions, first.versions);
  // The same seed without a mix sends the same methods and noise seeds.
  const Sent plain = run(5, {}, nullptr);
  EXPECT_EQ(plain.seeds, first.seeds);
  EXPECT_EQ(plain.methods, first.methods);
  EXPECT_EQ(std::count(plain.versions.begin(), plain.versions.end(), 0), 200);

  const int64_t asked_13 = std::count(first.versions.begin(), first.versions.end(), 13);
  EXPECT_GT(asked_13, 25);  // 50 expected; sd 6.1
  EXPECT_LT(asked_13, 75);
  // The breakdown: OK replies by the version that answered, failures by the one named.
  ASSERT_EQ(stats.versions.size(), 2u);
  const VersionStats& v12 = stats.versions[0].second;
  const VersionStats& v13 = stats.versions[1].second;
  EXPECT_EQ(stats.versions[0].first, 12);
  EXPECT_EQ(stats.versions[1].first, 13);
  EXPECT_EQ(v12.requested + v13.requested, 200);
  EXPECT_EQ(v13.requested, asked_13);
  EXPECT_EQ(v12.requests, v12.requested);
  EXPECT_EQ(v12.errors, 0);
  EXPECT_EQ(v13.requests, asked_13);
  EXPECT_EQ(v13.errors, asked_13 / 3);
  EXPECT_EQ(v13.ok + v13.errors, v13.requests);
  std::map<std::string, int64_t> codes(v13.status_codes.begin(), v13.status_codes.end());
  EXPECT_EQ(codes["UNAVAILABLE"], asked_13 / 3);
  EXPECT_EQ(v13.latency.count, v13.ok);
  EXPECT_EQ(stats.version_mismatches, 0);
}

TEST_F(LoadGeneratorTest, ControlRatePacesEachRobot) {
  LoadOptions o = Options({2}, 6, 0);
  o.control_hz = 50.0;  // K = 2 actions at 50 Hz: 40 ms between a reply and the next request
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_EQ(level->ok, 6);
  // Two robots, three requests each: at least two 40 ms periods per robot.
  EXPECT_GE(level->wall_s, 0.08);
}

TEST_F(LoadGeneratorTest, DurationModeRunsForTheDuration) {
  LoadOptions o = Options({2}, 0, 1);
  o.duration_s = 0.3;
  std::vector<LevelProgress> seen;
  RunHooks hooks;
  hooks.progress = [&](const LevelProgress& p) { seen.push_back(p); };
  hooks.progress_interval = std::chrono::milliseconds(20);
  Result<LevelStats> level = RunLevel(*client_, metadata_, o, 0, hooks);
  ASSERT_TRUE(level.ok()) << level.status().ToString();
  EXPECT_GT(level->requests, 2);
  EXPECT_EQ(level->ok, level->requests);
  EXPECT_GE(level->wall_s, 0.3);
  EXPECT_LT(level->wall_s, 2.0);
  EXPECT_EQ(level->warmup_requests, 2);
  ASSERT_FALSE(seen.empty());
  EXPECT_FALSE(seen.back().warming_up);
  EXPECT_EQ(seen.back().measured_done, level->requests);
}

TEST_F(LoadGeneratorTest, RunLoadSweepsTheLevels) {
  Result<std::vector<LevelStats>> levels = RunLoad(*client_, metadata_, Options({1, 3}, 6, 1));
  ASSERT_TRUE(levels.ok()) << levels.status().ToString();
  ASSERT_EQ(levels->size(), 2u);
  EXPECT_EQ((*levels)[0].concurrency, 1);
  EXPECT_EQ((*levels)[1].concurrency, 3);
  EXPECT_EQ((*levels)[0].requests, 6);
  EXPECT_EQ((*levels)[1].requests, 6);
  EXPECT_EQ((*levels)[1].warmup_requests, 3);
  EXPECT_EQ(server_->service().infer_calls(), 6 + 1 + 6 + 3);
}

}  // namespace
}  // namespace seam::load
