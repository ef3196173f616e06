// Failover between seam-server replicas: two real seam-server processes on loopback with
// the tiny bundle, one PolicyClient balancing over both, one replica SIGKILLed mid-run.
// Checks what the client library promises (client/client_lib/retry_policy.h): a killed
// replica fails its in-flight calls with UNAVAILABLE; seeded stateless requests are sent
// again and answered by the survivor, none lost, with the chunk the survivor gives alone
// (same seed, same chunk, bit-for-bit, on either replica); an unseeded request lost with the
// replica is not retried. Both replicas run with --max-batch-size 1: with dynamic batching a
// row's chunk depends on its batch neighbours at the last bit (batching_test bounds that
// by 1e-5), and this test checks the exact claim. Generous deadlines, no timing asserts:
// the machine may be busy.
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "client/client_lib/policy_client.h"
#include "seam/v1/policy.pb.h"
#include "tests/integration/test_data.h"
#include "tests/testing/proto_tensors.h"

extern char** environ;

namespace seam {
namespace {

using testing::SetTensor;

using seam::v1::InferRequest;
using seam::v1::InferResponse;
using std::chrono::milliseconds;
using testing::TestDataPath;

constexpr int kHorizon = 50, kRealDims = 7, kStateDim = 8;
constexpr int kThreads = 4;
constexpr int kRequests = 48;  // seeds kSeedBase .. kSeedBase + kRequests − 1
constexpr uint64_t kSeedBase = 1000;
constexpr int kLoopSteps = 20;     // ~20 ms per request on an idle 2-core machine
constexpr int kProbeSteps = 1000;  // allowed by --max-steps below: seconds of work

// A stateless SEAM request: an observation, the previous chunk's unexecuted tail (40 rows,
// depending on the seed so that requests differ in more than their noise) and the seed.
InferRequest StatelessRequest(uint64_t seed, int num_steps) {
  InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt("pick up the red block");
  std::vector<float> state(kStateDim, 0.25f);
  SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT32, {kStateDim}, state.data(), state.size() * 4);
  std::vector<uint8_t> pixels(40 * 60 * 3);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>((i * 7) % 251);
  auto* image = obs->add_images();
  image->set_camera("base_0_rgb");
  SetTensor(image->mutable_pixels(), seam::v1::DATA_TYPE_UINT8, {40, 60, 3}, pixels.data(), pixels.size());
  const int rows = 40;
  std::vector<float> tail(static_cast<size_t>(rows) * kRealDims);
  for (size_t i = 0; i < tail.size(); ++i) {
    tail[i] = 0.01f * static_cast<float>((i + seed) % 17) - 0.08f;
  }
  SetTensor(r.mutable_previous_tail(), seam::v1::DATA_TYPE_FLOAT32, {rows, kRealDims}, tail.data(), tail.size() * 4);
  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  r.set_num_steps(num_steps);
  r.set_seed(seed);
  r.set_request_id("seed-" + std::to_string(seed));
  return r;
}

// Bit-for-bit equality of two float32 action payloads, naming the first differing entry.
::testing::AssertionResult SameChunk(const std::string& a, const std::string& b) {
  if (a == b) return ::testing::AssertionSuccess();
  if (a.size() != b.size()) {
    return ::testing::AssertionFailure() << "sizes " << a.size() << " vs " << b.size();
  }
  for (size_t i = 0; i + 4 <= a.size(); i += 4) {
    float x = 0, y = 0;
    std::memcpy(&x, a.data() + i, 4);
    std::memcpy(&y, b.data() + i, 4);
    if (std::memcmp(&x, &y, 4) != 0) {
      return ::testing::AssertionFailure() << "entry " << i / 4 << ": " << x << " vs " << y;
    }
  }
  return ::testing::AssertionFailure() << "payloads differ";
}

// One seam-server child process on 127.0.0.1 with a port the kernel picks. The port file
// is written once the bundle is loaded and warmed up (health SERVING).
class ServerProcess {
 public:
  explicit ServerProcess(const std::string& tag)
      : port_file_("/tmp/seam_failover_" + std::to_string(::getpid()) + "_" + tag) {}
  ~ServerProcess() {
    Kill();
    std::remove(port_file_.c_str());
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  bool Spawn() {
    std::remove(port_file_.c_str());
    std::vector<std::string> args = {SEAM_SERVER_BINARY,
                                     "--model",
                                     TestDataPath("tiny"),
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--metrics",
                                     "",
                                     "--port-file",
                                     port_file_,
                                     "--workers",
                                     "1",
                                     "--max-batch-size",
                                     "1",
                                     "--max-steps",
                                     std::to_string(kProbeSteps),
                                     "--log-level",
                                     "warn"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    return posix_spawn(&pid_, SEAM_SERVER_BINARY, nullptr, nullptr, argv.data(), environ) == 0;
  }

  // Waits for the port file (up to `timeout`); false if the server did not come up.
  bool WaitServing(std::chrono::seconds timeout) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (port_ == 0 && std::chrono::steady_clock::now() < until) {
      std::ifstream in(port_file_);
      if (!(in >> port_)) {
        port_ = 0;
        std::this_thread::sleep_for(milliseconds(50));
      }
    }
    return port_ > 0;
  }

  // SIGKILL: no drain, the kernel closes its sockets. Idempotent.
  void Kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = 0;
  }

  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

