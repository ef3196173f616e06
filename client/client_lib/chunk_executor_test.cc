#include "client/client_lib/chunk_executor.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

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

TEST_F(ChunkExecutorTest, EveryRequestNamesTheModelAndEachRecordWhoAnswered) {
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
    grpc::Status status = service().DefaultInfer(r, out);
    out->set_model_name(r.model_name());
    out->set_model_version(r.model_version() + 1);  // a different one, so the test sees the reply's
    return status;
  });
  ChunkExecutorOptions options;
  options.model.model_name = "bifurcation";
  options.model.model_version = 12;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 4; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());
  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 2u);
  for (const auto& request : requests) {
    EXPECT_EQ(request.model_name(), "bifurcation");
    EXPECT_EQ(request.model_version(), 12);
    EXPECT_EQ(request.version_label(), "");
  }
  ASSERT_EQ(executor->history().size(), 2u);
  EXPECT_EQ(executor->history()[1].model_name, "bifurcation");
  EXPECT_EQ(executor->history()[1].model_version, 13);

  ChunkExecutorOptions both;
  both.model.model_version = 12;
  both.model.version_label = "stable";
  auto refused = ChunkExecutor::Create(client_.get(), metadata_, both);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("ChunkExecutorOptions.model"), std::string::npos);
}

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
    EXPECT_FALSE(requests[i].has_inference_delay());  // synchronous: d = 0, not sent
  }
  // Request i + 1 carries rows K..H-1 of chunk i + 1 (the fake numbers chunks from 1).
  for (size_t i = 1; i < requests.size(); ++i) {
    ASSERT_TRUE(requests[i].has_previous_tail()) << i;
    auto tail = ReadFloatTensor(requests[i].previous_tail(), "tail", {kHorizon - 2, kDims});
    ASSERT_TRUE(tail.ok()) << tail.status().ToString();
    for (int r = 0; r < kHorizon - 2; ++r) {
      for (int d = 0; d < kDims; ++d) {
        EXPECT_FLOAT_EQ((*tail)[static_cast<size_t>(r * kDims + d)], FakeAction(i, r + 2, d));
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
    EXPECT_FALSE(requests[i].has_inference_delay());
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

// Decodes a fake action (dim 0) back into the chunk id and row it came from.
struct Source {
  uint64_t chunk = 0;
  int row = 0;
};
Source SourceOf(float value) {
  const int whole = static_cast<int>(std::lround(value));
  return Source{static_cast<uint64_t>(whole / 100), whole % 100};
}

const ChunkRecord* RecordOf(const ChunkExecutor& executor, uint64_t chunk_id) {
  for (const ChunkRecord& record : executor.history()) {
    if (record.chunk_id == chunk_id) return &record;
  }
  return nullptr;
}

TEST_F(ChunkExecutorTest, AsyncFollowsTheDocumentedTimeline) {
  // The header's timeline: K = 4, d = 2 (H = 6).
  ChunkExecutorOptions options;
  options.execute_steps = 4;
  options.prefetch_steps = 2;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  const std::vector<std::pair<uint64_t, int>> expected = {{1, 0}, {1, 1}, {1, 2}, {1, 3},  // chunk 1: rows [0, K)
                                                          {2, 2}, {2, 3}, {2, 4}, {2, 5},  // then rows [d, d + K)
                                                          {3, 2}, {3, 3}, {3, 4}, {3, 5}, {4, 2}};
  for (size_t step = 0; step < expected.size(); ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    EXPECT_FLOAT_EQ((*action)[0], FakeAction(expected[step].first, expected[step].second, 0)) << "step " << step;
    EXPECT_FLOAT_EQ((*action)[1], FakeAction(expected[step].first, expected[step].second, 1)) << "step " << step;
    // The request for chunk 2 goes out with the observation of step 2, before its action.
    if (step == 1) {
      EXPECT_EQ(observations_, 1);
    }
    if (step == 2) {
      EXPECT_EQ(observations_, 2);
    }
  }

  const auto requests = service().infer_requests();
  ASSERT_GE(requests.size(), 4u);
  EXPECT_FALSE(requests[0].has_previous_tail());
  EXPECT_FALSE(requests[0].has_inference_delay());
  // Request 1 at step 2: chunk 1 rows 2..5. Requests 2 and 3: rows K..H−1 = 4..5.
  const std::vector<int> first_tail_row = {0, 2, 4, 4};
  for (size_t i = 1; i < 4; ++i) {
    EXPECT_EQ(requests[i].inference_delay(), 2) << i;
    EXPECT_EQ(requests[i].observation().prompt(), "obs-" + std::to_string(i));
    EXPECT_EQ(requests[i].seed(), i);
    const int from = first_tail_row[i];
    auto tail = ReadFloatTensor(requests[i].previous_tail(), "tail", {kHorizon - from, kDims});
    ASSERT_TRUE(tail.ok()) << i << ": " << tail.status().ToString();
    for (int r = 0; r < kHorizon - from; ++r) {
      for (int d = 0; d < kDims; ++d) {
        EXPECT_FLOAT_EQ((*tail)[static_cast<size_t>(r * kDims + d)], FakeAction(i, from + r, d));
      }
    }
  }
  ASSERT_EQ(executor->history().size(), 4u);
  const std::vector<int64_t> request_steps = {0, 2, 6, 10};
  for (size_t i = 0; i < 4; ++i) {
    const ChunkRecord& record = executor->history()[i];
    EXPECT_EQ(record.request_step, request_steps[i]) << i;
    EXPECT_EQ(record.prefetched, i > 0) << i;
    EXPECT_EQ(record.inference_delay, i > 0 ? 2 : 0) << i;
    EXPECT_EQ(record.guidance.inference_delay(), record.inference_delay) << i;  // the echo
    if (i > 0) {
      EXPECT_GE(record.delay_steps, 1) << i;
      EXPECT_LE(record.delay_steps, 2) << i;
    }
  }
}

// Every (K, d) with K + d <= H: the invariants the schedule promises.
class ChunkExecutorAsyncTest : public ChunkExecutorTest, public ::testing::WithParamInterface<std::pair<int, int>> {};

TEST_P(ChunkExecutorAsyncTest, JoinsWhereBothTimeFramesAgreeWithPeriodK) {
  const auto [k, d] = GetParam();
  ChunkExecutorOptions options;
  options.execute_steps = k;
  options.prefetch_steps = d;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  const int steps = 5 * k + 1;
  std::vector<Source> executed;
  for (int step = 0; step < steps; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    executed.push_back(SourceOf((*action)[0]));
  }
  for (int step = 0; step < steps; ++step) {
    const Source& source = executed[static_cast<size_t>(step)];
    const ChunkRecord* record = RecordOf(*executor, source.chunk);
    ASSERT_NE(record, nullptr) << step;
    // Row j of a chunk belongs to its observation's step plus j.
    EXPECT_EQ(record->request_step + source.row, step) << "step " << step;
    // Chunks change exactly at multiples of K: the period stays K.
    EXPECT_EQ(source.chunk, static_cast<uint64_t>(step / k + 1)) << "step " << step;
    // The first chunk runs from row 0, every later one from row d = the d it was sent.
    const int first_row = source.chunk == 1 ? 0 : d;
    EXPECT_EQ(source.row, first_row + step % k) << "step " << step;
    EXPECT_EQ(record->inference_delay, source.chunk == 1 ? 0 : d);
  }
  const auto requests = service().infer_requests();
  for (size_t i = 1; i < executor->history().size(); ++i) {
    const ChunkRecord& previous = executor->history()[i - 1];
    const ChunkRecord& record = executor->history()[i];
    EXPECT_TRUE(record.prefetched);
    EXPECT_EQ(requests[i].inference_delay(), d);
    // The tail starts at the previous chunk's row for the new observation's step.
    const int from = static_cast<int>(record.request_step - previous.request_step);
    EXPECT_EQ(from, (i == 1 ? k : d + k) - d);
    auto tail = ReadFloatTensor(requests[i].previous_tail(), "tail", {kHorizon - from, kDims});
    ASSERT_TRUE(tail.ok()) << tail.status().ToString();
    EXPECT_FLOAT_EQ((*tail)[0], FakeAction(previous.chunk_id, from, 0));
  }
}

INSTANTIATE_TEST_SUITE_P(KAndDelay, ChunkExecutorAsyncTest,
                         ::testing::Values(std::make_pair(2, 1), std::make_pair(3, 1), std::make_pair(3, 2),
                                           std::make_pair(4, 1), std::make_pair(4, 2), std::make_pair(5, 1)));

TEST_F(ChunkExecutorTest, AsyncEarlyResponseStillRunsDRowsOfTheCurrentChunk) {
  std::mutex mutex;
  std::condition_variable changed;
  bool answered = false;
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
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
  options.prefetch_steps = 2;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 3; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());
  {
    std::unique_lock<std::mutex> lock(mutex);
    ASSERT_TRUE(changed.wait_for(lock, std::chrono::seconds(5), [&] { return answered; }));
  }
  std::this_thread::sleep_for(milliseconds(500));  // the reply reaches the client
  auto still_old = executor->NextAction(observe);  // step 3: chunk 1 keeps running
  ASSERT_TRUE(still_old.ok());
  EXPECT_FLOAT_EQ((*still_old)[0], FakeAction(1, 3, 0));
  auto switched = executor->NextAction(observe);  // step 4: chunk 2 from row d
  ASSERT_TRUE(switched.ok());
  EXPECT_FLOAT_EQ((*switched)[0], FakeAction(2, 2, 0));
  ASSERT_EQ(executor->history().size(), 2u);
  const ChunkRecord& record = executor->history()[1];
  EXPECT_EQ(record.inference_delay, 2);
  EXPECT_EQ(record.delay_steps, 1);  // seen complete one action after it was sent
  EXPECT_EQ(record.blocked_ms, 0.0);
  EXPECT_GT(record.latency_ms, 0.0);
}

TEST_F(ChunkExecutorTest, AsyncLateResponseBlocksAtTheSwitchAndIsRecorded) {
  service().set_infer_handler(
      [this](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        if (r.request_id() != "chunk-0") std::this_thread::sleep_for(milliseconds(200));
        return service().DefaultInfer(r, out);
      });
  ChunkExecutorOptions options;
  options.execute_steps = 2;
  options.prefetch_steps = 1;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  ASSERT_TRUE(executor->NextAction(observe).ok());  // chunk 1 row 0
  ASSERT_TRUE(executor->NextAction(observe).ok());  // sends request 1; chunk 1 row 1
  const auto before = std::chrono::steady_clock::now();
  auto switched = executor->NextAction(observe);  // must wait for chunk 2
  const double waited_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - before).count();
  ASSERT_TRUE(switched.ok());
  EXPECT_FLOAT_EQ((*switched)[0], FakeAction(2, 1, 0));  // still row d: d is exact
  EXPECT_GT(waited_ms, 100.0);
  ASSERT_EQ(executor->history().size(), 2u);
  const ChunkRecord& late = executor->history()[1];
  EXPECT_TRUE(late.prefetched);
  EXPECT_EQ(late.request_step, 1);
  EXPECT_EQ(late.inference_delay, 1);
  EXPECT_EQ(late.delay_steps, 1);  // the whole of d, and then some
  EXPECT_GT(late.blocked_ms, 100.0);
  EXPECT_LE(late.blocked_ms, waited_ms);
  EXPECT_GE(late.latency_ms, 190.0);
}

TEST_F(ChunkExecutorTest, AsyncSessionModeReportsTheObservationRowAndDelay) {
  ChunkExecutorOptions options;
  options.mode = ChunkMode::kSession;
  options.execute_steps = 4;
  options.prefetch_steps = 2;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 11; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    if (step == 4) {
      EXPECT_FLOAT_EQ((*action)[0], FakeAction(2, 2, 0));
    }
  }
  const auto requests = service().infer_requests();
  ASSERT_GE(requests.size(), 3u);
  EXPECT_EQ(requests[0].session().chunk_id(), 0u);
  EXPECT_EQ(requests[0].session().executed_actions(), 0);
  EXPECT_FALSE(requests[0].has_inference_delay());
  // The server's tail is rows executed_actions..H−1: the new observation's step.
  EXPECT_EQ(requests[1].session().chunk_id(), 1u);
  EXPECT_EQ(requests[1].session().executed_actions(), 2);
  EXPECT_EQ(requests[1].inference_delay(), 2);
  EXPECT_EQ(requests[2].session().chunk_id(), 2u);
  EXPECT_EQ(requests[2].session().executed_actions(), 4);
  EXPECT_EQ(requests[2].inference_delay(), 2);
  for (const auto& request : requests) EXPECT_FALSE(request.has_previous_tail());
}

