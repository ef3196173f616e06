#include "client/client_lib/policy_client.h"

#include <atomic>
#include <chrono>
#include <future>
#include <mutex>
#include <thread>

#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"
#include "client/client_lib/testing/fake_policy_server.h"

namespace seam {
namespace {

using std::chrono::milliseconds;
using testing::FakePolicyServer;

PolicyClientOptions FastOptions(std::vector<std::string> targets) {
  PolicyClientOptions options;
  options.targets = std::move(targets);
  options.default_deadline = milliseconds(5000);
  options.retry.initial_backoff = milliseconds(1);
  options.retry.max_backoff = milliseconds(5);
  return options;
}

std::unique_ptr<PolicyClient> MakeClient(const PolicyClientOptions& options) {
  auto client = PolicyClient::Create(options);
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  return client.ok() ? std::move(client).value() : nullptr;
}

seam::v1::InferRequest SmallRequest() {
  seam::v1::InferRequest request;
  request.mutable_observation()->set_prompt("pick up the cube");
  request.set_seed(7);
  request.set_request_id("r1");
  return request;
}

// A handler that fails with `code` for the first `failures` calls, then answers normally.
testing::FakePolicyService::InferHandler FailFirst(testing::FakePolicyService* service, int failures,
                                                   grpc::StatusCode code, std::shared_ptr<std::atomic<int>> seen) {
  return [=](grpc::ServerContext*, const seam::v1::InferRequest& request, seam::v1::InferResponse* response) {
    if (seen->fetch_add(1) < failures) return grpc::Status(code, "replica warming up");
    return service->DefaultInfer(request, response);
  };
}

// A closed port: a server is started and stopped on it.
std::string DeadAddress() {
  auto server = FakePolicyServer::Start();
  const std::string address = server->address();
  server.reset();
  return address;
}

class PolicyClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = FakePolicyServer::Start();
    ASSERT_NE(server_, nullptr);
  }
  testing::FakePolicyService& service() { return server_->service(); }

  std::unique_ptr<FakePolicyServer> server_;
};

TEST_F(PolicyClientTest, MetadataRoundTrip) {
  auto client = MakeClient(FastOptions({server_->address()}));
  auto metadata = client->GetMetadata();
  ASSERT_TRUE(metadata.ok()) << metadata.status().ToString();
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*metadata, service().metadata()));
  EXPECT_EQ(metadata->horizon(), 6);
  EXPECT_EQ(metadata->dim_groups().at("position").dims(0), 0);
  EXPECT_EQ(service().metadata_calls(), 1);
}

