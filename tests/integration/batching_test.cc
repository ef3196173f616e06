// Dynamic batching end to end on the tiny bundle: a row's result is the same whether it
// ran alone or in a batch with other methods, tails, seeds and step counts; one row's
// failure stays that row's; and the server really groups concurrent calls.
#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/engine/torch_policy_engine.h"
#include "server/runtime/model_bundle.h"
#include "server/service/request_validator.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/proto_tensors.h"

namespace seam {
namespace {

using testing::SetTensor;

using seam::v1::InferRequest;
using seam::v1::InferResponse;
using testing::TestDataPath;

constexpr int kHorizon = 50, kRealDims = 7, kTailRows = 40;
// Batched BLAS kernels may round differently from batch-1 ones; the rows must agree to
// float precision, far below the effect of any method (SEAM moves rows by ~1e-2).
constexpr float kTolerance = 1e-5f;

// Observations differ per row (pixels, state, prompt), so a batch that mixed rows up
// would show.
InferRequest RowRequest(int row, seam::v1::GuidanceMethod method) {
  InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt(row % 2 ? "pick up the red block" : "open the drawer");
  std::vector<float> state(8);
  for (size_t i = 0; i < state.size(); ++i) state[i] = 0.1f * static_cast<float>(row) - 0.05f * static_cast<float>(i);
  SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT32, {8}, state.data(), state.size() * 4);
  std::vector<uint8_t> pixels(56 * 56 * 3);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>((i * (7 + row)) % 251);
  auto* image = obs->add_images();
  image->set_camera("base_0_rgb");
  SetTensor(image->mutable_pixels(), seam::v1::DATA_TYPE_UINT8, {56, 56, 3}, pixels.data(), pixels.size());
  r.set_seed(1000 + static_cast<uint64_t>(row));
  r.mutable_guidance()->set_method(method);
  if (method != seam::v1::GUIDANCE_METHOD_NONE) {
    std::vector<float> tail(static_cast<size_t>(kTailRows * kRealDims));
    for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.5f * std::sin(0.03f * static_cast<float>(i + row));
    SetTensor(r.mutable_previous_tail(), seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, tail.data(),
              tail.size() * 4);
  }
  return r;
}

float MaxAbsDiff(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float worst = 0.0f;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) worst = std::max(worst, std::fabs(a[i] - b[i]));
  return worst;
}

class EngineBatchingTest : public ::testing::Test {
 protected:
  // Three engines: the CPU default (one prefix pass per row, the loop batched), one that
  // encodes the whole batch in one prefix pass, and that one with the device loop (VLS as
  // tensor ops), which together are the CUDA defaults, here on the CPU.
  static void SetUpTestSuite() {
    for (int variant = 0; variant < 3; ++variant) {
      auto bundle = ModelBundle::Load(TestDataPath("tiny"));
      ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
      EngineOptions options;
      options.max_prefix_rows = variant == 0 ? 0 : 64;
      options.device_loop = variant == 2 ? EngineOptions::DeviceLoop::kOn : EngineOptions::DeviceLoop::kOff;
      auto engine = TorchPolicyEngine::Create(std::move(bundle).value(), options);
      ASSERT_TRUE(engine.ok()) << engine.status().ToString();
      engines_.push_back(std::move(engine).value().release());
    }
    engine_ = engines_.front();
  }
  static void TearDownTestSuite() {
    for (PolicyEngine* e : engines_) delete e;
    engines_.clear();
    engine_ = nullptr;
  }

  // A validated request with its prior (the tail, normalized: the tiny bundle's stats are
  // the identity).
  struct Row {
    InferRequest proto;
    InferenceRequest request;
    std::optional<TailPrior> prior;
  };
  static std::unique_ptr<Row> MakeRow(InferRequest proto) {
    auto row = std::make_unique<Row>();
    row->proto = std::move(proto);
    auto validated = ValidateInferRequest(row->proto, engine_->manifest(), ServiceDefaults{});
    EXPECT_TRUE(validated.ok()) << validated.status().ToString();
    if (!validated.ok()) return row;
    row->request = std::move(validated).value();
    if (!row->request.tail.empty()) row->prior = TailPrior{row->request.tail, row->request.tail_rows};
    return row;
  }
  static EngineRow Engine(
      const Row& row, std::function<Status()> keep_going = [] { return Status::Ok(); }) {
    return EngineRow{&row.request, &row.prior, std::move(keep_going)};
  }