TEST_F(ChunkExecutorTest, AsyncFailureIsReturnedThenFallsBackToASynchronousRequest) {
  std::atomic<int> calls{0};
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
    if (++calls == 2) return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "queue full");
    return service().DefaultInfer(r, out);
  });
  ChunkExecutorOptions options;
  options.execute_steps = 3;
  options.prefetch_steps = 2;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  for (int step = 0; step < 3; ++step) ASSERT_TRUE(executor->NextAction(observe).ok());
  auto failed = executor->NextAction(observe);  // the switch finds the async request failed
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(executor->steps(), 3);
  auto fallback = executor->NextAction(observe);  // synchronous, from row 0
  ASSERT_TRUE(fallback.ok()) << fallback.status().ToString();
  EXPECT_FLOAT_EQ((*fallback)[0], FakeAction(2, 0, 0));
  const auto requests = service().infer_requests();
  ASSERT_GE(requests.size(), 3u);
  EXPECT_EQ(requests[1].inference_delay(), 2);
  EXPECT_FALSE(requests[2].has_inference_delay());
  EXPECT_EQ(requests[2].seed(), requests[1].seed());
  auto tail = ReadFloatTensor(requests[2].previous_tail(), "tail", {kHorizon - 3, kDims});
  ASSERT_TRUE(tail.ok()) << tail.status().ToString();
  EXPECT_FLOAT_EQ((*tail)[0], FakeAction(1, 3, 0));  // the row after the last one run
  // The schedule resumes: chunk 2 sends at its row K − d = 1 and chunk 3 runs from d.
  for (int step = 4; step < 7; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    if (step == 6) {
      EXPECT_FLOAT_EQ((*action)[0], FakeAction(3, 2, 0));
    }
  }
  ASSERT_EQ(executor->history().size(), 3u);
  EXPECT_FALSE(executor->history()[1].prefetched);
  EXPECT_EQ(executor->history()[1].inference_delay, 0);
  EXPECT_EQ(executor->history()[2].request_step, 4);
  EXPECT_EQ(executor->history()[2].inference_delay, 2);
}