TEST_F(PolicyClientTest, GetMetadataForSendsTheSelectorAndRefusesABadOne) {
  auto client = MakeClient(FastOptions({server_->address()}));
  ASSERT_TRUE(client->GetMetadata().ok());
  ModelSelector model;
  model.model_name = "bifurcation";
  model.model_version = 13;
  ASSERT_TRUE(client->GetMetadataFor(model).ok());
  model.model_version = 0;
  model.version_label = "canary";
  ASSERT_TRUE(client->GetMetadataFor(model).ok());
  const auto requests = service().metadata_requests();
  ASSERT_EQ(requests.size(), 3u);
  EXPECT_EQ(requests[0].model_name(), "");  // the old call asks for the default, as before
  EXPECT_EQ(requests[0].model_version(), 0);
  EXPECT_EQ(requests[1].model_name(), "bifurcation");
  EXPECT_EQ(requests[1].model_version(), 13);
  EXPECT_EQ(requests[1].version_label(), "");
  EXPECT_EQ(requests[2].version_label(), "canary");
  EXPECT_EQ(requests[2].model_version(), 0);

  // A version and a label together never reach the server.
  model.model_version = 13;
  auto both = client->GetMetadataFor(model);
  EXPECT_EQ(both.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(both.status().message().find("exclusive"), std::string::npos) << both.status().ToString();
  model.version_label.clear();
  model.model_version = -1;
  EXPECT_EQ(client->GetMetadataFor(model).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(service().metadata_calls(), 3);
}

TEST(ModelSelectorTest, AppliesEveryFieldAndDescribesItself) {
  ModelSelector model;
  EXPECT_TRUE(model.is_default());
  EXPECT_EQ(DescribeModelSelector(model), "the default model");
  seam::v1::InferRequest request;
  request.set_model_name("stale");
  request.set_version_label("stale");
  ApplyModelSelector(model, &request);  // replaces, so a reused request carries no stale label
  EXPECT_EQ(request.model_name(), "");
  EXPECT_EQ(request.version_label(), "");
  model.model_name = "bifurcation";
  model.model_version = 12;
  EXPECT_FALSE(model.is_default());
  ApplyModelSelector(model, &request);
  EXPECT_EQ(request.model_name(), "bifurcation");
  EXPECT_EQ(request.model_version(), 12);
  EXPECT_EQ(DescribeModelSelector(model), "bifurcation v12");
  model.model_version = 0;
  model.version_label = "stable";
  EXPECT_EQ(DescribeModelSelector(model), "bifurcation (label 'stable')");
  EXPECT_TRUE(ValidateModelSelector(model).ok());
}

TEST_F(PolicyClientTest, InferRoundTrip) {
  auto client = MakeClient(FastOptions({server_->address()}));
  auto response = client->Infer(SmallRequest());
  ASSERT_TRUE(response.ok()) << response.status().ToString();
  EXPECT_EQ(response->chunk_id(), 1u);
  EXPECT_EQ(response->seed(), 7u);
  EXPECT_EQ(response->request_id(), "r1");
  auto actions = ReadFloatTensor(response->actions(), "actions", {6, 2});
  ASSERT_TRUE(actions.ok());
  EXPECT_FLOAT_EQ((*actions)[1 * 2 + 1], testing::FakeAction(1, 1, 1));
  ASSERT_EQ(service().infer_requests().size(), 1u);
  EXPECT_EQ(service().infer_requests()[0].observation().prompt(), "pick up the cube");
}

TEST_F(PolicyClientTest, EveryCallCarriesTheDefaultDeadline) {
  std::atomic<int64_t> remaining_ms{-1};
  service().set_infer_handler(
      [&](grpc::ServerContext* context, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        remaining_ms =
            std::chrono::duration_cast<milliseconds>(context->deadline() - std::chrono::system_clock::now()).count();
        return service().DefaultInfer(r, out);
      });
  PolicyClientOptions options = FastOptions({server_->address()});
  options.default_deadline = milliseconds(3000);
  auto client = MakeClient(options);
  // The wire carries a timeout that gRPC rounds up a little, hence the slack above. The
  // lower bound stays far from 3000 ms: on a loaded CI machine the call may take a while
  // to reach the handler, and only "the default applied, not the 700 ms one" matters.
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  EXPECT_GT(remaining_ms.load(), 1000);
  EXPECT_LE(remaining_ms.load(), 3050);

  ASSERT_TRUE(client->Infer(SmallRequest(), milliseconds(700)).ok());
  EXPECT_GT(remaining_ms.load(), 0);
  EXPECT_LE(remaining_ms.load(), 750);
}

TEST_F(PolicyClientTest, SlowServerGivesDeadlineExceededWithoutRetry) {
  service().set_infer_handler(
      [](grpc::ServerContext* context, const seam::v1::InferRequest&, seam::v1::InferResponse*) {
        const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
        while (!context->IsCancelled() && std::chrono::steady_clock::now() < until) {
          std::this_thread::sleep_for(milliseconds(5));
        }
        return grpc::Status(grpc::StatusCode::INTERNAL, "too late");
      });
  auto client = MakeClient(FastOptions({server_->address()}));
  const auto start = std::chrono::steady_clock::now();
  auto response = client->Infer(SmallRequest(), milliseconds(100));
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_LT(elapsed, milliseconds(1500));
  EXPECT_EQ(service().infer_calls(), 1);
}

TEST_F(PolicyClientTest, RetriesUnavailableThenSucceeds) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  auto response = client->Infer(SmallRequest());
  ASSERT_TRUE(response.ok()) << response.status().ToString();
  EXPECT_EQ(service().infer_calls(), 3);
}

TEST_F(PolicyClientTest, GivesUpAfterMaxRetriesWithTheLastError) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 100, grpc::StatusCode::UNAVAILABLE, seen));
  PolicyClientOptions options = FastOptions({server_->address()});
  options.retry.max_retries = 2;
  auto client = MakeClient(options);
  auto response = client->Infer(SmallRequest());
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(response.status().message().find("replica warming up"), std::string::npos);
  EXPECT_NE(response.status().message().find("3 attempts"), std::string::npos);
  EXPECT_EQ(service().infer_calls(), 3);
}

