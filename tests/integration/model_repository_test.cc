// seam-server over a model repository (docs/model-repository.md), in-process on the tiny
// bundle: routing by version and label, GetMetadata's list, sessions pinned to a version
// and ended by its unload, a hot swap under load with no failed request, a version that
// fails to load, and the ModelControl service behind the token and the memory budget.
#include <atomic>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "seam/v1/model_control.grpc.pb.h"
#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/service/seam_server.h"
#include "tests/integration/service_fixture.h"

namespace seam {
namespace {

namespace fs = std::filesystem;
using testing::BaseRequest;
using testing::Ok;
using testing::TestDataPath;

constexpr char kToken[] = "repository-test-token";

class RepositoryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::random_device rd;
    root_ = fs::temp_directory_path() / ("seam_repository_e2e_" + std::to_string(rd()));
    fs::create_directories(root_);
  }
  void TearDown() override {
    server_.reset();
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  // A copy of the tiny bundle as DIR/<model>/<version>, staged under another name and
  // renamed into place, as docs/model-repository.md tells operators to do.
  void AddVersion(const std::string& model, int64_t version, bool corrupt = false) const {
    const fs::path staged = root_ / ("." + model + "-" + std::to_string(version));
    fs::copy(TestDataPath("tiny"), staged, fs::copy_options::recursive);
    if (corrupt) std::ofstream(staged / "expert.pt", std::ios::app) << "tampered";
    fs::create_directories(root_ / model);
    fs::rename(staged, root_ / model / std::to_string(version));
  }

  void Start(const std::string& policy = "latest", int64_t budget_mb = 0, const std::string& labels = "") {
    ServerOptions o;
    o.repository.dir = root_.string();
    o.repository.version_policy = policy;
    o.repository.poll = std::chrono::seconds(0);  // the tests reload explicitly
    o.repository.max_model_memory_mb = budget_mb;
    if (!labels.empty()) {
      o.repository.labels_file = (root_ / "labels.json").string();
      std::ofstream(o.repository.labels_file) << labels;
    }
    o.model_control = true;
    o.service.auth_token = kToken;
    o.service.workers = 2;
    o.listen = "127.0.0.1:0";
    o.metrics_listen = "";
    auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = std::move(server).value();
    auto channel =
        grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials());
    stub_ = seam::v1::PolicyService::NewStub(channel);
    control_ = seam::v1::ModelControl::NewStub(channel);
  }

  static void Authorize(grpc::ClientContext* context) {
    context->AddMetadata("authorization", std::string("Bearer ") + kToken);
    context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  }
  grpc::Status Infer(const seam::v1::InferRequest& request, seam::v1::InferResponse* response) {
    grpc::ClientContext context;
    Authorize(&context);
    return stub_->Infer(&context, request, response);
  }
  seam::v1::ListModelsResponse List() {
    grpc::ClientContext context;
    Authorize(&context);
    seam::v1::ListModelsResponse response;
    EXPECT_TRUE(Ok(control_->ListModels(&context, seam::v1::ListModelsRequest(), &response)));
    return response;
  }
  grpc::Status Reload() {
    grpc::ClientContext context;
    Authorize(&context);
    seam::v1::ReloadRepositoryResponse response;
    return control_->ReloadRepository(&context, seam::v1::ReloadRepositoryRequest(), &response);
  }
  std::string StartSession() {
    grpc::ClientContext context;
    Authorize(&context);
    seam::v1::StartSessionResponse response;
    EXPECT_TRUE(Ok(stub_->StartSession(&context, seam::v1::StartSessionRequest(), &response)));
    return response.session_id();
  }
  static std::map<int64_t, seam::v1::ModelVersionState> States(const seam::v1::ListModelsResponse& list) {
    std::map<int64_t, seam::v1::ModelVersionState> states;
    for (const auto& m : list.models()) states[m.version()] = m.state();
    return states;
  }

  fs::path root_;
  std::unique_ptr<SeamServer> server_;
  std::unique_ptr<seam::v1::PolicyService::Stub> stub_;
  std::unique_ptr<seam::v1::ModelControl::Stub> control_;
};