// Answers request q (0, 1, ...) with chunk id q + 1 and actions value(q, row, dim).
void ServeChunks(testing::FakePolicyService& service, std::function<float(int query, int row, int dim)> value) {
  auto queries = std::make_shared<std::atomic<int>>(0);
  service.set_infer_handler(
      [queries, value](grpc::ServerContext*, const seam::v1::InferRequest& request, seam::v1::InferResponse* out) {
        const int query = (*queries)++;
        std::vector<float> actions;
        for (int h = 0; h < kHorizon; ++h) {
          for (int d = 0; d < kDims; ++d) actions.push_back(value(query, h, d));
        }
        *out->mutable_actions() = *MakeFloatTensor(actions, {kHorizon, kDims}, "actions");
        out->set_chunk_id(static_cast<uint64_t>(query + 1));
        out->set_seed(request.seed());
        return grpc::Status::OK;
      });
}

TEST_F(ChunkExecutorTest, TemporalEnsembleWeightsTheOldestMostAndAveragesZeros) {
  // k = ln 2: the three predictions for step 2 weigh 1, 1/2, 1/4 (oldest first).
  ServeChunks(service(), [](int query, int row, int dim) {
    if (dim == 0 && query == 0 && row == 2) return 7.0f;
    if (dim == 0 && query == 1 && row == 1) return 0.0f;  // a real prediction, not "missing"
    if (dim == 0 && query == 2 && row == 0) return 4.0f;
    return 10.0f * static_cast<float>(query) + static_cast<float>(row) + 0.5f * static_cast<float>(dim);
  });
  ChunkExecutorOptions options;
  options.execution = ExecutionMode::kTemporalEnsemble;
  options.ensemble_k = std::log(2.0);
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  std::vector<std::vector<float>> actions;
  for (int step = 0; step < 3; ++step) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    actions.push_back(*action);
  }
  EXPECT_FLOAT_EQ(actions[0][0], 0.0f);  // one prediction: query 0 row 0
  EXPECT_FLOAT_EQ(actions[0][1], 0.5f);
  // Step 1: (1·1 + 1/2·10) / 1.5.
  EXPECT_NEAR(actions[1][0], 4.0f, 1e-5f);
  // Step 2: (1·7 + 1/2·0 + 1/4·4) / 1.75 = 32/7. Skipping the 0 would give 6.4; the
  // newest-first order 3.2857.
  EXPECT_NEAR(actions[2][0], 32.0f / 7.0f, 1e-5f);
  // dim 1: (2.5 + 1/2·11.5 + 1/4·20.5) / 1.75.
  EXPECT_NEAR(actions[2][1], (2.5f + 0.5f * 11.5f + 0.25f * 20.5f) / 1.75f, 1e-5f);
}