TEST_F(PolicyClientTest, InferWithoutExplicitNoiseIsNotRetried) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest unseeded = SmallRequest();
  unseeded.clear_noise();
  auto response = client->Infer(unseeded);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(response.status().message().find("replica warming up"), std::string::npos);
  EXPECT_NE(response.status().message().find("not retried"), std::string::npos) << response.status().message();
  EXPECT_EQ(service().infer_calls(), 1);
  EXPECT_EQ(client->counters().unretried_unavailable, 1u);

  // With a seed the same failures are retried.
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  EXPECT_EQ(service().infer_calls(), 3);
}

TEST_F(PolicyClientTest, SeedZeroAndInitialNoiseMakeInferRetryable) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 1, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest seed_zero = SmallRequest();
  seed_zero.set_seed(0);
  ASSERT_TRUE(client->Infer(seed_zero).ok());
  EXPECT_EQ(service().infer_calls(), 2);

  seen->store(0);
  seam::v1::InferRequest noise = SmallRequest();
  auto tensor = MakeFloatTensor(std::vector<float>(6 * 8, 0.5f), {6, 8}, "initial_noise");
  ASSERT_TRUE(tensor.ok());
  *noise.mutable_initial_noise() = *tensor;
  ASSERT_TRUE(client->Infer(noise).ok());
  EXPECT_EQ(service().infer_calls(), 4);
}

TEST_F(PolicyClientTest, SeededSessionRetryIsFencedByTheServer) {
  // The lost first attempt committed; the server then refuses the repeat as stale, and
  // that answer is final.
  std::atomic<int> seen{0};
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse*) {
    if (seen.fetch_add(1) == 0) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "Socket closed");
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "session.chunk_id 3 is stale");
  });
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest request = SmallRequest();
  request.mutable_session()->set_session_id("robot-1");
  request.mutable_session()->set_chunk_id(3);
  auto response = client->Infer(request);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(service().infer_calls(), 2);
}

TEST_F(PolicyClientTest, IdempotentInferCarriesTheMetadataProxiesRetryOn) {
  std::mutex mu;
  std::vector<std::string> marks;
  service().set_infer_handler(
      [&](grpc::ServerContext* context, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        const auto& metadata = context->client_metadata();
        const auto it = metadata.find(kIdempotentMetadataKey);
        std::lock_guard<std::mutex> lock(mu);
        marks.push_back(it == metadata.end() ? "-" : std::string(it->second.data(), it->second.size()));
        return service().DefaultInfer(r, out);
      });
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest unseeded = SmallRequest();
  unseeded.clear_noise();
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  ASSERT_TRUE(client->Infer(unseeded).ok());
  std::promise<void> done;
  client->InferAsync(SmallRequest(), [&done](Result<seam::v1::InferResponse>) { done.set_value(); });
  ASSERT_EQ(done.get_future().wait_for(std::chrono::seconds(5)), std::future_status::ready);
  std::lock_guard<std::mutex> lock(mu);
  EXPECT_EQ(marks, (std::vector<std::string>{"1", "-", "1"}));
}

TEST_F(PolicyClientTest, CountersCountCallsAttemptsAndRetries) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());  // 3 attempts
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());  // 1
  ASSERT_TRUE(client->GetMetadata().ok());          // 1
  PolicyClientCounters c = client->counters();
  EXPECT_EQ(c.calls, 3u);
  EXPECT_EQ(c.attempts, 5u);
  EXPECT_EQ(c.retried_calls, 1u);
  EXPECT_EQ(c.unretried_unavailable, 0u);
}