  static PolicyEngine* engine_;  // validates requests (both engines share the manifest)
  static std::vector<PolicyEngine*> engines_;
};
PolicyEngine* EngineBatchingTest::engine_ = nullptr;
std::vector<PolicyEngine*> EngineBatchingTest::engines_;

TEST_F(EngineBatchingTest, EachRowMatchesItsSoloRunInAMixedBatch) {
  std::vector<std::unique_ptr<Row>> rows;
  rows.push_back(MakeRow(RowRequest(0, seam::v1::GUIDANCE_METHOD_NONE)));
  rows.push_back(MakeRow(RowRequest(1, seam::v1::GUIDANCE_METHOD_SEAM)));
  rows.push_back(MakeRow(RowRequest(2, seam::v1::GUIDANCE_METHOD_RTC)));
  rows.push_back(MakeRow(RowRequest(3, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN)));
  InferRequest bid = RowRequest(4, seam::v1::GUIDANCE_METHOD_BID);
  bid.mutable_guidance()->set_num_candidates(4);
  rows.push_back(MakeRow(bid));
  InferRequest fewer_steps = RowRequest(5, seam::v1::GUIDANCE_METHOD_SEAM);
  fewer_steps.set_num_steps(4);  // its own loop, sharing the prefix pass
  rows.push_back(MakeRow(fewer_steps));
  InferRequest same_seed = RowRequest(6, seam::v1::GUIDANCE_METHOD_SEAM);
  same_seed.set_seed(1001);  // row 1's seed on another observation: rows must not mix
  rows.push_back(MakeRow(same_seed));

  for (size_t e = 0; e < engines_.size(); ++e) {
    PolicyEngine* engine = engines_[e];
    SCOPED_TRACE(e == 0 ? "a prefix pass per row" : e == 1 ? "one prefix pass for the batch" : "the device loop");
    std::vector<EngineResult> solo;
    for (const auto& row : rows) {
      auto r = engine->Run(row->request, row->prior, [] { return Status::Ok(); });
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      EXPECT_EQ(r->timings.batch_size, 1);
      solo.push_back(std::move(r).value());
    }
    std::vector<EngineRow> batch;
    for (const auto& row : rows) batch.push_back(Engine(*row));
    std::vector<Result<EngineResult>> batched = engine->RunBatch(batch);
    ASSERT_EQ(batched.size(), rows.size());
    for (size_t i = 0; i < rows.size(); ++i) {
      SCOPED_TRACE("row " + std::to_string(i));
      ASSERT_TRUE(batched[i].ok()) << batched[i].status().ToString();
      const EngineResult& b = *batched[i];
      EXPECT_EQ(b.timings.batch_size, static_cast<int>(rows.size()));
      EXPECT_EQ(b.seed, solo[i].seed);
      EXPECT_EQ(b.num_steps, solo[i].num_steps);
      EXPECT_EQ(b.guidance.applied, solo[i].guidance.applied);
      EXPECT_EQ(b.guidance.chosen_candidate, solo[i].guidance.chosen_candidate);
      ASSERT_EQ(b.actions.size(), static_cast<size_t>(kHorizon * kRealDims));
      EXPECT_LE(MaxAbsDiff(b.actions, solo[i].actions), kTolerance);
      EXPECT_LE(MaxAbsDiff(b.normalized, solo[i].normalized), kTolerance);
    }
  }
  // The rows really differ, so agreement above is not agreement of identical rows.
  auto solo1 = engine_->Run(rows[1]->request, rows[1]->prior, [] { return Status::Ok(); });
  auto solo6 = engine_->Run(rows[6]->request, rows[6]->prior, [] { return Status::Ok(); });
  auto solo0 = engine_->Run(rows[0]->request, rows[0]->prior, [] { return Status::Ok(); });
  ASSERT_TRUE(solo0.ok() && solo1.ok() && solo6.ok());
  EXPECT_GT(MaxAbsDiff(solo1->actions, solo6->actions), 1e-3f);
  EXPECT_GT(MaxAbsDiff(solo0->actions, solo1->actions), 1e-3f);
}

