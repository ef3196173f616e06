// Checkpoints imported by model_export and served by this process's gRPC server, one case per
// upstream on-disk format (scripts/make_test_bundles.sh writes them):
//   plain          synthetic_ckpt/ (our own minimal layout) -> imported_libero/
//   openpi_libero  openpi's converter output (bf16, config.json, assets/physical-intelligence/
//                  libero/) -> imported_openpi_libero/: state input "none" from the profile
//   lerobot_train  a lerobot-train directory ("model." keys, config.json, processor files and
//                  their normalizer / unnormalizer safetensors, no assets/) ->
//                  imported_lerobot_train/: LeRobot's QUANTILES, H and K from config.json
//   lerobot_base   lerobot/pi05_base style (bare names, mixed f32/bf16, an empty normalizer)
//                  imported with --norm-stats -> imported_lerobot_base/
// Each reference (import_reference*.json, tests/make_import_reference.py) is Python's, with the
// stats read from the upstream files themselves and upstream's formula and prompt format:
// sentencepiece for the tokens, the bundle's TorchScript through the reference sampler for
// the chunk, unnormalized in robot units.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <google/protobuf/struct.pb.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/preprocess/isolated_sentencepiece_tokenizer.h"
#include "server/preprocess/prompt_builder.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/proto_tensors.h"

namespace seam {
namespace {

using testing::SetTensor;
using testing::TestDataPath;

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerBuild = true;  // their runtimes refuse the plugin's RTLD_DEEPBIND
#else
constexpr bool kSanitizerBuild = false;
#endif

struct ImportCase {
  const char* name;
  const char* reference;  // in the test data directory
};

uint32_t Bits(float v) {
  uint32_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  return bits;
}

class CheckpointImportTest : public ::testing::TestWithParam<ImportCase> {
 protected:
  void SetUp() override {
    if (kSanitizerBuild) GTEST_SKIP() << "sanitizer runtimes refuse RTLD_DEEPBIND";
    std::ifstream in(TestDataPath(GetParam().reference));
    ASSERT_TRUE(in) << "cannot open " << TestDataPath(GetParam().reference);
    reference_ = nlohmann::json::parse(in);
    ASSERT_EQ(reference_["format"].get<std::string>(), "import-reference/2");
    bundle_ = TestDataPath(reference_["bundle"].get<std::string>());
    auto manifest = ReadBundleManifest(bundle_);
    ASSERT_TRUE(manifest.ok()) << manifest.status().ToString();
    manifest_ = *manifest;
  }

  nlohmann::json reference_;
  std::string bundle_;
  BundleManifest manifest_;
};

// What upstream's files say the model is: its state input, H, K and real dims.
TEST_P(CheckpointImportTest, ManifestSaysWhatTheCheckpointSays) {
  const nlohmann::json& expected = reference_["expected"];
  EXPECT_EQ(manifest_.state_input, expected["state_input"].get<std::string>());
  EXPECT_EQ(manifest_.horizon, expected["horizon"].get<int>());
  EXPECT_EQ(manifest_.default_execute_steps, expected["execute_steps"].get<int>());
  EXPECT_EQ(manifest_.real_action_dim, expected["real_action_dim"].get<int>());
  EXPECT_EQ(manifest_.tokenizer_type, "sentencepiece");
}

// The server's state normalizer (from the bundle's stats) against upstream's formula on
// upstream's stats, bit for bit; then its PromptBuilder with the plugin tokenizer against
// Python's sentencepiece on upstream's prompt format, token for token. This process links
// gRPC's libprotobuf, which would abort a process that also linked Debian's libsentencepiece;
// using a protobuf message first proves it is really loaded.
TEST_P(CheckpointImportTest, NormalizerAndPromptTokensMatchUpstream) {
  google::protobuf::Struct loaded;
  (*loaded.mutable_fields())["libprotobuf"].set_bool_value(true);
  ASSERT_GT(loaded.ByteSizeLong(), 0u);
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(bundle_ + "/" + manifest_.tokenizer_path);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  std::shared_ptr<const Tokenizer> shared(std::move(tokenizer).value());
  auto state_input = ParseStateInput(manifest_.state_input);
  ASSERT_TRUE(state_input.ok()) << state_input.status().ToString();
  auto builder = PromptBuilder::Create(shared, *state_input, manifest_.max_tokens);
  ASSERT_TRUE(builder.ok()) << builder.status().ToString();
  const QuantileStats& stats = manifest_.state_stats;
  auto normalizer = QuantileNormalizer::Create(stats.q01, stats.q99, stats.lerobot_eps);
  ASSERT_TRUE(normalizer.ok()) << normalizer.status().ToString();

  ASSERT_GE(reference_["tokenizer"].size(), 4u);
  for (const auto& c : reference_["tokenizer"]) {
    std::vector<float> state = c["state"].get<std::vector<float>>();
    ASSERT_TRUE(normalizer->Normalize(state, "observation.state").ok());
    const auto expected_state = c["normalized_state"].get<std::vector<float>>();
    ASSERT_EQ(state.size(), expected_state.size());
    for (size_t d = 0; d < state.size(); ++d) {
      EXPECT_EQ(Bits(state[d]), Bits(expected_state[d]))
          << "dim " << d << ": C++ " << state[d] << ", upstream " << expected_state[d];
    }
    const std::string prompt = c["prompt"].get<std::string>();
    if (c.contains("text")) {
      auto cleaned = CleanPrompt(prompt);
      ASSERT_TRUE(cleaned.ok());
      EXPECT_EQ(DiscreteStatePromptText(*cleaned, state.data(), state.size()), c["text"].get<std::string>());
    }
    auto ids = builder->Tokenize(prompt, state.data(), state.size());
    ASSERT_TRUE(ids.ok()) << ids.status().ToString();
    EXPECT_EQ(*ids, c["ids"].get<std::vector<int64_t>>()) << prompt;
  }
}

// Import, serve, Infer: the chunk comes back in robot units, unnormalized with the
// checkpoint's stats and formula, equal to the Python reference; the server's own prompt path
// (normalize state, discretize, SentencePiece; or no state) agrees with upstream's, or the
// chunk would not.
TEST_P(CheckpointImportTest, ServedBundleAnswersThePythonReferenceInRobotUnits) {
  ServerOptions options;
  options.engine.model_dir = bundle_;
  options.listen = "127.0.0.1:0";
  options.metrics_listen = "";
  auto server = SeamServer::Start(options, LoadTorchPolicyEngine);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto stub = seam::v1::PolicyService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string((*server)->port()), grpc::InsecureChannelCredentials()));