TEST_F(PolicyClientTest, OtherCodesAreNeverRetried) {
  for (grpc::StatusCode code :
       {grpc::StatusCode::INVALID_ARGUMENT, grpc::StatusCode::RESOURCE_EXHAUSTED, grpc::StatusCode::FAILED_PRECONDITION,
        grpc::StatusCode::ABORTED, grpc::StatusCode::NOT_FOUND, grpc::StatusCode::INTERNAL}) {
    auto server = FakePolicyServer::Start();
    auto seen = std::make_shared<std::atomic<int>>(0);
    server->service().set_infer_handler(FailFirst(&server->service(), 100, code, seen));
    auto client = MakeClient(FastOptions({server->address()}));
    auto response = client->Infer(SmallRequest());
    ASSERT_FALSE(response.ok());
    EXPECT_EQ(static_cast<int>(response.status().code()), static_cast<int>(code));
    EXPECT_EQ(response.status().message(), "replica warming up");  // unchanged
    EXPECT_EQ(server->service().infer_calls(), 1) << static_cast<int>(code);
  }
}

TEST_F(PolicyClientTest, RetriesStopAtTheDeadline) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 1000, grpc::StatusCode::UNAVAILABLE, seen));
  PolicyClientOptions options = FastOptions({server_->address()});
  options.retry.max_retries = 50;
  options.retry.initial_backoff = milliseconds(100);
  options.retry.max_backoff = milliseconds(100);
  options.retry.jitter = 0.0;
  auto client = MakeClient(options);
  const auto start = std::chrono::steady_clock::now();
  auto response = client->Infer(SmallRequest(), milliseconds(250));
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kUnavailable);
  EXPECT_LE(service().infer_calls(), 3);
  EXPECT_GE(service().infer_calls(), 2);
  EXPECT_LT(elapsed, milliseconds(800));
}

TEST_F(PolicyClientTest, BackoffWaitsBetweenAttempts) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  PolicyClientOptions options = FastOptions({server_->address()});
  options.retry = RetryOptions();  // 50 ms, x2, +-20 %: at least 40 + 80 ms
  auto client = MakeClient(options);
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  EXPECT_GE(std::chrono::steady_clock::now() - start, milliseconds(120));
}

TEST_F(PolicyClientTest, UnreachableServerIsUnavailableAfterRetries) {
  PolicyClientOptions options = FastOptions({DeadAddress()});
  options.retry.max_retries = 2;
  auto client = MakeClient(options);
  auto metadata = client->GetMetadata(milliseconds(2000));
  ASSERT_FALSE(metadata.ok());
  EXPECT_EQ(metadata.status().code(), StatusCode::kUnavailable);
}

TEST_F(PolicyClientTest, AsyncInferCompletes) {
  auto client = MakeClient(FastOptions({server_->address()}));
  std::promise<Result<seam::v1::InferResponse>> promise;
  client->InferAsync(SmallRequest(),
                     [&promise](Result<seam::v1::InferResponse> result) { promise.set_value(std::move(result)); });
  auto future = promise.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  Result<seam::v1::InferResponse> result = future.get();
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->request_id(), "r1");
  EXPECT_EQ(result->actions().shape_size(), 2);
}

TEST_F(PolicyClientTest, AsyncInferRetriesUnavailable) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  std::promise<Result<seam::v1::InferResponse>> promise;
  client->InferAsync(SmallRequest(),
                     [&promise](Result<seam::v1::InferResponse> result) { promise.set_value(std::move(result)); });
  auto future = promise.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  EXPECT_TRUE(future.get().ok());
  EXPECT_EQ(service().infer_calls(), 3);
}

TEST_F(PolicyClientTest, AsyncInferWithoutExplicitNoiseIsNotRetried) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 2, grpc::StatusCode::UNAVAILABLE, seen));
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest unseeded = SmallRequest();
  unseeded.clear_noise();
  std::promise<Result<seam::v1::InferResponse>> promise;
  client->InferAsync(unseeded,
                     [&promise](Result<seam::v1::InferResponse> result) { promise.set_value(std::move(result)); });
  auto future = promise.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  Result<seam::v1::InferResponse> result = future.get();
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(result.status().message().find("not retried"), std::string::npos);
  EXPECT_EQ(service().infer_calls(), 1);
  EXPECT_EQ(client->counters().unretried_unavailable, 1u);
}