 private:
  std::string port_file_;
  pid_t pid_ = 0;
  int port_ = 0;
};

PolicyClientOptions FailoverOptions(std::vector<std::string> targets) {
  PolicyClientOptions o;
  o.targets = std::move(targets);
  o.default_deadline = milliseconds(30000);
  o.retry.max_retries = 10;
  o.retry.initial_backoff = milliseconds(20);
  o.retry.max_backoff = milliseconds(500);
  return o;
}

std::unique_ptr<PolicyClient> MakeClient(const PolicyClientOptions& options) {
  auto client = PolicyClient::Create(options);
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  return client.ok() ? std::move(client).value() : nullptr;
}

TEST(ReplicaFailoverTest, SeededStatelessRequestsSurviveAReplicaKilledMidRun) {
  ServerProcess victim("a"), survivor("b");
  ASSERT_TRUE(victim.Spawn());
  ASSERT_TRUE(survivor.Spawn());
  ASSERT_TRUE(victim.WaitServing(std::chrono::seconds(60))) << "replica a did not come up";
  ASSERT_TRUE(survivor.WaitServing(std::chrono::seconds(60))) << "replica b did not come up";

  auto on_victim = MakeClient(FailoverOptions({victim.address()}));
  auto on_survivor = MakeClient(FailoverOptions({survivor.address()}));
  auto balanced = MakeClient(FailoverOptions({victim.address(), survivor.address()}));
  ASSERT_TRUE(on_victim && on_survivor && balanced);

  // Idempotency across replicas: the same seeded request gives the same chunk, bit for bit.
  for (uint64_t seed : {kSeedBase, kSeedBase + 1, kSeedBase + 2}) {
    auto a = on_victim->Infer(StatelessRequest(seed, kLoopSteps));
    auto b = on_survivor->Infer(StatelessRequest(seed, kLoopSteps));
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    ASSERT_EQ(a->actions().shape_size(), 2);
    EXPECT_EQ(a->actions().shape(0), kHorizon);
    EXPECT_EQ(a->guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
    EXPECT_TRUE(SameChunk(a->actions().data(), b->actions().data())) << "seed " << seed;
  }

  // The loop: kThreads threads take seeds from one counter and call the balanced client.
  std::atomic<int> next{0}, completed{0};
  std::mutex mu;
  std::map<uint64_t, std::string> chunks;  // seed -> actions bytes; guarded by mu
  std::vector<std::string> failures;       // guarded by mu
  auto worker = [&] {
    for (int i = next.fetch_add(1); i < kRequests; i = next.fetch_add(1)) {
      const uint64_t seed = kSeedBase + static_cast<uint64_t>(i);
      Result<InferResponse> r = balanced->Infer(StatelessRequest(seed, kLoopSteps));
      std::lock_guard<std::mutex> lock(mu);
      if (r.ok()) {
        chunks[seed] = r->actions().data();
      } else {
        failures.push_back("seed " + std::to_string(seed) + ": " + r.status().ToString());
      }
      completed.fetch_add(1);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) threads.emplace_back(worker);

  // Midway, make sure calls are in flight on the victim when it dies: an unseeded probe
  // with the largest step count holds its one worker for seconds, so the loop's calls that
  // round_robin gives it wait in its queue. Wait until the loop stalls on them (or 3 s).
  const auto midway_until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (completed.load() < kRequests / 4 && std::chrono::steady_clock::now() < midway_until) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  InferRequest probe = StatelessRequest(1, kProbeSteps);
  probe.clear_noise();  // not idempotent: must not be retried
  std::promise<Result<InferResponse>> probe_done;
  on_victim->InferAsync(probe, [&probe_done](Result<InferResponse> r) { probe_done.set_value(std::move(r)); });
  {
    const auto stall_until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    int seen = completed.load();
    auto last_progress = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() < stall_until &&
           std::chrono::steady_clock::now() - last_progress < milliseconds(300)) {
      std::this_thread::sleep_for(milliseconds(10));
      if (completed.load() != seen) {
        seen = completed.load();
        last_progress = std::chrono::steady_clock::now();
      }
    }
  }
  const int done_before_kill = completed.load();
  victim.Kill();

  for (auto& t : threads) t.join();

  // The probe was lost with the replica: UNAVAILABLE, and not sent again.
  auto probe_future = probe_done.get_future();
  ASSERT_EQ(probe_future.wait_for(std::chrono::seconds(30)), std::future_status::ready);
  const Result<InferResponse> probe_result = probe_future.get();
  ASSERT_FALSE(probe_result.ok()) << "the probe finished before the kill";
  EXPECT_EQ(probe_result.status().code(), StatusCode::kUnavailable) << probe_result.status().ToString();
  EXPECT_NE(probe_result.status().message().find("not retried"), std::string::npos);
  EXPECT_EQ(on_victim->counters().attempts - on_victim->counters().calls, 0u);
  std::printf("a call in flight on a SIGKILLed replica: %s\n", probe_result.status().ToString().c_str());
  ::testing::Test::RecordProperty("killed_replica_status", probe_result.status().ToString());

  // None lost: every request succeeded, some of them only after failing over.
  EXPECT_TRUE(failures.empty()) << failures.size() << " failed, first: " << failures.front();
  ASSERT_EQ(chunks.size(), static_cast<size_t>(kRequests));
  const PolicyClientCounters c = balanced->counters();
  std::printf("killed after %d of %d requests; %llu calls, %llu attempts, %llu retried\n", done_before_kill, kRequests,
              static_cast<unsigned long long>(c.calls), static_cast<unsigned long long>(c.attempts),
              static_cast<unsigned long long>(c.retried_calls));
  EXPECT_LT(done_before_kill, kRequests) << "the replica died after the loop had finished";
  EXPECT_EQ(c.calls, static_cast<uint64_t>(kRequests));
  EXPECT_GE(c.retried_calls, 1u) << "no call was in flight on the killed replica";
  EXPECT_EQ(c.unretried_unavailable, 0u);

  // After the kill only the survivor answers: health says so, and further calls work.
  const std::vector<TargetHealth> health = balanced->CheckTargets(milliseconds(5000));
  ASSERT_EQ(health.size(), 2u);
  EXPECT_FALSE(health[0].rpc_status.ok()) << "the killed replica still answers health checks";
  EXPECT_EQ(health[1].state, HealthState::kServing);
  const PolicyClientCounters before_more = balanced->counters();
  for (uint64_t seed : {kSeedBase, kSeedBase + 5}) {
    auto r = balanced->Infer(StatelessRequest(seed, kLoopSteps));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_TRUE(SameChunk(r->actions().data(), chunks[seed])) << "seed " << seed;
  }
  EXPECT_EQ(balanced->counters().calls - before_more.calls, 2u);

  // Idempotency: each seed's chunk, whichever replica answered and however often it was
  // sent, is the one the survivor gives alone.
  int compared = 0;
  for (const auto& [seed, actions] : chunks) {
    auto alone = on_survivor->Infer(StatelessRequest(seed, kLoopSteps));
    ASSERT_TRUE(alone.ok()) << alone.status().ToString();
    EXPECT_TRUE(SameChunk(alone->actions().data(), actions)) << "seed " << seed;
    EXPECT_EQ(alone->seed(), seed);
    ++compared;
  }
  EXPECT_EQ(compared, kRequests);
}

}  // namespace
}  // namespace seam