TEST_F(RepositoryTest, RoutesByVersionAndLabelAndListsEveryVersion) {
  AddVersion("tiny", 1);
  AddVersion("tiny", 2);
  Start("all", 0, R"({"tiny": {"stable": 1, "canary": 2}})");
  seam::v1::InferResponse r;
  ASSERT_TRUE(Ok(Infer(BaseRequest(3), &r)));
  EXPECT_EQ(r.model_name(), "tiny");
  EXPECT_EQ(r.model_version(), 2) << "the newest ready version by default";
  seam::v1::InferRequest v1 = BaseRequest(3);
  v1.set_model_version(1);
  ASSERT_TRUE(Ok(Infer(v1, &r)));
  EXPECT_EQ(r.model_version(), 1);
  seam::v1::InferRequest stable = BaseRequest(3);
  stable.set_version_label("stable");
  ASSERT_TRUE(Ok(Infer(stable, &r)));
  EXPECT_EQ(r.model_version(), 1);

  seam::v1::GetMetadataRequest which;
  which.set_version_label("canary");
  seam::v1::ModelMetadata metadata;
  grpc::ClientContext context;
  Authorize(&context);
  ASSERT_TRUE(Ok(stub_->GetMetadata(&context, which, &metadata)));
  EXPECT_EQ(metadata.version(), 2);
  ASSERT_EQ(metadata.models_size(), 2);
  for (const auto& m : metadata.models()) {
    EXPECT_EQ(m.state(), seam::v1::MODEL_VERSION_STATE_READY);
    EXPECT_TRUE(m.is_default());
    ASSERT_EQ(m.labels_size(), 1);
    EXPECT_EQ(m.labels(0), m.version() == 1 ? "stable" : "canary");
    EXPECT_GT(m.estimated_bytes(), 0);
  }
}