TEST_F(ChunkExecutorTest, TemporalEnsembleAveragesEveryCoveringChunkWithBoundedMemory) {
  ChunkExecutorOptions options;
  options.execution = ExecutionMode::kTemporalEnsemble;
  options.base_seed = 100;
  options.guidance.set_method(seam::v1::GUIDANCE_METHOD_NONE);
  auto executor = MakeExecutor(options);
  EXPECT_DOUBLE_EQ(options.ensemble_k, 0.01);
  const ObservationProvider observe = Observer();
  const int steps = 3 * kHorizon;
  for (int t = 0; t < steps; ++t) {
    auto action = executor->NextAction(observe);
    ASSERT_TRUE(action.ok()) << action.status().ToString();
    // The fake's chunk q + 1 answers the query of step q; it covers steps q..q+H−1.
    const int oldest = std::max(0, t - kHorizon + 1);
    for (int d = 0; d < kDims; ++d) {
      double sum = 0.0;
      double total = 0.0;
      for (int q = oldest; q <= t; ++q) {
        const double w = std::exp(-0.01 * (q - oldest));
        sum += w * static_cast<double>(FakeAction(static_cast<uint64_t>(q + 1), t - q, d));
        total += w;
      }
      EXPECT_NEAR((*action)[static_cast<size_t>(d)], sum / total, 1e-3) << t << "," << d;
    }
    // Only predictions that still cover a future step are kept.
    EXPECT_EQ(executor->ensemble_size(), static_cast<size_t>(std::min(t + 1, kHorizon - 1)));
  }
  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), static_cast<size_t>(steps));  // one query per step
  for (size_t q = 0; q < requests.size(); ++q) {
    EXPECT_FALSE(requests[q].has_previous_tail());
    EXPECT_FALSE(requests[q].has_session());
    EXPECT_FALSE(requests[q].has_inference_delay());
    EXPECT_EQ(requests[q].seed(), 100 + q);
    EXPECT_EQ(requests[q].guidance().method(), seam::v1::GUIDANCE_METHOD_NONE);
    EXPECT_EQ(requests[q].observation().prompt(), "obs-" + std::to_string(q));
  }
  ASSERT_EQ(executor->history().size(), static_cast<size_t>(steps));
  EXPECT_EQ(executor->history()[7].request_step, 7);
  EXPECT_EQ(executor->history()[7].chunk_id, 8u);
  EXPECT_EQ(executor->history()[7].seed, 107u);
}

