// A checkpoint in openpi's layout, imported by model_export (scripts/make_test_bundles.sh:
// synthetic_ckpt/ -> imported_libero/), served by this process's gRPC server. The reference
// (import_reference.json, tests/make_import_reference.py) is Python's: sentencepiece for the
// tokens, the bundle's TorchScript through the reference sampler for the chunk.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include <google/protobuf/struct.pb.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "seam/v1/policy.grpc.pb.h"
#include "server/preprocess/isolated_sentencepiece_tokenizer.h"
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

nlohmann::json Reference() {
  std::ifstream in(TestDataPath("import_reference.json"));
  return nlohmann::json::parse(in);
}

// This process links gRPC's libprotobuf, which would abort a process that also linked
// Debian's libsentencepiece; using a protobuf message first proves it is really loaded.
TEST(CheckpointImportTest, PluginTokenizerMatchesPythonSentencePieceBesideGrpcProtobuf) {
  if (kSanitizerBuild) GTEST_SKIP() << "sanitizer runtimes refuse RTLD_DEEPBIND";
  google::protobuf::Struct loaded;
  (*loaded.mutable_fields())["libprotobuf"].set_bool_value(true);
  ASSERT_GT(loaded.ByteSizeLong(), 0u);
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(TestDataPath("imported_libero/tokenizer.model"));
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  const nlohmann::json reference = Reference();
  ASSERT_GE(reference["tokenizer"].size(), 4u);
  for (const auto& c : reference["tokenizer"]) {
    auto ids = (*tokenizer)->Encode(c["text"].get<std::string>(), true);
    ASSERT_TRUE(ids.ok()) << ids.status().ToString();
    EXPECT_EQ(*ids, c["ids"].get<std::vector<int64_t>>()) << c["text"];
  }
}

// Import, serve, Infer: the chunk comes back in robot units, unnormalized with the
// checkpoint's stats, equal to the Python reference; and the server's own prompt path
// (normalize state, discretize, SentencePiece) agrees with Python's, or the chunk would not.
TEST(CheckpointImportTest, ServedImportedBundleAnswersThePythonReferenceInRobotUnits) {
  if (kSanitizerBuild) GTEST_SKIP() << "sanitizer runtimes refuse RTLD_DEEPBIND";
  ServerOptions options;
  options.model_dir = TestDataPath("imported_libero");
  options.listen = "127.0.0.1:0";
  options.metrics_listen = "";
  auto server = SeamServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto stub = seam::v1::PolicyService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string((*server)->port()), grpc::InsecureChannelCredentials()));

  grpc::ClientContext meta_context;
  seam::v1::ModelMetadata metadata;
  ASSERT_TRUE(stub->GetMetadata(&meta_context, seam::v1::GetMetadataRequest(), &metadata).ok());
  EXPECT_EQ(metadata.real_action_dim(), 7);  // the LIBERO profile
  EXPECT_EQ(metadata.horizon(), 10);

  const nlohmann::json ref = Reference()["infer"];
  const auto state = ref["state"].get<std::vector<float>>();
  const auto noise = ref["noise"].get<std::vector<float>>();
  const auto expected = ref["actions"].get<std::vector<float>>();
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
  SetTensor(request.mutable_initial_noise(), seam::v1::DATA_TYPE_FLOAT32, {10, 32}, noise.data(), noise.size() * 4);
  request.set_num_steps(ref["num_steps"].get<int>());

  grpc::ClientContext context;
  seam::v1::InferResponse response;
  grpc::Status status = stub->Infer(&context, request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(response.actions().shape_size(), 2);
  EXPECT_EQ(response.actions().shape(0), 10);
  EXPECT_EQ(response.actions().shape(1), 7);
  std::vector<float> actions(response.actions().data().size() / 4);
  std::memcpy(actions.data(), response.actions().data().data(), actions.size() * 4);
  ASSERT_EQ(actions.size(), expected.size());
  double worst = 0;
  for (size_t i = 0; i < actions.size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(actions[i] - expected[i])) /
                                std::max(1.0, static_cast<double>(std::abs(expected[i]))));
  }
  EXPECT_LT(worst, 1e-4);
  // Robot units, not model units: with the checkpoint's stats the normalized chunk would
  // be a different set of numbers.
  const auto normalized = ref["normalized_chunk_real"].get<std::vector<float>>();
  double moved = 0;
  for (size_t i = 0; i < actions.size(); ++i) moved = std::max(moved, static_cast<double>(std::abs(actions[i] - normalized[i])));
  EXPECT_GT(moved, 0.1);
}

}  // namespace
}  // namespace seam