TEST_F(RepositoryTest, ASessionStaysOnItsVersionAndEndsWhenItIsUnloaded) {
  AddVersion("tiny", 1);
  AddVersion("tiny", 2);
  Start("all");
  const std::string session = StartSession();
  seam::v1::InferRequest first = BaseRequest(4);
  first.set_model_version(1);
  first.mutable_session()->set_session_id(session);
  seam::v1::InferResponse r;
  ASSERT_TRUE(Ok(Infer(first, &r)));
  ASSERT_EQ(r.model_version(), 1);

  seam::v1::InferRequest next = BaseRequest(5);
  next.mutable_session()->set_session_id(session);
  next.mutable_session()->set_chunk_id(r.chunk_id());
  next.mutable_session()->set_executed_actions(10);
  ASSERT_TRUE(Ok(Infer(next, &r)));
  EXPECT_EQ(r.model_version(), 1) << "pinned to the version of its last chunk, not the newest";
  EXPECT_EQ(r.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);

  grpc::ClientContext unload_context;
  Authorize(&unload_context);
  seam::v1::UnloadModelRequest unload;
  unload.set_model_name("tiny");
  unload.set_version(1);
  seam::v1::UnloadModelResponse unloaded;
  ASSERT_TRUE(Ok(control_->UnloadModel(&unload_context, unload, &unloaded)));

  next.mutable_session()->set_chunk_id(r.chunk_id());
  const grpc::Status ended = Infer(next, &r);
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(ended.error_message().find("version 1 of model 'tiny'"), std::string::npos) << ended.error_message();

  // Naming a version moves the session; its tail is re-expressed in that version's stats.
  next.set_model_version(2);
  seam::v1::InferResponse moved;
  ASSERT_TRUE(Ok(Infer(next, &moved)));
  EXPECT_EQ(moved.model_version(), 2);
  EXPECT_EQ(moved.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
}

TEST_F(RepositoryTest, AHotSwapUnderLoadFailsNoRequest) {
  AddVersion("tiny", 1);
  Start("latest");
  std::atomic<bool> stop{false};
  std::atomic<int> failures{0};
  std::mutex mu;
  std::map<int64_t, int> answered;  // version -> replies
  std::string first_failure;
  auto robot = [&](int seed) {
    for (int i = 0; !stop.load(); ++i) {
      seam::v1::InferResponse r;
      const grpc::Status status = Infer(BaseRequest(static_cast<uint64_t>(seed) * 1000 + static_cast<uint64_t>(i)), &r);
      std::lock_guard lock(mu);
      if (!status.ok()) {
        if (failures++ == 0) first_failure = status.error_message();
        continue;
      }
      ++answered[r.model_version()];
    }
  };
  std::thread a(robot, 1), b(robot, 2);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  AddVersion("tiny", 2);
  ASSERT_TRUE(Ok(Reload()));
  // Version 2 answers from now on; the robots go on until it has answered a few (bounded,
  // as a sanitizer build can take a second per request).
  for (const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
       std::chrono::steady_clock::now() < until;) {
    {
      std::lock_guard lock(mu);
      if (answered[2] >= 4) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  stop = true;
  a.join();
  b.join();
  EXPECT_EQ(failures.load(), 0) << first_failure;
  EXPECT_GT(answered[1], 0);
  EXPECT_GT(answered[2], 0);
  seam::v1::InferResponse r;
  ASSERT_TRUE(Ok(Infer(BaseRequest(9), &r)));
  EXPECT_EQ(r.model_version(), 2);
  // Version 1 goes once its last request is done with it, just after that request's reply.
  for (int i = 0; i < 500 && States(List()).count(1) != 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(States(List()), (std::map<int64_t, seam::v1::ModelVersionState>{{2, seam::v1::MODEL_VERSION_STATE_READY}}));
}

TEST_F(RepositoryTest, AVersionThatFailsItsChecksumsIsReportedAndNeverServes) {
  AddVersion("tiny", 1);
  AddVersion("tiny", 2, /*corrupt=*/true);
  Start("all");
  const auto list = List();
  const auto states = States(list);
  EXPECT_EQ(states.at(1), seam::v1::MODEL_VERSION_STATE_READY);
  EXPECT_EQ(states.at(2), seam::v1::MODEL_VERSION_STATE_FAILED);
  seam::v1::InferResponse r;
  ASSERT_TRUE(Ok(Infer(BaseRequest(1), &r)));
  EXPECT_EQ(r.model_version(), 1);
  seam::v1::InferRequest v2 = BaseRequest(1);
  v2.set_model_version(2);
  const grpc::Status refused = Infer(v2, &r);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(refused.error_message().find("failed to load"), std::string::npos) << refused.error_message();
}

TEST_F(RepositoryTest, ModelControlNeedsTheTokenAndKeepsTheBudgetAndTheLastVersion) {
  AddVersion("tiny", 1);
  AddVersion("tiny", 2);
  const int64_t one_bundle_mb = 1;  // the tiny bundle's files are under 1 MiB; two are over
  ASSERT_LT(fs::file_size(fs::path(TestDataPath("tiny")) / "expert.pt"), size_t{1} << 20);
  Start("latest", one_bundle_mb);
  {
    grpc::ClientContext context;  // no token
    seam::v1::ListModelsResponse response;
    EXPECT_EQ(control_->ListModels(&context, seam::v1::ListModelsRequest(), &response).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  grpc::ClientContext load_context;
  Authorize(&load_context);
  seam::v1::LoadModelRequest load;
  load.set_model_name("tiny");
  load.set_version(1);
  seam::v1::LoadModelResponse loaded;
  const grpc::Status budget = control_->LoadModel(&load_context, load, &loaded);
  EXPECT_EQ(budget.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(budget.error_message().find("--max-model-memory-mb 1"), std::string::npos) << budget.error_message();

  grpc::ClientContext unload_context;
  Authorize(&unload_context);
  seam::v1::UnloadModelRequest unload;
  unload.set_model_name("tiny");
  unload.set_version(2);
  seam::v1::UnloadModelResponse unloaded;
  EXPECT_EQ(control_->UnloadModel(&unload_context, unload, &unloaded).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  const auto list = List();
  EXPECT_EQ(list.memory_budget_bytes(), int64_t{1} << 20);
  EXPECT_GT(list.memory_used_bytes(), 0);
}

}  // namespace
}  // namespace seam
