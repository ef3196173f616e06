#include "client/client_lib/chunk_executor.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"
#include "client/client_lib/testing/fake_policy_server.h"

namespace seam {
namespace {

using std::chrono::milliseconds;
using testing::FakeAction;
using testing::FakePolicyServer;

// The fake's geometry: H = 6, 2 real dims, default K = 2.
constexpr int kHorizon = 6;
constexpr int kDims = 2;

class ChunkExecutorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = FakePolicyServer::Start();
    ASSERT_NE(server_, nullptr);
    PolicyClientOptions options;
    options.targets = {server_->address()};
    options.default_deadline = milliseconds(5000);
    auto client = PolicyClient::Create(options);
    ASSERT_TRUE(client.ok()) << client.status().ToString();
    client_ = std::move(client).value();
    auto metadata = client_->GetMetadata();
    ASSERT_TRUE(metadata.ok());
    metadata_ = *metadata;
  }

  std::unique_ptr<ChunkExecutor> MakeExecutor(ChunkExecutorOptions options) {
    auto executor = ChunkExecutor::Create(client_.get(), metadata_, std::move(options));
    EXPECT_TRUE(executor.ok()) << executor.status().ToString();
    return executor.ok() ? std::move(executor).value() : nullptr;
  }

  // Counts calls and labels each observation with the call number.
  ObservationProvider Observer() {
    return [this]() -> Result<seam::v1::Observation> {
      seam::v1::Observation observation;
      observation.set_prompt("obs-" + std::to_string(observations_++));
      return observation;
    };
  }

  testing::FakePolicyService& service() { return server_->service(); }

  std::unique_ptr<FakePolicyServer> server_;
  std::unique_ptr<PolicyClient> client_;
  seam::v1::ModelMetadata metadata_;
  int observations_ = 0;
};

TEST_F(ChunkExecutorTest, StatelessHandsOutKActionsPerChunkInOrder) {
  ChunkExecutorOptions options;
  options.execute_steps = 2;
  options.base_seed = 100;
  options.guidance.set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  options.guidance.set_lambda(0.2);
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();

  // 7 actions: chunks 1, 2, 3 fully (rows 0 and 1), then row 0 of chunk 4.
  for (int step = 0; step < 7; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    const uint64_t chunk = static_cast<uint64_t>(step / 2 + 1);
    const int row = step % 2;
    ASSERT_EQ(action->size(), static_cast<size_t>(kDims));
    EXPECT_FLOAT_EQ((*action)[0], FakeAction(chunk, row, 0)) << step;
    EXPECT_FLOAT_EQ((*action)[1], FakeAction(chunk, row, 1)) << step;
  }
  EXPECT_EQ(executor->steps(), 7);
  EXPECT_EQ(observations_, 4);  // one observation per request

  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 4u);
  EXPECT_FALSE(requests[0].has_previous_tail());  // nothing to join yet
  EXPECT_FALSE(requests[0].has_session());
  for (size_t i = 0; i < requests.size(); ++i) {
    EXPECT_EQ(requests[i].seed(), 100 + i);
    EXPECT_EQ(requests[i].request_id(), "chunk-" + std::to_string(i));
    EXPECT_EQ(requests[i].observation().prompt(), "obs-" + std::to_string(i));
    EXPECT_EQ(requests[i].guidance().method(), seam::v1::GUIDANCE_METHOD_SEAM);
    EXPECT_DOUBLE_EQ(requests[i].guidance().lambda(), 0.2);
  }
  // Request i + 1 carries rows K..H-1 of chunk i + 1 (the fake numbers chunks from 1).
  for (size_t i = 1; i < requests.size(); ++i) {
    ASSERT_TRUE(requests[i].has_previous_tail()) << i;
    auto tail = ReadFloatTensor(requests[i].previous_tail(), "tail", {kHorizon - 2, kDims});
    ASSERT_TRUE(tail.ok()) << tail.status().ToString();
    for (int r = 0; r < kHorizon - 2; ++r) {
      for (int d = 0; d < kDims; ++d) {
        EXPECT_FLOAT_EQ((*tail)[static_cast<size_t>(r * kDims + d)],
                        FakeAction(i, r + 2, d));
      }
    }
  }

  ASSERT_EQ(executor->history().size(), 4u);
  EXPECT_EQ(executor->history()[2].chunk_id, 3u);
  EXPECT_EQ(executor->history()[2].seed, 102u);
  EXPECT_EQ(executor->history()[2].request_step, 4);
  EXPECT_FALSE(executor->history()[2].prefetched);
  EXPECT_EQ(executor->history()[2].timing.total_us(), 1234);
}