TEST_F(ChunkExecutorTest, TemporalEnsembleRetriesAFailedQueryWithTheSameSeed) {
  std::atomic<int> calls{0};
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
    if (++calls == 3) return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "slow");
    return service().DefaultInfer(r, out);
  });
  ChunkExecutorOptions options;
  options.execution = ExecutionMode::kTemporalEnsemble;
  auto executor = MakeExecutor(options);
  const ObservationProvider observe = Observer();
  ASSERT_TRUE(executor->NextAction(observe).ok());
  ASSERT_TRUE(executor->NextAction(observe).ok());
  EXPECT_FALSE(executor->NextAction(observe).ok());
  EXPECT_EQ(executor->steps(), 2);
  EXPECT_EQ(executor->ensemble_size(), 2u);
  ASSERT_TRUE(executor->NextAction(observe).ok());
  const auto requests = service().infer_requests();
  ASSERT_EQ(requests.size(), 4u);
  EXPECT_EQ(requests[2].seed(), requests[3].seed());
  EXPECT_EQ(executor->history().size(), 3u);
}

TEST_F(ChunkExecutorTest, FailedRequestIsReturnedAndRetriedWithTheSameSeedAndTail) {
  std::atomic<int> calls{0};
  service().set_infer_handler([&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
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
  auto action =
      executor->NextAction([]() -> Result<seam::v1::Observation> { return InvalidArgumentError("camera offline"); });
  ASSERT_FALSE(action.ok());
  EXPECT_EQ(action.status().message(), "camera offline");
  EXPECT_EQ(service().infer_calls(), 0);
}

TEST_F(ChunkExecutorTest, MalformedChunkIsInternalNamingTheField) {
  service().set_infer_handler([](grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse* out) {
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
  options.prefetch_steps = 2;  // d = K: the request would share the chunk's observation
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, options).ok());
  options.prefetch_steps = -1;
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, options).ok());
  options.execute_steps = 4;
  options.prefetch_steps = 3;  // K + d = 7 > H: rows [d, d + K) do not exist
  auto past_horizon = ChunkExecutor::Create(client_.get(), metadata_, options);
  ASSERT_FALSE(past_horizon.ok());
  EXPECT_NE(past_horizon.status().message().find("prefetch_steps"), std::string::npos);
  options.prefetch_steps = 2;  // K + d = H is fine
  EXPECT_TRUE(ChunkExecutor::Create(client_.get(), metadata_, options).ok());

  ChunkExecutorOptions ensemble;
  ensemble.execution = ExecutionMode::kTemporalEnsemble;
  ensemble.ensemble_k = -0.01;
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, ensemble).ok());
  ensemble.ensemble_k = std::nan("");
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, ensemble).ok());
  ensemble.ensemble_k = 0.01;
  ensemble.prefetch_steps = 1;
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, ensemble).ok());
  ensemble.prefetch_steps = 0;
  ensemble.mode = ChunkMode::kSession;
  EXPECT_FALSE(ChunkExecutor::Create(client_.get(), metadata_, ensemble).ok());
  EXPECT_EQ(service().start_session_calls(), 0);
  ensemble.mode = ChunkMode::kStateless;
  EXPECT_TRUE(ChunkExecutor::Create(client_.get(), metadata_, ensemble).ok());

  seam::v1::ModelMetadata empty;
  EXPECT_NE(ChunkExecutor::Create(client_.get(), empty, {}).status().message().find("horizon"), std::string::npos);
}

}  // namespace
}  // namespace seam
