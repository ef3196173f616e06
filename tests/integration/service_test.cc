// seam-server over loopback: the service, sessions, status codes, health, metrics, drain.
// The server runs in-process on a free port with the tiny bundle (service_fixture.h); the
// drain-on-SIGTERM test starts the real seam-server binary. The bad-request matrix lives in
// bad_input_matrix_test.cc, overload, deadlines and startup faults in robustness_test.cc.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <httplib.h>

#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/guidance/bid_selection.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/seam_server.h"
#include "tests/integration/service_fixture.h"

extern char** environ;

namespace seam {
namespace {

using testing::Actions;
using testing::BaseRequest;
using testing::kActionDim;
using testing::kHorizon;
using testing::kRealDims;
using testing::Ok;
using testing::ServiceTest;
using testing::SetTail;
using testing::SetTensor;
using testing::TestDataPath;

using seam::v1::InferRequest;
using seam::v1::InferResponse;

TEST_F(ServiceTest, MetadataDescribesTheBundle) {
  grpc::ClientContext context;
  seam::v1::ModelMetadata m;
  ASSERT_TRUE(stub_->GetMetadata(&context, seam::v1::GetMetadataRequest(), &m).ok());
  EXPECT_EQ(m.model_config(), "tiny");
  EXPECT_EQ(m.horizon(), kHorizon);
  EXPECT_EQ(m.real_action_dim(), kRealDims);
  EXPECT_EQ(m.action_dim(), kActionDim);
  EXPECT_EQ(m.cameras_size(), 3);
  EXPECT_EQ(m.state_dim(), 8);
  EXPECT_EQ(m.default_guidance(), seam::v1::GUIDANCE_METHOD_SEAM);
  ASSERT_EQ(m.guidance_methods_size(), 6);
  const char* names[] = {"baseline", "seam", "seam-paper", "rtc", "rtc-nojac", "bid"};
  const seam::v1::GuidanceMethod methods[] = {seam::v1::GUIDANCE_METHOD_NONE,
                                              seam::v1::GUIDANCE_METHOD_SEAM,
                                              seam::v1::GUIDANCE_METHOD_SEAM_PAPER,
                                              seam::v1::GUIDANCE_METHOD_RTC,
                                              seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN,
                                              seam::v1::GUIDANCE_METHOD_BID};
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(m.guidance_methods(i).name(), names[i]);
    EXPECT_EQ(m.guidance_methods(i).method(), methods[i]);
  }
  for (int i : {1, 2}) {  // this fixture's defaults are the paper's, so both entries agree
    EXPECT_DOUBLE_EQ(m.guidance_methods(i).lambda(), 0.1);
    EXPECT_EQ(m.guidance_methods(i).schedule(), "linear");
    EXPECT_EQ(m.guidance_methods(i).row_profile(), "flat");
    EXPECT_DOUBLE_EQ(m.guidance_methods(i).gate(), 0.0);
  }
  for (int i : {3, 4}) {
    EXPECT_DOUBLE_EQ(m.guidance_methods(i).beta(), 5.0);
    EXPECT_EQ(m.guidance_methods(i).schedule(), "exp");
    EXPECT_EQ(m.guidance_methods(i).dims(), "all");
  }
  EXPECT_EQ(m.guidance_methods(5).num_candidates(), 16);
  EXPECT_EQ(m.guidance_methods(5).schedule(), "exp");
  EXPECT_EQ(m.dim_groups().at("position").dims_size(), 3);
  EXPECT_EQ(m.model_version().size(), 16u);
}

// The same seed with SEAM off and on. With one Euler step the correction is the last
// thing that happens, so everything outside the guided window is bit-identical. Over N
// steps it is not: action tokens attend to each other, so a corrected window changes the
// next velocity everywhere; there the window must end closer to the tail.
class SeamAbTest : public ServiceTest {
 protected:
  std::pair<InferResponse, InferResponse> RunPair(int num_steps) {
    InferRequest baseline = BaseRequest(1234);
    SetTail(baseline, tail_, 40);
    baseline.set_num_steps(num_steps);
    baseline.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_NONE);
    InferRequest seam = baseline;
    seam.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
    seam.mutable_guidance()->set_window(10);
    seam.mutable_guidance()->set_dims("position");
    seam.mutable_guidance()->set_lambda(0.3);
    InferResponse a, b;
    EXPECT_TRUE(Ok(Call(baseline, &a)));
    EXPECT_TRUE(Ok(Call(seam, &b)));
    return {a, b};
  }
  std::vector<float> tail_ = [] {
    std::vector<float> t(40 * kRealDims);
    for (size_t i = 0; i < t.size(); ++i) t[i] = 0.8f * std::sin(0.1f * static_cast<float>(i));
    return t;
  }();
};