TEST_F(ChunkExecutorTest, DefaultKComesFromMetadataAndFullChunkSendsNoTail) {
  auto defaulted = MakeExecutor({});
  EXPECT_EQ(defaulted->execute_steps(), 2);
  EXPECT_EQ(defaulted->horizon(), kHorizon);

  ChunkExecutorOptions options;
  options.execute_steps = kHorizon;  // K = H: nothing is left over
  options.base_seed.reset();         // the server draws
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 2 * kHorizon; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());
  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 2u);
  EXPECT_FALSE(requests[1].has_previous_tail());
  EXPECT_FALSE(requests[1].has_seed());
}

TEST_F(ChunkExecutorTest, SessionModeReportsChunkIdAndExecutedCount) {
  ChunkExecutorOptions options;
  options.mode = ChunkMode::kSession;
  options.execute_steps = 3;
  options.session_id = "robot-1";
  auto executor = MakeExecutor(options);
  EXPECT_EQ(service().start_session_calls(), 1);
  EXPECT_EQ(executor->session_id(), "robot-1");
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 9; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());

  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 3u);
  for (size_t i = 0; i < requests.size(); ++i) {
    ASSERT_TRUE(requests[i].has_session()) << i;
    EXPECT_FALSE(requests[i].has_previous_tail());
    EXPECT_EQ(requests[i].session().session_id(), "robot-1");
    // The first request has no chunk to report; then the previous chunk, K executed.
    EXPECT_EQ(requests[i].session().chunk_id(), i);
    EXPECT_EQ(requests[i].session().executed_actions(), i == 0 ? 0 : 3);
  }
  EXPECT_TRUE(executor->Close().ok());
  EXPECT_EQ(service().ended_sessions(), std::vector<std::string>{"robot-1"});
  EXPECT_TRUE(executor->Close().ok());  // idempotent
  EXPECT_EQ(service().ended_sessions().size(), 1u);
}

TEST_F(ChunkExecutorTest, SessionEndsWhenTheExecutorIsDestroyed) {
  ChunkExecutorOptions options;
  options.mode = ChunkMode::kSession;
  {
    auto executor = MakeExecutor(options);
    EXPECT_EQ(executor->session_id(), "session-1");  // drawn by the server
  }
  EXPECT_EQ(service().ended_sessions(), std::vector<std::string>{"session-1"});
}

TEST_F(ChunkExecutorTest, PrefetchSendsAfterKMinusPActionsWithTheSameTail) {
  ChunkExecutorOptions options;
  options.execute_steps = 3;
  options.prefetch_steps = 1;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  std::vector<std::vector<float>> actions;
  for (int step = 0; step < 9; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    actions.push_back(*action);
    if (step == 1) {
      EXPECT_EQ(observations_, 1);  // K - p = 2 actions not yet handed out
    }
    if (step == 2) {
      // The third action's call started the next request, for the observation then.
      EXPECT_EQ(observations_, 2);
    }
  }
  // Same actions, same order as without prefetch: K rows of chunks 1, 2, 3.
  for (int step = 0; step < 9; ++step) {
    EXPECT_FLOAT_EQ(actions[static_cast<size_t>(step)][0],
                    FakeAction(static_cast<uint64_t>(step / 3 + 1), step % 3, 0));
  }
  const auto requests = service().infer_requests();
  ASSERT_GE(requests.size(), 3u);
  auto tail = ReadFloatTensor(requests[1].previous_tail(), "tail", {kHorizon - 3, kDims});
  ASSERT_TRUE(tail.ok());
  EXPECT_FLOAT_EQ((*tail)[0], FakeAction(1, 3, 0));  // rows K..H-1 of chunk 1
  EXPECT_EQ(requests[1].seed(), 1u);                 // chunk index 1

  ASSERT_GE(executor->history().size(), 3u);
  const ChunkRecord& second = executor->history()[1];
  EXPECT_TRUE(second.prefetched);
  EXPECT_EQ(second.request_step, 2);
  EXPECT_EQ(second.delay_steps, 1);  // at most p: needed one action after it was sent
  EXPECT_GT(second.latency_ms, 0.0);
}

TEST_F(ChunkExecutorTest, PrefetchThatArrivesInTimeRecordsItsDelayInSteps) {
  // The fake holds the prefetched request until the test lets it go.
  std::mutex mutex;
  std::condition_variable changed;
  bool release = false;
  bool answered = false;
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r,
                                  seam::v1::InferResponse* out) {
    if (r.request_id() == "chunk-1") {
      std::unique_lock<std::mutex> lock(mutex);
      changed.wait(lock, [&] { return release; });
    }
    grpc::Status status = service().DefaultInfer(r, out);
    if (r.request_id() == "chunk-1") {
      std::lock_guard<std::mutex> lock(mutex);
      answered = true;
      changed.notify_all();
    }
    return status;
  });
  ChunkExecutorOptions options;
  options.execute_steps = 4;
  options.prefetch_steps = 3;  // sent after 1 action
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  ASSERT_TRUE(executor->NextAction(observe).ok());  // chunk 1, row 0
  ASSERT_TRUE(executor->NextAction(observe).ok());  // sends chunk-1's request; row 1
  ASSERT_TRUE(executor->NextAction(observe).ok());  // still in flight; row 2
  {
    std::unique_lock<std::mutex> lock(mutex);
    release = true;
    changed.notify_all();
    changed.wait(lock, [&] { return answered; });
  }
  std::this_thread::sleep_for(milliseconds(500));   // the reply reaches the client
  ASSERT_TRUE(executor->NextAction(observe).ok());  // sees it ready after 2 actions; row 3
  auto next = executor->NextAction(observe);        // switches without waiting
  ASSERT_TRUE(next.ok());
  EXPECT_FLOAT_EQ((*next)[0], FakeAction(2, 0, 0));
  ASSERT_EQ(executor->history().size(), 2u);
  const ChunkRecord& record = executor->history()[1];
  EXPECT_TRUE(record.prefetched);
  EXPECT_EQ(record.request_step, 1);
  EXPECT_EQ(record.delay_steps, 2);
  EXPECT_EQ(record.blocked_ms, 0.0);
  EXPECT_GT(record.latency_ms, 0.0);
}