// The device loop (CUDA's default) gives what EulerSampler gives, row for row, on a batch
// that mixes the rows it runs (baseline, SEAM at two N) with one it leaves to EulerSampler
// (RTC); and its SEAM rows really are guided.
TEST_F(EngineBatchingTest, DeviceLoopRowsMatchEulerSamplerRows) {
  std::vector<std::unique_ptr<Row>> rows;
  rows.push_back(MakeRow(RowRequest(0, seam::v1::GUIDANCE_METHOD_NONE)));
  rows.push_back(MakeRow(RowRequest(1, seam::v1::GUIDANCE_METHOD_SEAM)));
  InferRequest fewer_steps = RowRequest(2, seam::v1::GUIDANCE_METHOD_SEAM);
  fewer_steps.set_num_steps(4);
  rows.push_back(MakeRow(fewer_steps));
  rows.push_back(MakeRow(RowRequest(3, seam::v1::GUIDANCE_METHOD_RTC)));
  std::vector<EngineRow> batch;
  for (const auto& row : rows) batch.push_back(Engine(*row));
  std::vector<Result<EngineResult>> euler = engines_[1]->RunBatch(batch);
  std::vector<Result<EngineResult>> device = engines_[2]->RunBatch(batch);
  for (size_t i = 0; i < rows.size(); ++i) {
    SCOPED_TRACE("row " + std::to_string(i));
    ASSERT_TRUE(euler[i].ok() && device[i].ok()) << device[i].status().ToString();
    EXPECT_LE(MaxAbsDiff(device[i]->actions, euler[i]->actions), kTolerance);
  }
  InferRequest unguided = RowRequest(1, seam::v1::GUIDANCE_METHOD_NONE);
  auto plain_row = MakeRow(unguided);
  auto plain = engines_[2]->Run(plain_row->request, plain_row->prior, [] { return Status::Ok(); });
  ASSERT_TRUE(plain.ok());
  EXPECT_GT(MaxAbsDiff(device[1]->actions, plain->actions), 1e-3f);
}