  const nlohmann::json& expected = reference_["expected"];
  const int horizon = expected["horizon"].get<int>();
  const int real = expected["real_action_dim"].get<int>();
  grpc::ClientContext meta_context;
  seam::v1::ModelMetadata metadata;
  ASSERT_TRUE(stub->GetMetadata(&meta_context, seam::v1::GetMetadataRequest(), &metadata).ok());
  EXPECT_EQ(metadata.real_action_dim(), real);
  EXPECT_EQ(metadata.horizon(), horizon);

  const nlohmann::json& ref = reference_["infer"];
  const auto state = ref["state"].get<std::vector<float>>();
  const auto noise = ref["noise"].get<std::vector<float>>();
  const auto expected_actions = ref["actions"].get<std::vector<float>>();
  const int size = ref["image_size"].get<int>();
  seam::v1::InferRequest request;
  auto* obs = request.mutable_observation();
  obs->set_prompt(ref["prompt"].get<std::string>());
  SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT32, {static_cast<int64_t>(state.size())}, state.data(),
            state.size() * 4);
  for (size_t i = 0; i < ref["cameras"].size(); ++i) {
    const auto pixels = ref["images"][i].get<std::vector<uint8_t>>();
    auto* image = obs->add_images();
    image->set_camera(ref["cameras"][i].get<std::string>());
    SetTensor(image->mutable_pixels(), seam::v1::DATA_TYPE_UINT8, {size, size, 3}, pixels.data(), pixels.size());
  }
  const int64_t width = static_cast<int64_t>(noise.size()) / horizon;
  SetTensor(request.mutable_initial_noise(), seam::v1::DATA_TYPE_FLOAT32, {horizon, width}, noise.data(),
            noise.size() * 4);
  request.set_num_steps(ref["num_steps"].get<int>());

  grpc::ClientContext context;
  seam::v1::InferResponse response;
  grpc::Status status = stub->Infer(&context, request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(response.actions().shape_size(), 2);
  EXPECT_EQ(response.actions().shape(0), horizon);
  EXPECT_EQ(response.actions().shape(1), real);
  std::vector<float> actions(response.actions().data().size() / 4);
  std::memcpy(actions.data(), response.actions().data().data(), actions.size() * 4);
  ASSERT_EQ(actions.size(), expected_actions.size());
  double worst = 0;
  for (size_t i = 0; i < actions.size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(actions[i] - expected_actions[i])) /
                                std::max(1.0, static_cast<double>(std::abs(expected_actions[i]))));
  }
  EXPECT_LT(worst, 1e-4);
  // Robot units, not model units: with the checkpoint's stats the normalized chunk would
  // be a different set of numbers.
  const auto normalized = ref["normalized_chunk_real"].get<std::vector<float>>();
  double moved = 0;
  for (size_t i = 0; i < actions.size(); ++i) {
    moved = std::max(moved, static_cast<double>(std::abs(actions[i] - normalized[i])));
  }
  EXPECT_GT(moved, 0.1);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, CheckpointImportTest,
                         ::testing::Values(ImportCase{"plain", "import_reference.json"},
                                           ImportCase{"openpi_libero", "import_reference_openpi_libero.json"},
                                           ImportCase{"lerobot_train", "import_reference_lerobot_train.json"},
                                           ImportCase{"lerobot_base", "import_reference_lerobot_base.json"}),
                         [](const auto& p) { return std::string(p.param.name); });

}  // namespace
}  // namespace seam