TEST_F(PolicyClientTest, AsyncInferReportsErrorsAndOutlivesTheClient) {
  auto seen = std::make_shared<std::atomic<int>>(0);
  service().set_infer_handler(FailFirst(&service(), 100, grpc::StatusCode::INVALID_ARGUMENT, seen));
  std::promise<Result<seam::v1::InferResponse>> promise;
  {
    auto client = MakeClient(FastOptions({server_->address()}));
    client->InferAsync(SmallRequest(),
                       [&promise](Result<seam::v1::InferResponse> result) { promise.set_value(std::move(result)); });
  }  // the client is gone; the call is not
  auto future = promise.get_future();
  ASSERT_EQ(future.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  Result<seam::v1::InferResponse> result = future.get();
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(service().infer_calls(), 1);
}

TEST_F(PolicyClientTest, SessionsStartAndEnd) {
  auto client = MakeClient(FastOptions({server_->address()}));
  auto drawn = client->StartSession();
  ASSERT_TRUE(drawn.ok());
  EXPECT_EQ(drawn->session_id(), "session-1");
  auto named = client->StartSession("robot-7");
  ASSERT_TRUE(named.ok());
  EXPECT_EQ(named->session_id(), "robot-7");
  EXPECT_TRUE(client->EndSession("robot-7").ok());
  EXPECT_EQ(service().ended_sessions(), std::vector<std::string>{"robot-7"});
}

TEST_F(PolicyClientTest, CheckHealthSeesServingAndNotServing) {
  auto client = MakeClient(FastOptions({server_->address()}));
  auto healthy = client->CheckHealth();
  ASSERT_TRUE(healthy.ok()) << healthy.status().ToString();
  EXPECT_TRUE(*healthy);

  server_->SetServing(false);
  healthy = client->CheckHealth();
  ASSERT_TRUE(healthy.ok()) << healthy.status().ToString();
  EXPECT_FALSE(*healthy);
  const auto targets = client->CheckTargets();
  ASSERT_EQ(targets.size(), 1u);
  EXPECT_EQ(targets[0].state, HealthState::kNotServing);
  EXPECT_EQ(HealthStateName(targets[0].state), "NOT_SERVING");
}

TEST_F(PolicyClientTest, CheckHealthOfUnreachableServerIsAnError) {
  auto client = MakeClient(FastOptions({DeadAddress()}));
  auto healthy = client->CheckHealth(milliseconds(1000));
  ASSERT_FALSE(healthy.ok());
  EXPECT_EQ(healthy.status().code(), StatusCode::kUnavailable);
}

TEST_F(PolicyClientTest, NotServingReplicaGetsNoCalls) {
  server_->SetServing(false);
  PolicyClientOptions options = FastOptions({server_->address()});
  options.retry.max_retries = 0;
  auto client = MakeClient(options);
  auto response = client->Infer(SmallRequest(), milliseconds(2000));
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(service().infer_calls(), 0);

  // Once it reports SERVING, the health watch lets calls through again.
  server_->SetServing(true);
  bool served = false;
  for (int i = 0; i < 100 && !served; ++i) {
    served = client->Infer(SmallRequest(), milliseconds(2000)).ok();
    if (!served) std::this_thread::sleep_for(milliseconds(20));
  }
  EXPECT_TRUE(served);
}

TEST_F(PolicyClientTest, RoundRobinSpreadsCallsOverReplicas) {
  auto second = FakePolicyServer::Start();
  auto client = MakeClient(FastOptions({server_->address(), second->address()}));
  EXPECT_EQ(client->channel_target(), "ipv4:" + server_->address() + "," + second->address());
  // Until both subchannels are connected, round_robin picks among the ready ones only.
  for (int i = 0; i < 200 && (service().metadata_calls() == 0 || second->service().metadata_calls() == 0); ++i) {
    ASSERT_TRUE(client->GetMetadata().ok());
    std::this_thread::sleep_for(milliseconds(5));
  }
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  EXPECT_EQ(service().infer_calls() + second->service().infer_calls(), 20);
  EXPECT_GE(service().infer_calls(), 8);  // strict alternation gives 10 and 10
  EXPECT_GE(second->service().infer_calls(), 8);
}

TEST_F(PolicyClientTest, SeededInferFailsOverToTheOtherReplica) {
  // A replica that loses every call it gets (as one dying mid-call does): seeded requests
  // are sent again, and round_robin hands the retry to the other replica.
  auto failing = FakePolicyServer::Start();
  failing->service().set_infer_handler(
      [](grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse*) {
        return grpc::Status(grpc::StatusCode::UNAVAILABLE, "Socket closed");
      });
  PolicyClientOptions options = FastOptions({server_->address(), failing->address()});
  options.retry.max_retries = 5;
  auto client = MakeClient(options);
  for (int i = 0; i < 200 && (service().metadata_calls() == 0 || failing->service().metadata_calls() == 0); ++i) {
    ASSERT_TRUE(client->GetMetadata().ok());
    std::this_thread::sleep_for(milliseconds(5));
  }
  const PolicyClientCounters before = client->counters();
  for (int i = 0; i < 20; ++i) {
    auto response = client->Infer(SmallRequest());
    ASSERT_TRUE(response.ok()) << response.status().ToString();
    EXPECT_EQ(response->seed(), 7u);
  }
  const PolicyClientCounters after = client->counters();
  EXPECT_EQ(service().infer_calls(), 20);
  EXPECT_GE(failing->service().infer_calls(), 5);  // strict alternation gives 10
  EXPECT_EQ(after.calls - before.calls, 20u);
  // Every failed attempt was on the failing replica, and each was followed by a retry.
  EXPECT_EQ(after.attempts - before.attempts, 20u + static_cast<uint64_t>(failing->service().infer_calls()));
  EXPECT_GE(after.retried_calls - before.retried_calls, 5u);
}

TEST_F(PolicyClientTest, HealthCheckingRoutesAroundANotServingReplica) {
  auto draining = FakePolicyServer::Start();
  draining->SetServing(false);
  auto client = MakeClient(FastOptions({server_->address(), draining->address()}));
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(client->Infer(SmallRequest()).ok());
  EXPECT_EQ(service().infer_calls(), 10);
  EXPECT_EQ(draining->service().infer_calls(), 0);

  auto healthy = client->CheckHealth();
  ASSERT_TRUE(healthy.ok());
  EXPECT_TRUE(*healthy);  // one replica serves
  const auto targets = client->CheckTargets();
  ASSERT_EQ(targets.size(), 2u);
  EXPECT_EQ(targets[0].state, HealthState::kServing);
  EXPECT_EQ(targets[1].state, HealthState::kNotServing);
}

TEST_F(PolicyClientTest, LargeMessagesFitTheDefaultLimit) {
  auto client = MakeClient(FastOptions({server_->address()}));
  seam::v1::InferRequest request = SmallRequest();
  // 5 MiB of pixels: over gRPC's 4 MiB default, under the client's 16 MiB.
  auto pixels = MakeImageTensor(std::vector<uint8_t>(1024 * 1707 * 3, 1), 1024, 1707, "pixels");
  ASSERT_TRUE(pixels.ok());
  auto* image = request.mutable_observation()->add_images();
  image->set_camera("base_0_rgb");
  *image->mutable_pixels() = *pixels;
  EXPECT_TRUE(client->Infer(request).ok());

  PolicyClientOptions small = FastOptions({server_->address()});
  small.max_message_bytes = 1024 * 1024;
  auto limited = MakeClient(small);
  auto refused = limited->Infer(request);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted);
}

TEST(PolicyClientCreateTest, BadOptionsAreInvalidArgument) {
  PolicyClientOptions options;
  EXPECT_EQ(PolicyClient::Create(options).status().code(), StatusCode::kInvalidArgument);
  options.targets = {"127.0.0.1:1"};
  options.default_deadline = milliseconds(0);
  EXPECT_NE(PolicyClient::Create(options).status().message().find("default_deadline"), std::string::npos);
  options.default_deadline = milliseconds(100);
  options.max_message_bytes = 0;
  EXPECT_FALSE(PolicyClient::Create(options).ok());
  options.max_message_bytes = 1024;
  options.retry.jitter = -1;
  EXPECT_FALSE(PolicyClient::Create(options).ok());
}

}  // namespace
}  // namespace seam