TEST_F(EngineBatchingTest, OneRowsFailureLeavesTheOthersUntouched) {
  auto good_a = MakeRow(RowRequest(0, seam::v1::GUIDANCE_METHOD_SEAM));
  auto good_b = MakeRow(RowRequest(1, seam::v1::GUIDANCE_METHOD_NONE));
  auto expired = MakeRow(RowRequest(2, seam::v1::GUIDANCE_METHOD_SEAM));
  InferRequest jpeg = RowRequest(3, seam::v1::GUIDANCE_METHOD_NONE);
  auto* image = jpeg.mutable_observation()->mutable_images(0);
  image->clear_pixels();
  image->set_encoded(std::string("\xff\xd8\xff\xe0 not really a jpeg", 21));
  auto bad_jpeg = MakeRow(jpeg);

  auto solo_a = engine_->Run(good_a->request, good_a->prior, [] { return Status::Ok(); });
  auto solo_b = engine_->Run(good_b->request, good_b->prior, [] { return Status::Ok(); });
  ASSERT_TRUE(solo_a.ok() && solo_b.ok());

  // The deadline passes after the prefix pass: the row's second poll says so.
  int polls = 0;
  auto expires_after_prefix = [&polls]() -> Status {
    return ++polls >= 2 ? DeadlineExceededError("the deadline passed") : Status::Ok();
  };
  std::vector<Result<EngineResult>> out =
      engine_->RunBatch({Engine(*good_a), Engine(*expired, expires_after_prefix), Engine(*bad_jpeg), Engine(*good_b)});
  ASSERT_EQ(out.size(), 4u);
  ASSERT_TRUE(out[0].ok()) << out[0].status().ToString();
  ASSERT_TRUE(out[3].ok()) << out[3].status().ToString();
  EXPECT_EQ(out[1].status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(out[2].status().code(), StatusCode::kInvalidArgument) << out[2].status().ToString();
  EXPECT_EQ(out[0]->timings.batch_size, 3) << "the undecodable row never reached the prefix pass";
  EXPECT_LE(MaxAbsDiff(out[0]->actions, solo_a->actions), kTolerance);
  EXPECT_LE(MaxAbsDiff(out[3]->actions, solo_b->actions), kTolerance);
}

// The server groups concurrent calls into one batch and answers each with its own chunk.
TEST(ServiceBatchingTest, ConcurrentCallsShareABatchAndGetTheirSoloChunks) {
  constexpr int kCalls = 4;
  auto start = [](int max_batch) {
    ServerOptions o;
    o.engine.model_dir = TestDataPath("tiny");
    o.listen = "127.0.0.1:0";
    o.metrics_listen = "";
    o.service.batching.max_batch_size = max_batch;
    // Long enough that the four calls always meet; a full batch goes at once anyway.
    o.service.batching.max_queue_delay = std::chrono::seconds(10);
    auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
    EXPECT_TRUE(server.ok()) << server.status().ToString();
    return std::move(server).value();
  };
  std::vector<InferRequest> requests;
  for (int i = 0; i < kCalls; ++i) {
    requests.push_back(RowRequest(i, i % 2 ? seam::v1::GUIDANCE_METHOD_SEAM : seam::v1::GUIDANCE_METHOD_NONE));
  }
  auto call_all = [&](int port, bool concurrently) {
    auto stub = seam::v1::PolicyService::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    std::vector<InferResponse> responses(kCalls);
    std::vector<grpc::Status> statuses(kCalls);
    std::vector<grpc::ClientContext> contexts(kCalls);
    std::mutex mu;
    std::condition_variable cv;
    int done = 0;
    for (size_t i = 0; i < kCalls; ++i) {
      contexts[i].set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
      stub->async()->Infer(&contexts[i], &requests[i], &responses[i], [&, i](grpc::Status s) {
        std::lock_guard<std::mutex> lock(mu);
        statuses[i] = s;
        ++done;
        cv.notify_one();
      });
      if (!concurrently) {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return done == static_cast<int>(i) + 1; });
      }
    }
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return done == kCalls; });
    for (const auto& s : statuses) EXPECT_TRUE(s.ok()) << s.error_message();
    return responses;
  };
  auto actions = [](const InferResponse& r) {
    std::vector<float> out(r.actions().data().size() / 4);
    std::memcpy(out.data(), r.actions().data().data(), out.size() * 4);
    return out;
  };

  std::vector<InferResponse> solo;
  {
    auto unbatched = start(1);  // batching off: each call alone, no waiting
    solo = call_all(unbatched->port(), /*concurrently=*/false);
  }
  auto batched_server = start(kCalls);
  std::vector<InferResponse> batched = call_all(batched_server->port(), /*concurrently=*/true);
  for (int i = 0; i < kCalls; ++i) {
    SCOPED_TRACE("call " + std::to_string(i));
    EXPECT_EQ(solo[static_cast<size_t>(i)].timing().batch_size(), 1);
    EXPECT_EQ(batched[static_cast<size_t>(i)].timing().batch_size(), kCalls);
    EXPECT_EQ(batched[static_cast<size_t>(i)].seed(), solo[static_cast<size_t>(i)].seed());
    EXPECT_LE(MaxAbsDiff(actions(batched[static_cast<size_t>(i)]), actions(solo[static_cast<size_t>(i)])), kTolerance);
  }
}

}  // namespace
}  // namespace seam