TEST_F(SeamAbTest, OneStepChangesExactlyTheGuidedWindow) {
  auto [a, b] = RunPair(1);
  EXPECT_EQ(a.guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
  EXPECT_EQ(b.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_EQ(b.guidance().window(), 10);
  EXPECT_EQ(b.guidance().dims_size(), 3);
  ASSERT_EQ(a.actions().shape(0), kHorizon);
  ASSERT_EQ(a.actions().shape(1), kRealDims);
  const auto xa = Actions(a), xb = Actions(b);
  int changed = 0;
  for (int h = 0; h < kHorizon; ++h) {
    for (int d = 0; d < kRealDims; ++d) {
      const size_t i = static_cast<size_t>(h * kRealDims + d);
      if (h < 10 && d < 3) {
        changed += xa[i] != xb[i];
      } else {
        EXPECT_EQ(std::memcmp(&xa[i], &xb[i], 4), 0) << h << "," << d;
      }
    }
  }
  EXPECT_EQ(changed, 30) << "every guided entry moves";
}

TEST_F(SeamAbTest, FullLoopPullsTheWindowTowardTheTail) {
  auto [a, b] = RunPair(10);
  const auto xa = Actions(a), xb = Actions(b);
  double gap_a = 0, gap_b = 0;
  for (int h = 0; h < 10; ++h) {
    for (int d = 0; d < 3; ++d) {
      const size_t i = static_cast<size_t>(h * kRealDims + d);
      gap_a += std::abs(xa[i] - tail_[i]);
      gap_b += std::abs(xb[i] - tail_[i]);
    }
  }
  EXPECT_LT(gap_b, 0.8 * gap_a);
  EXPECT_GT(b.timing().total_us(), 0);
  EXPECT_GT(b.timing().denoise_us(), 0);
  EXPECT_GT(b.timing().prefix_us(), 0);
  EXPECT_GE(b.timing().total_us(), b.timing().denoise_us() + b.timing().prefix_us());
  EXPECT_NE(a.chunk_id(), b.chunk_id());
}

TEST_F(ServiceTest, SeamWithoutTailIsSkippedAndSaysWhy) {
  InferResponse r;
  ASSERT_TRUE(Ok(Call(BaseRequest(5), &r)));
  EXPECT_EQ(r.guidance().requested(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_EQ(r.guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
  EXPECT_NE(r.guidance().skipped_reason().find("no previous tail"), std::string::npos) << r.guidance().skipped_reason();
  EXPECT_EQ(r.seed(), 5u);
}

// A --model server serves one model, its bundle's name, as version 1; replies say so, and
// a request for anything else is refused naming what is served.
TEST_F(ServiceTest, ModelSelectionNamesWhatIsServed) {
  InferResponse plain;
  ASSERT_TRUE(Ok(Call(BaseRequest(5), &plain)));
  EXPECT_FALSE(plain.model_name().empty());
  EXPECT_EQ(plain.model_version(), 1);
  seam::v1::InferRequest named = BaseRequest(5);
  named.set_model_name(plain.model_name());
  named.set_model_version(1);
  InferResponse same;
  ASSERT_TRUE(Ok(Call(named, &same)));
  EXPECT_EQ(same.actions().data(), plain.actions().data()) << "naming the default changes nothing";

  struct Case {
    const char* what;
    std::function<void(seam::v1::InferRequest&)> edit;
    grpc::StatusCode code;
    const char* fragment;
  };
  const Case cases[] = {
      {"another model", [](auto& r) { r.set_model_name("pi05-droid"); }, grpc::StatusCode::NOT_FOUND,
       "'pi05-droid' is not served"},
      {"another version", [](auto& r) { r.set_model_version(7); }, grpc::StatusCode::NOT_FOUND, "no version 7"},
      {"a label", [](auto& r) { r.set_version_label("canary"); }, grpc::StatusCode::NOT_FOUND, "'canary'"},
      {"both", [](auto& r) { r.set_model_version(1), r.set_version_label("stable"); },
       grpc::StatusCode::INVALID_ARGUMENT, "exclusive"},
  };
  for (const Case& c : cases) {
    seam::v1::InferRequest request = BaseRequest(5);
    c.edit(request);
    InferResponse r;
    const grpc::Status status = Call(request, &r);
    EXPECT_EQ(status.error_code(), c.code) << c.what;
    EXPECT_NE(status.error_message().find(c.fragment), std::string::npos) << c.what << ": " << status.error_message();
  }
  seam::v1::GetMetadataRequest metadata_request;
  metadata_request.set_model_name("pi05-droid");
  seam::v1::ModelMetadata m;
  grpc::ClientContext context;
  EXPECT_EQ(stub_->GetMetadata(&context, metadata_request, &m).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext context2;
  ASSERT_TRUE(stub_->GetMetadata(&context2, seam::v1::GetMetadataRequest(), &m).ok());
  EXPECT_EQ(m.version(), 1);
  EXPECT_EQ(m.model_name(), plain.model_name());
}

TEST_F(ServiceTest, SessionFlowTracksChunksAndRefusesMisuse) {
  grpc::ClientContext start_context;
  seam::v1::StartSessionRequest start;
  seam::v1::StartSessionResponse started;
  ASSERT_TRUE(stub_->StartSession(&start_context, start, &started).ok());
  ASSERT_FALSE(started.session_id().empty());

  InferRequest first = BaseRequest(1);
  first.mutable_session()->set_session_id(started.session_id());
  InferResponse r1;
  ASSERT_TRUE(Ok(Call(first, &r1)));
  EXPECT_EQ(r1.guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
  EXPECT_NE(r1.guidance().skipped_reason().find("no previous chunk"), std::string::npos);

  InferRequest second = BaseRequest(2);
  second.mutable_session()->set_session_id(started.session_id());
  second.mutable_session()->set_chunk_id(r1.chunk_id());
  second.mutable_session()->set_executed_actions(10);
  InferResponse r2;
  ASSERT_TRUE(Ok(Call(second, &r2)));
  EXPECT_EQ(r2.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_EQ(r2.guidance().window(), 20);

  InferResponse stale;
  grpc::Status s = Call(second, &stale);  // still names r1's chunk
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_NE(s.error_message().find("stale"), std::string::npos);

  InferRequest unknown = BaseRequest(3);
  unknown.mutable_session()->set_session_id("no-such-robot");
  EXPECT_EQ(Call(unknown, &stale).error_code(), grpc::StatusCode::NOT_FOUND);

  grpc::ClientContext end_context;
  seam::v1::EndSessionRequest end;
  end.set_session_id(started.session_id());
  seam::v1::EndSessionResponse ended;
  ASSERT_TRUE(stub_->EndSession(&end_context, end, &ended).ok());
  second.mutable_session()->set_chunk_id(r2.chunk_id());
  EXPECT_EQ(Call(second, &stale).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, SecondConcurrentRequestOnOneSessionIsAborted) {
  grpc::ClientContext start_context;
  seam::v1::StartSessionResponse started;
  ASSERT_TRUE(stub_->StartSession(&start_context, seam::v1::StartSessionRequest(), &started).ok());
  InferRequest slow = BaseRequest(1);
  slow.mutable_session()->set_session_id(started.session_id());
  slow.set_num_steps(128);
  InferResponse slow_response;
  grpc::ClientContext slow_context;
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  grpc::Status slow_status;
  stub_->async()->Infer(&slow_context, &slow, &slow_response, [&](grpc::Status s) {
    std::lock_guard<std::mutex> lock(mu);
    slow_status = s;
    done = true;
    cv.notify_one();
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(15));
  InferResponse second;
  grpc::Status s = Call(slow, &second);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ABORTED) << s.error_message();
  std::unique_lock<std::mutex> lock(mu);
  cv.wait(lock, [&] { return done; });
  EXPECT_TRUE(slow_status.ok()) << slow_status.error_message();
}

// RTC, RTC without the Jacobian and BID end to end, each against the baseline with the
// same seed and the same 40-row tail (K = 10).
class ComparisonMethodsTest : public ServiceTest {
 protected:
  InferRequest WithTail(uint64_t seed, seam::v1::GuidanceMethod method, int num_steps = 10) {
    InferRequest r = BaseRequest(seed);
    SetTail(r, tail_, 40);
    r.set_num_steps(num_steps);
    r.mutable_guidance()->set_method(method);
    return r;
  }
  InferResponse Run(const InferRequest& r) {
    InferResponse out;
    EXPECT_TRUE(Ok(Call(r, &out)));
    return out;
  }
  // Starts a session, runs its first chunk (seed 1) into *first, and returns the second
  // request (seed 2) naming that chunk after `executed` actions.
  InferRequest SecondInSession(int executed, InferResponse* first) {
    grpc::ClientContext start_context;
    seam::v1::StartSessionResponse started;
    EXPECT_TRUE(stub_->StartSession(&start_context, seam::v1::StartSessionRequest(), &started).ok());
    InferRequest request = BaseRequest(1);
    request.mutable_session()->set_session_id(started.session_id());
    *first = Run(request);
    InferRequest second = BaseRequest(2);
    second.mutable_session()->set_session_id(started.session_id());
    second.mutable_session()->set_chunk_id(first->chunk_id());
    second.mutable_session()->set_executed_actions(executed);
    return second;
  }
  // Σ |a − tail| over rows [first, end), real dims, robot units.
  double Gap(const InferResponse& r, int first, int end) const {
    const auto a = Actions(r);
    double gap = 0;
    for (int h = first; h < end; ++h) {
      for (int d = 0; d < kRealDims; ++d)
        gap += std::abs(a[static_cast<size_t>(h * kRealDims + d)] - tail_[static_cast<size_t>(h * kRealDims + d)]);
    }
    return gap;
  }
  std::vector<float> tail_ = [] {
    std::vector<float> t(40 * kRealDims);
    for (size_t i = 0; i < t.size(); ++i) t[i] = 0.8f * std::sin(0.1f * static_cast<float>(i));
    return t;
  }();
};

TEST_F(ComparisonMethodsTest, RtcVariantsApplyAndPullTheOverlapTowardTheTail) {
  const InferResponse base = Run(WithTail(77, seam::v1::GUIDANCE_METHOD_NONE));
  for (auto method : {seam::v1::GUIDANCE_METHOD_RTC, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN}) {
    const InferResponse r = Run(WithTail(77, method));
    EXPECT_EQ(r.guidance().requested(), method);
    EXPECT_EQ(r.guidance().applied(), method);
    EXPECT_TRUE(r.guidance().skipped_reason().empty()) << r.guidance().skipped_reason();
    EXPECT_DOUBLE_EQ(r.guidance().beta(), 5.0);
    EXPECT_EQ(r.guidance().schedule(), "exp");
    EXPECT_EQ(r.guidance().inference_delay(), 0);
    EXPECT_EQ(r.guidance().dims_size(), kRealDims);
    EXPECT_EQ(r.guidance().num_candidates(), 0);
    EXPECT_LT(Gap(r, 0, 10), 0.5 * Gap(base, 0, 10)) << seam::v1::GuidanceMethod_Name(method);
    EXPECT_GT(r.timing().guidance_us(), 0);
  }
}

TEST_F(ComparisonMethodsTest, OneStepWithoutTheJacobianChangesOnlyTheTailRowsWithItEveryRow) {
  // One Euler step: the correction is the last thing that happens. g = r is zero past
  // the tail's 40 rows; g = r − t·J_fᵀr is not, because the expert mixes rows.
  const InferResponse base = Run(WithTail(78, seam::v1::GUIDANCE_METHOD_NONE, 1));
  const InferResponse nojac = Run(WithTail(78, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, 1));
  const InferResponse rtc = Run(WithTail(78, seam::v1::GUIDANCE_METHOD_RTC, 1));
  const auto xb = Actions(base), xn = Actions(nojac), xr = Actions(rtc);
  int changed_inside = 0, rtc_changed_outside = 0;
  for (int h = 0; h < kHorizon; ++h) {
    for (int d = 0; d < kRealDims; ++d) {
      const size_t i = static_cast<size_t>(h * kRealDims + d);
      if (h < 40) {
        changed_inside += xn[i] != xb[i];
      } else {
        EXPECT_EQ(std::memcmp(&xn[i], &xb[i], 4), 0) << h << "," << d;
        rtc_changed_outside += xr[i] != xb[i];
      }
    }
  }
  EXPECT_EQ(changed_inside, 40 * kRealDims);
  EXPECT_GT(rtc_changed_outside, 0);
}

TEST_F(ComparisonMethodsTest, InferenceDelayFreezesTheFirstRowsAndWidensSeam) {
  InferRequest delayed = WithTail(79, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN);
  delayed.set_inference_delay(5);
  const InferResponse with_delay = Run(delayed);
  const InferResponse without = Run(WithTail(79, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN));
  EXPECT_EQ(with_delay.guidance().inference_delay(), 5);
  EXPECT_LT(Gap(with_delay, 1, 5), Gap(without, 1, 5)) << "w = 1 on the delayed rows instead of the exp ramp";

  InferRequest seam = WithTail(79, seam::v1::GUIDANCE_METHOD_SEAM);
  seam.mutable_guidance()->set_window(10);
  seam.set_inference_delay(5);
  const InferResponse widened = Run(seam);
  EXPECT_EQ(widened.guidance().window(), 15) << "min(L, d + M)";
  EXPECT_EQ(widened.guidance().inference_delay(), 5);

  const InferResponse base = Run([&] {
    InferRequest r = WithTail(79, seam::v1::GUIDANCE_METHOD_NONE);
    r.set_inference_delay(5);
    return r;
  }());
  EXPECT_EQ(base.guidance().inference_delay(), 0) << "the baseline applies no delay";
}

TEST_F(ComparisonMethodsTest, BidReturnsItsMostCoherentCandidate) {
  // Re-sample each candidate alone with the baseline and its documented seed, score them
  // in normalized units, and check the server returned the best one.
  constexpr int kCandidates = 4;
  constexpr uint64_t kSeed = 80;
  InferRequest request = WithTail(kSeed, seam::v1::GUIDANCE_METHOD_BID, 4);
  request.mutable_guidance()->set_num_candidates(kCandidates);
  const InferResponse bid = Run(request);
  EXPECT_EQ(bid.guidance().applied(), seam::v1::GUIDANCE_METHOD_BID);
  EXPECT_EQ(bid.guidance().num_candidates(), kCandidates);
  EXPECT_EQ(bid.guidance().schedule(), "exp");
  EXPECT_NE(bid.guidance().skipped_reason().find("forward contrast"), std::string::npos);
  EXPECT_EQ(bid.seed(), kSeed);

  auto manifest = ReadBundleManifest(TestDataPath("tiny"));
  ASSERT_TRUE(manifest.ok()) << manifest.status().ToString();
  auto normalizer = QuantileNormalizer::Create(manifest->action_stats.q01, manifest->action_stats.q99);
  ASSERT_TRUE(normalizer.ok());
  std::vector<float> normalized_tail = tail_;
  ASSERT_TRUE(normalizer->Normalize(normalized_tail, "tail").ok());
  auto selector = BidSelector::Create({kCandidates, PrefixSchedule::kExp, 0, {}}, {kHorizon, kRealDims, kRealDims},
                                      normalized_tail, 40);
  ASSERT_TRUE(selector.ok());
  std::vector<float> candidates;
  std::vector<std::vector<float>> robot;
  for (int j = 0; j < kCandidates; ++j) {
    const InferResponse one = Run(WithTail(BidSelector::CandidateSeed(kSeed, j), seam::v1::GUIDANCE_METHOD_NONE, 4));
    robot.push_back(Actions(one));
    std::vector<float> n = robot.back();
    ASSERT_TRUE(normalizer->Normalize(n, "candidate").ok());
    candidates.insert(candidates.end(), n.begin(), n.end());
  }
  const BidChoice choice = (*selector)->Choose(candidates.data(), kCandidates, kRealDims);
  EXPECT_EQ(bid.guidance().chosen_candidate(), choice.index);
  const auto returned = Actions(bid);
  const auto& expected = robot[static_cast<size_t>(choice.index)];
  ASSERT_EQ(returned.size(), expected.size());
  for (size_t i = 0; i < returned.size(); ++i) {
    EXPECT_NEAR(returned[i], expected[i], 1e-4) << i;
  }
}

TEST_F(ComparisonMethodsTest, BidWithOneCandidateIsTheBaseline) {
  InferRequest request = WithTail(81, seam::v1::GUIDANCE_METHOD_BID);
  request.mutable_guidance()->set_num_candidates(1);
  const InferResponse bid = Run(request);
  const InferResponse base = Run(WithTail(81, seam::v1::GUIDANCE_METHOD_NONE));
  EXPECT_EQ(bid.guidance().chosen_candidate(), 0);
  EXPECT_EQ(bid.actions().data(), base.actions().data());
}

TEST_F(ComparisonMethodsTest, WithoutATailEveryMethodIsSkippedAndSaysWhy) {
  for (auto method :
       {seam::v1::GUIDANCE_METHOD_RTC, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, seam::v1::GUIDANCE_METHOD_BID}) {
    InferRequest r = BaseRequest(82);
    r.mutable_guidance()->set_method(method);
    const InferResponse out = Run(r);
    EXPECT_EQ(out.guidance().requested(), method);
    EXPECT_EQ(out.guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
    EXPECT_NE(out.guidance().skipped_reason().find("no previous tail"), std::string::npos)
        << out.guidance().skipped_reason();
    EXPECT_EQ(out.guidance().num_candidates(), 0);
  }
}

TEST_F(ComparisonMethodsTest, SessionDelayMustFitTheUnexecutedRows) {
  InferResponse r1;
  InferRequest second = SecondInSession(45, &r1);
  second.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC);
  second.set_inference_delay(6);
  InferResponse refused;
  grpc::Status s = Call(second, &refused);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_NE(s.error_message().find("inference_delay"), std::string::npos) << s.error_message();
  second.set_inference_delay(5);
  const InferResponse r2 = Run(second);
  EXPECT_EQ(r2.guidance().applied(), seam::v1::GUIDANCE_METHOD_RTC);
  EXPECT_EQ(r2.guidance().inference_delay(), 5);
}

// The value of the sample `name{...method="<method>"...}` on the metrics page, or of the
// label-less sample `name` when `method` is empty; NaN when absent or unreachable.
double MetricValue(int metrics_port, const std::string& name, const std::string& method) {
  httplib::Client http("127.0.0.1", metrics_port);
  auto page = http.Get("/metrics");
  if (!page || page->status != 200) return std::nan("");
  std::istringstream lines(page->body);
  std::string line;
  while (std::getline(lines, line)) {
    const bool match =
        method.empty() ? line.rfind(name + " ", 0) == 0
                       : line.rfind(name + "{", 0) == 0 && line.find("method=\"" + method + "\"") != std::string::npos;
    if (match) return std::stod(line.substr(line.rfind(' ') + 1));
  }
  return std::nan("");
}

// A loopback TCP port nothing listens on right now (the kernel's pick, released at once).
int UnusedLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  ::close(fd);
  return port;
}

TEST_F(ComparisonMethodsTest, JoinTelemetryWithDelayJoinsWhereTheRobotSwitches) {
  // Observed after 10 executed actions; 4 more ran while the chunk was computed, so the robot
  // goes from row 13 of r1 to rows 4 and 5 of r2.
  constexpr int kExecuted = 10, kDelay = 4;
  InferResponse r1;
  InferRequest second = SecondInSession(kExecuted, &r1);
  second.set_inference_delay(kDelay);
  const InferResponse r2 = Run(second);
  ASSERT_EQ(r2.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
  const std::vector<float> a1 = Actions(r1), a2 = Actions(r2);
  const auto at = [](const std::vector<float>& a, int row, int d) {
    return static_cast<double>(a[static_cast<size_t>(row * kRealDims + d)]);
  };
  double jerk = 0.0, step = 0.0;
  for (int d = 0; d < kRealDims; ++d) {
    const double prev = at(a1, kExecuted + kDelay - 1, d), t0 = at(a2, kDelay, d), t1 = at(a2, kDelay + 1, d);
    jerk += (t1 - 2.0 * t0 + prev) * (t1 - 2.0 * t0 + prev);
    step += (t0 - prev) * (t0 - prev);
  }
  EXPECT_NEAR(MetricValue(server_->metrics_port(), "seam_join_discontinuity_mean", "seam"), std::sqrt(step),
              1e-5 * (1.0 + std::sqrt(step)));
  EXPECT_NEAR(MetricValue(server_->metrics_port(), "seam_join_boundary_jerk_mean", "seam"), std::sqrt(jerk),
              1e-5 * (1.0 + std::sqrt(jerk)));
}

TEST_F(ServiceTest, ExpiredDeadlineIsNeverAnsweredLate) {
  InferRequest slow = BaseRequest(1);
  slow.set_num_steps(128);
  InferResponse response;
  grpc::Status s = Call(slow, &response, /*deadline_ms=*/5);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  InferResponse next;
  EXPECT_TRUE(Ok(Call(BaseRequest(2), &next))) << "the worker moved on";
}

TEST_F(ServiceTest, FullQueueAnswersResourceExhaustedAtOnce) {
  server_.reset();
  StartServer(/*queue=*/1, /*workers=*/1);
  constexpr int kCalls = 8;
  std::vector<InferResponse> responses(kCalls);
  std::vector<grpc::ClientContext> contexts(kCalls);
  std::vector<grpc::Status> statuses(kCalls);
  InferRequest slow = BaseRequest(1);
  slow.set_num_steps(128);
  std::mutex mu;
  std::condition_variable cv;
  int done = 0;
  for (int i = 0; i < kCalls; ++i) {
    contexts[static_cast<size_t>(i)].set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    stub_->async()->Infer(&contexts[static_cast<size_t>(i)], &slow, &responses[static_cast<size_t>(i)],
                          [&, i](grpc::Status s) {
                            std::lock_guard<std::mutex> lock(mu);
                            statuses[static_cast<size_t>(i)] = s;
                            ++done;
                            cv.notify_one();
                          });
  }
  std::unique_lock<std::mutex> lock(mu);
  cv.wait(lock, [&] { return done == kCalls; });
  int ok = 0, exhausted = 0;
  for (const auto& s : statuses) {
    ok += s.ok();
    exhausted += s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
  }
  EXPECT_GE(ok, 1);
  EXPECT_GE(exhausted, 1);
  EXPECT_EQ(ok + exhausted, kCalls);
}

TEST_F(ServiceTest, HealthGoesNotServingOnDrainAndInferBecomesUnavailable) {
  EXPECT_EQ(HealthStatus(), "SERVING");
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto healthz = http.Get("/healthz");
  ASSERT_TRUE(healthz);
  EXPECT_EQ(healthz->status, 200);
  std::thread drainer([&] { server_->Drain(std::chrono::milliseconds(2000)); });
  drainer.join();
  InferResponse r;
  grpc::Status s = Call(BaseRequest(1), &r, 2000);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
}

TEST_F(ServiceTest, MetricsPageIsPrometheusTextWithRequestCounts) {
  InferResponse r;
  ASSERT_TRUE(Ok(Call(BaseRequest(1), &r)));
  InferRequest rtc = BaseRequest(1);
  rtc.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN);
  ASSERT_TRUE(Ok(Call(rtc, &r)));
  InferRequest bad = BaseRequest(1);
  bad.mutable_guidance()->set_lambda(9);
  Call(bad, &r);
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto page = http.Get("/metrics");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->get_header_value("Content-Type").find("version=0.0.4"), std::string::npos);
  std::istringstream lines(page->body);
  std::string line;
  bool ok_seen = false, rtc_seen = false, invalid_seen = false, histogram_seen = false;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    // Every sample line is `name{labels} value`.
    const size_t space = line.rfind(' ');
    ASSERT_NE(space, std::string::npos) << line;
    EXPECT_NO_THROW(std::stod(line.substr(space + 1))) << line;
    if (line.rfind("seam_requests_total{", 0) == 0) {
      ok_seen = ok_seen ||
                (line.find("code=\"OK\"") != std::string::npos && line.find("method=\"seam\"") != std::string::npos);
      rtc_seen = rtc_seen || (line.find("code=\"OK\"") != std::string::npos &&
                              line.find("method=\"rtc-nojac\"") != std::string::npos);
      invalid_seen = invalid_seen || line.find("code=\"INVALID_ARGUMENT\"") != std::string::npos;
    }
    histogram_seen = histogram_seen || line.rfind("seam_denoise_seconds_bucket", 0) == 0;
  }
  EXPECT_TRUE(ok_seen) << page->body;
  EXPECT_TRUE(rtc_seen) << page->body;
  EXPECT_TRUE(invalid_seen);
  EXPECT_TRUE(histogram_seen);
}

TEST_F(ServiceTest, PortInUseIsAStartupError) {
  ServerOptions o;
  o.engine.model_dir = TestDataPath("tiny");
  o.listen = "127.0.0.1:" + std::to_string(server_->port());
  o.metrics_listen = "";
  auto second = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(second.status().message().find("cannot listen on " + o.listen), std::string::npos);
}

// The real binary: SIGTERM with a request in flight drains it, then exits 0.
TEST(ServerProcessTest, SigtermDrainsInFlightRequestAndExitsZero) {
  const std::string port_file = "/tmp/seam_port_" + std::to_string(::getpid());
  std::remove(port_file.c_str());
  const int metrics_port = UnusedLoopbackPort();
  ASSERT_GT(metrics_port, 0);
  std::vector<std::string> args = {SEAM_SERVER_BINARY,
                                   "--model",
                                   TestDataPath("tiny"),
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--metrics",
                                   "127.0.0.1:" + std::to_string(metrics_port),
                                   "--port-file",
                                   port_file,
                                   "--log-level",
                                   "warn"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, SEAM_SERVER_BINARY, nullptr, nullptr, argv.data(), environ), 0);
  int port = 0;
  for (int i = 0; i < 300 && port == 0; ++i) {
    std::ifstream in(port_file);
    if (!(in >> port)) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GT(port, 0) << "server did not come up";
  auto stub = seam::v1::PolicyService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  InferRequest slow = BaseRequest(1);
  slow.set_num_steps(128);
  InferResponse response;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  grpc::Status status;
  stub->async()->Infer(&context, &slow, &response, [&](grpc::Status s) {
    std::lock_guard<std::mutex> lock(mu);
    status = s;
    done = true;
    cv.notify_one();
  });
  // SIGTERM only once the server holds the call: a signal that wins the race against the
  // request's arrival tests shutdown refusing new calls, not draining one in flight (a fixed
  // sleep lost that race under ASan).
  // A failure here still signals and reaps the server below, so the call's callback never
  // outlives this frame and no server process is left behind.
  bool held = false, finished_early = false;
  for (int i = 0; i < 2000 && !held && !finished_early; ++i) {
    {
      std::lock_guard<std::mutex> lock(mu);
      finished_early = done;
    }
    held = !finished_early && MetricValue(metrics_port, "seam_inflight_requests", "") >= 1.0;
    if (!held) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_FALSE(finished_early) << "the slow request finished before SIGTERM: " << status.error_message();
  EXPECT_TRUE(held) << "the server never reported the request in flight";
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return done; });
  }
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(response.actions().shape_size(), 2);
  EXPECT_EQ(response.actions().shape(0), kHorizon);
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  EXPECT_TRUE(WIFEXITED(wstatus));
  EXPECT_EQ(WEXITSTATUS(wstatus), 0);
  std::remove(port_file.c_str());
}

TEST(ServerProcessTest, MissingBundleExitsNonZeroWithReason) {
  std::vector<std::string> args = {SEAM_SERVER_BINARY, "--model", "/nonexistent/bundle", "--listen", "127.0.0.1:0",
                                   "--metrics",        ""};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, SEAM_SERVER_BINARY, nullptr, nullptr, argv.data(), environ), 0);
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  EXPECT_TRUE(WIFEXITED(wstatus));
  EXPECT_EQ(WEXITSTATUS(wstatus), 1);
}

}  // namespace
}  // namespace seam