TEST_F(ChunkExecutorTest, LatePrefetchBlocksAndRecordsTheDelay) {
  service().set_infer_handler([this](grpc::ServerContext*, const seam::v1::InferRequest& r,
                                     seam::v1::InferResponse* out) {
    if (r.request_id() != "chunk-0") std::this_thread::sleep_for(milliseconds(150));
    return service().DefaultInfer(r, out);
  });
  ChunkExecutorOptions options;
  options.execute_steps = 2;
  options.prefetch_steps = 2;  // request as soon as a chunk starts
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 3; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());
  ASSERT_EQ(executor->history().size(), 2u);
  const ChunkRecord& late = executor->history()[1];
  EXPECT_TRUE(late.prefetched);
  EXPECT_EQ(late.request_step, 0);
  EXPECT_EQ(late.delay_steps, 2);  // needed after 2 actions, still in flight
  EXPECT_GT(late.blocked_ms, 50.0);
  EXPECT_GE(late.latency_ms, 140.0);
}

TEST_F(ChunkExecutorTest, FailedRequestIsReturnedAndRetriedWithTheSameSeedAndTail) {
  std::atomic<int> calls{0};
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r,
                                  seam::v1::InferResponse* out) {
    if (++calls == 2) return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "bad image");
    return service().DefaultInfer(r, out);
  });
  ChunkExecutorOptions options;
  options.execute_steps = 2;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  ASSERT_TRUE(executor->NextAction(observe).ok());
  ASSERT_TRUE(executor->NextAction(observe).ok());
  auto failed = executor->NextAction(observe);
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(failed.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(executor->steps(), 2);
  auto next = executor->NextAction(observe);
  ASSERT_TRUE(next.ok());
  EXPECT_FLOAT_EQ((*next)[0], FakeAction(2, 0, 0));
  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 3u);
  EXPECT_EQ(requests[1].seed(), requests[2].seed());
  EXPECT_EQ(requests[1].previous_tail().data(), requests[2].previous_tail().data());
}

TEST_F(ChunkExecutorTest, ObservationErrorsAreReturned) {
  auto executor = MakeExecutor({});
  auto action = executor->NextAction(
      []() -> Result<seam::v1::Observation> { return InvalidArgumentError("camera offline"); });
  ASSERT_FALSE(action.ok());
  EXPECT_EQ(action.status().message(), "camera offline");
  EXPECT_EQ(service().infer_calls(), 0);
}

TEST_F(ChunkExecutorTest, MalformedChunkIsInternalNamingTheField) {
  service().set_infer_handler([](grpc::ServerContext*, const seam::v1::InferRequest&,
                                 seam::v1::InferResponse* out) {
    auto wrong = MakeFloatTensor(std::vector<float>(5 * 2, 0.0f), {5, 2}, "actions");
    *out->mutable_actions() = *wrong;
    out->set_chunk_id(1);
    return grpc::Status::OK;
  });
  auto executor = MakeExecutor({});
  auto action = executor->NextAction(Observer());
  ASSERT_FALSE(action.ok());
  EXPECT_EQ(action.status().code(), StatusCode::kInternal);
  EXPECT_NE(action.status().message().find("InferResponse.actions"), std::string::npos);
}

TEST_F(ChunkExecutorTest, BadOptionsAreRefused) {
  ChunkExecutorOptions options;
  options.execute_steps = kHorizon + 1;
  auto too_many = ChunkExecutor::Create(client_.get(), metadata_, options);
  ASSERT_FALSE(too_many.ok());
  EXPECT_NE(too_many.status().message().find("execute_steps"), std::string::npos);

  options.execute_steps = 2;
  options.prefetch_steps = 3;
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, options).ok());

  seam::v1::ModelMetadata empty;
  EXPECT_NE(ChunkExecutor::Create(client_.get(), empty, {}).status().message().find("horizon"),
            std::string::npos);
}

}  // namespace
}  // namespace seam
