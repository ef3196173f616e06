// The real seam-server binary under stress: 4x its sustainable rate, deadlines that expire
// in the queue or mid-loop, faulty startups, and a full session table. Every timing check
// compares two measurements from the same run (a ratio with a wide margin), never an
// absolute number of milliseconds: the machine is shared and noisy.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "seam/v1/policy.grpc.pb.h"
#include "tests/integration/service_fixture.h"
#include "tests/integration/test_data.h"

extern char** environ;

namespace seam {
namespace {

using seam::v1::InferRequest;
using seam::v1::InferResponse;
using testing::BaseRequest;
using testing::Ok;
using testing::ScratchBundle;
using testing::TestDataPath;
using Steady = std::chrono::steady_clock;
using System = std::chrono::system_clock;

double SecondsBetween(Steady::time_point a, Steady::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// One seam-server child on 127.0.0.1 (a port the kernel picks, /metrics off unless the
// flags say otherwise), its stdout and stderr in files of their own.
class ServerChild {
 public:
  explicit ServerChild(const std::string& tag) {
    const std::string base = "/tmp/seam_robustness_" + std::to_string(::getpid()) + "_" + tag;
    port_file_ = base + ".port";
    stdout_file_ = base + ".out";
    stderr_file_ = base + ".err";
  }
  ~ServerChild() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    for (const auto* f : {&port_file_, &stdout_file_, &stderr_file_}) std::remove(f->c_str());
  }
  ServerChild(const ServerChild&) = delete;
  ServerChild& operator=(const ServerChild&) = delete;

  // The flags a serving test starts with, then `extra` (a later flag wins in CLI11).
  std::vector<std::string> ServingFlags(const std::vector<std::string>& extra) const {
    std::vector<std::string> flags = {
        "--model",     TestDataPath("tiny"), "--listen",    "127.0.0.1:0", "--metrics",      "",
        "--port-file", port_file_,           "--log-level", "warn",        "--blas-threads", "1"};
    flags.insert(flags.end(), extra.begin(), extra.end());
    return flags;
  }

  bool Spawn(const std::vector<std::string>& flags) {
    std::remove(port_file_.c_str());
    std::vector<std::string> args = {SEAM_SERVER_BINARY};
    args.insert(args.end(), flags.begin(), flags.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t files;
    posix_spawn_file_actions_init(&files);
    posix_spawn_file_actions_addopen(&files, STDOUT_FILENO, stdout_file_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&files, STDERR_FILENO, stderr_file_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const bool spawned = posix_spawn(&pid_, SEAM_SERVER_BINARY, &files, nullptr, argv.data(), environ) == 0;
    posix_spawn_file_actions_destroy(&files);
    return spawned;
  }

  // The gRPC port once the bundle is loaded and warm (the port file appears), or 0.
  int WaitServing(std::chrono::seconds timeout) {
    const auto until = Steady::now() + timeout;
    while (Steady::now() < until) {
      int port = 0;
      std::ifstream in(port_file_);
      if (in >> port && port > 0) return port;
      if (::waitpid(pid_, nullptr, WNOHANG) == pid_) {
        pid_ = 0;
        return 0;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return 0;
  }

  // The exit code, or -1 when it was killed (by a signal, or by us after `timeout`).
  int WaitExit(std::chrono::seconds timeout) {
    if (pid_ <= 0) return -1;
    const auto until = Steady::now() + timeout;
    int status = 0;
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (Steady::now() > until) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        pid_ = 0;
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    pid_ = 0;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  int Terminate() {
    if (pid_ <= 0) return -1;  // never kill(0, ...): that is our own process group
    ::kill(pid_, SIGTERM);
    return WaitExit(std::chrono::seconds(30));
  }

  // VmRSS from /proc/<pid>/status, KiB; 0 if it cannot be read.
  long RssKiB() const {
    if (pid_ <= 0) return 0;
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    }
    return 0;
  }

  std::string Stdout() const { return ReadFile(stdout_file_); }
  std::string Stderr() const { return ReadFile(stderr_file_); }

 private:
  pid_t pid_ = 0;
  std::string port_file_, stdout_file_, stderr_file_;
};

std::unique_ptr<seam::v1::PolicyService::Stub> StubFor(int port, int caller = 0) {
  // A distinct channel argument per caller gives each its own connection, like robots.
  grpc::ChannelArguments args;
  args.SetInt("seam.test.caller", caller);
  return seam::v1::PolicyService::NewStub(
      grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials(), args));
}

// One asynchronous Infer with the times it was sent and answered.
struct TimedCall {
  grpc::ClientContext context;
  InferRequest request;
  InferResponse response;
  grpc::Status status;
  Steady::time_point sent, received;
  System::time_point sent_wall, deadline, received_wall;
};

// Counts finished calls so the test can wait for all of them.
class Completions {
 public:
  void Done() {
    std::lock_guard<std::mutex> lock(mu_);
    ++done_;
    cv_.notify_all();
  }
  bool WaitFor(int count, std::chrono::seconds timeout) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return done_ >= count; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int done_ = 0;
};

void Launch(seam::v1::PolicyService::Stub& stub, TimedCall& call, System::duration budget, Completions& done) {
  call.sent = Steady::now();
  call.sent_wall = System::now();
  call.deadline = call.sent_wall + budget;
  call.context.set_deadline(call.deadline);
  stub.async()->Infer(&call.context, &call.request, &call.response, [&call, &done](grpc::Status s) {
    call.received = Steady::now();
    call.received_wall = System::now();
    call.status = std::move(s);
    done.Done();
  });
}

// A blocking call, timed by the client.
grpc::Status TimedInfer(seam::v1::PolicyService::Stub& stub, const InferRequest& request, InferResponse* response,
                        double* seconds, std::chrono::seconds budget = std::chrono::seconds(60)) {
  grpc::ClientContext context;
  context.set_deadline(System::now() + budget);
  const auto start = Steady::now();
  grpc::Status s = stub.Infer(&context, request, response);
  *seconds = SecondsBetween(start, Steady::now());
  return s;
}

InferRequest WithSteps(uint64_t seed, int steps) {
  InferRequest r = BaseRequest(seed);
  r.set_num_steps(steps);
  return r;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// ---------------------------------------------------------------- overload

TEST(OverloadTest, FourTimesTheSustainableRateIsShedFastAndTheServerRecovers) {
  constexpr int kSteps = 100;  // long enough that a service time dwarfs scheduling noise
  constexpr int kCallers = 8;
  constexpr double kOverload = 4.0;
  constexpr double kBurstSeconds = 5.0;
  ServerChild server("overload");
  ASSERT_TRUE(server.Spawn(server.ServingFlags({"--queue", "4", "--workers", "1", "--max-batch-size", "1"})));
  const int port = server.WaitServing(std::chrono::seconds(60));
  ASSERT_GT(port, 0) << server.Stdout() << server.Stderr();
  auto stub = StubFor(port);

  // The sustainable rate: one request at a time for about two seconds.
  std::vector<double> service_seconds;
  const auto measure_start = Steady::now();
  while (SecondsBetween(measure_start, Steady::now()) < 2.0 || service_seconds.size() < 5) {
    InferResponse response;
    double seconds = 0;
    ASSERT_TRUE(Ok(TimedInfer(*stub, WithSteps(1, kSteps), &response, &seconds)));
    service_seconds.push_back(seconds);
  }
  const double service = Median(service_seconds);
  const double sustainable_rate =
      static_cast<double>(service_seconds.size()) / SecondsBetween(measure_start, Steady::now());
  const long rss_before = server.RssKiB();
  ASSERT_GT(rss_before, 0);

  // kCallers robots, each on its own connection, together offering 4x that rate. Half the
  // calls allow 8 service times (enough for the queue ahead), half only 1.5 (they may
  // expire in the queue).
  const int total = static_cast<int>(kOverload * sustainable_rate * kBurstSeconds);
  const auto interval = std::chrono::duration<double>(1.0 / (kOverload * sustainable_rate));
  const auto loose = std::chrono::duration_cast<System::duration>(std::chrono::duration<double>(8.0 * service));
  const auto tight = std::chrono::duration_cast<System::duration>(std::chrono::duration<double>(1.5 * service));
  std::vector<std::unique_ptr<TimedCall>> calls;
  for (int i = 0; i < total; ++i) {
    calls.push_back(std::make_unique<TimedCall>());
    calls.back()->request = WithSteps(static_cast<uint64_t>(100 + i), kSteps);
  }
  std::vector<std::unique_ptr<seam::v1::PolicyService::Stub>> stubs;
  for (int c = 0; c < kCallers; ++c) stubs.push_back(StubFor(port, c + 1));
  Completions done;
  const auto burst_start = Steady::now();
  std::vector<std::thread> callers;
  for (int c = 0; c < kCallers; ++c) {
    callers.emplace_back([&, c] {
      for (int i = c; i < total; i += kCallers) {
        std::this_thread::sleep_until(burst_start + std::chrono::duration_cast<Steady::duration>(interval * i));
        Launch(*stubs[static_cast<size_t>(c)], *calls[static_cast<size_t>(i)], i % 2 == 0 ? loose : tight, done);
      }
    });
  }
  for (auto& t : callers) t.join();
  ASSERT_TRUE(done.WaitFor(total, std::chrono::seconds(120)));
  const long rss_after = server.RssKiB();

  int ok = 0, exhausted = 0, expired = 0;
  std::vector<double> exhausted_seconds;
  for (const auto& call : calls) {
    const double latency = SecondsBetween(call->sent, call->received);
    switch (call->status.error_code()) {
      case grpc::StatusCode::OK: {
        ++ok;
        // Never an answer after its deadline: not by the client's clock (a tenth of a
        // service time for the callback to run) and not by the server's own account.
        EXPECT_LE(call->received_wall, call->deadline + std::chrono::duration_cast<System::duration>(
                                                            std::chrono::duration<double>(0.1 * service)));
        EXPECT_LE(static_cast<double>(call->response.timing().total_us()) * 1e-6,
                  std::chrono::duration<double>(call->deadline - call->sent_wall).count());
        EXPECT_EQ(call->response.actions().shape(0), testing::kHorizon);
        break;
      }
      case grpc::StatusCode::RESOURCE_EXHAUSTED:
        ++exhausted;
        exhausted_seconds.push_back(latency);
        EXPECT_NE(call->status.error_message().find("queue"), std::string::npos) << call->status.error_message();
        break;
      case grpc::StatusCode::DEADLINE_EXCEEDED: ++expired; break;
      default: ADD_FAILURE() << "unexpected code " << call->status.error_code() << ": " << call->status.error_message();
    }
  }
  std::cout << "overload: service " << service * 1e3 << " ms, sustainable " << sustainable_rate << "/s, " << total
            << " calls at 4x: " << ok << " OK, " << exhausted << " RESOURCE_EXHAUSTED (median "
            << Median(exhausted_seconds) * 1e3 << " ms, max "
            << (exhausted_seconds.empty() ? 0.0
                                          : *std::max_element(exhausted_seconds.begin(), exhausted_seconds.end())) *
                   1e3
            << " ms), " << expired << " DEADLINE_EXCEEDED; RSS " << rss_before << " -> " << rss_after << " KiB\n";

  // Load is shed: most of what it cannot serve is refused rather than queued.
  EXPECT_GE(exhausted, total / 3);
  // Refusals are immediate: they do not wait for a request to compute. At least 95 % come
  // back sooner than one request's service time (all of them on a quiet machine; on a
  // loaded 2-core one the scheduler alone can hold a single reply that long, which is not
  // the server queueing it), and the median within a quarter of it.
  const auto slow =
      std::count_if(exhausted_seconds.begin(), exhausted_seconds.end(), [service](double s) { return s >= service; });
  EXPECT_LE(static_cast<double>(slow), 0.05 * static_cast<double>(exhausted_seconds.size()))
      << slow << " of " << exhausted_seconds.size() << " RESOURCE_EXHAUSTED replies took a service time or longer";
  EXPECT_LT(Median(exhausted_seconds), 0.25 * service);
  // Goodput does not collapse under overload: about the sustainable rate still completes.
  EXPECT_GE(ok, static_cast<int>(0.4 * sustainable_rate * kBurstSeconds));
  // Memory stays bounded.
  EXPECT_LT(static_cast<double>(rss_after), 1.5 * static_cast<double>(rss_before));

  // Recovery: the queue drained, a serial request is answered without waiting.
  InferResponse after;
  double seconds = 0;
  ASSERT_TRUE(Ok(TimedInfer(*stub, WithSteps(2, kSteps), &after, &seconds)));
  EXPECT_LT(static_cast<double>(after.timing().queue_us()) * 1e-6, 0.5 * service);
  EXPECT_LT(seconds, 3.0 * service);
  EXPECT_EQ(server.Terminate(), 0);
}

// ---------------------------------------------------------------- deadlines

class DeadlineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(server_.Spawn(
        server_.ServingFlags({"--workers", "1", "--max-batch-size", "1", "--max-steps", std::to_string(kLongSteps)})));
    port_ = server_.WaitServing(std::chrono::seconds(60));
    ASSERT_GT(port_, 0) << server_.Stdout() << server_.Stderr();
    stub_ = StubFor(port_);
    // A long request: the sampler's limit of Euler steps, about 1 s here with the tiny bundle.
    InferResponse response;
    ASSERT_TRUE(Ok(TimedInfer(*stub_, WithSteps(1, kLongSteps), &response, &long_seconds_)));
    ASSERT_TRUE(Ok(TimedInfer(*stub_, WithSteps(1, kLongSteps), &response, &long_seconds_)));
    ASSERT_GT(response.timing().denoise_us(), 4 * response.timing().prefix_us()) << "the loop must dominate";
  }
  void TearDown() override { EXPECT_EQ(server_.Terminate(), 0); }

  static constexpr int kLongSteps = 1000;
  ServerChild server_{"deadline"};
  int port_ = 0;
  std::unique_ptr<seam::v1::PolicyService::Stub> stub_;
  double long_seconds_ = 0;
};

// A deadline at a quarter of the request's own compute expires in the denoising loop. The
// worker must drop it there: the next request then waits for nothing, where it would
// otherwise wait out the remaining three quarters of the loop.
// (The loop asks the row's keep_going between steps; without it, measured, the next
// request waited out the whole loop.)
TEST_F(DeadlineTest, DeadlineMidLoopFreesTheWorker) {
  Completions done;
  TimedCall expiring;
  expiring.request = WithSteps(2, kLongSteps);
  Launch(*stub_, expiring,
         std::chrono::duration_cast<System::duration>(std::chrono::duration<double>(0.25 * long_seconds_)), done);
  ASSERT_TRUE(done.WaitFor(1, std::chrono::seconds(60)));
  EXPECT_EQ(expiring.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << expiring.status.error_message();
  EXPECT_FALSE(expiring.response.has_actions());

  InferResponse next;
  double seconds = 0;
  ASSERT_TRUE(Ok(TimedInfer(*stub_, WithSteps(3, 1), &next, &seconds))) << "the worker moved on";
  EXPECT_LT(static_cast<double>(next.timing().queue_us()) * 1e-6, 0.25 * long_seconds_)
      << "the next request waited " << next.timing().queue_us() / 1000 << " ms for a worker; the expired loop takes "
      << long_seconds_ * 1e3 << " ms in all";
}

// B's deadline passes while it waits behind A: it is answered DEADLINE_EXCEEDED without
// compute, so C, queued behind B, waits only for A.
TEST_F(DeadlineTest, DeadlineInTheQueueIsDroppedWithoutCompute) {
  Completions done;
  TimedCall a, b, c;
  a.request = WithSteps(4, kLongSteps);
  b.request = WithSteps(5, kLongSteps);
  c.request = WithSteps(6, 1);
  const auto generous = std::chrono::seconds(60);
  Launch(*stub_, a, generous, done);
  std::this_thread::sleep_for(std::chrono::duration<double>(0.05 * long_seconds_));  // A is on the worker
  Launch(*stub_, b, std::chrono::duration_cast<System::duration>(std::chrono::duration<double>(0.25 * long_seconds_)),
         done);
  Launch(*stub_, c, generous, done);
  ASSERT_TRUE(done.WaitFor(3, std::chrono::seconds(120)));
  EXPECT_TRUE(Ok(a.status));
  EXPECT_EQ(b.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << b.status.error_message();
  EXPECT_LT(SecondsBetween(b.sent, b.received), 0.5 * long_seconds_) << "B is told when its deadline passes";
  ASSERT_TRUE(Ok(c.status));
  // C waited for the rest of A (under one long request), not for B as well (about two).
  EXPECT_LT(static_cast<double>(c.response.timing().queue_us()) * 1e-6, 1.4 * long_seconds_);
  EXPECT_LT(SecondsBetween(c.sent, c.received), 1.5 * long_seconds_);
}

// ---------------------------------------------------------------- startup faults

struct StartupFault {
  const char* name;
  // The flags (the bundle among them) given a scratch copy of the tiny bundle to break.
  std::vector<std::string> (*flags)(const ScratchBundle& scratch);
  const char* message;  // what the output must say
};
void PrintTo(const StartupFault& f, std::ostream* os) { *os << f.name; }

std::vector<std::string> WithModel(const std::string& model, std::vector<std::string> extra = {}) {
  std::vector<std::string> flags = {"--model",   model, "--listen",    "127.0.0.1:0",
                                    "--metrics", "",    "--log-level", "warn"};
  flags.insert(flags.end(), extra.begin(), extra.end());
  return flags;
}

class StartupFaultTest : public ::testing::TestWithParam<StartupFault> {};

// The server exits non-zero, within the time a start takes, saying what is wrong. CLI11's
// flag errors go to stderr; errors found while starting (bundle, config values the bundle
// cannot honour) are logged through spdlog, which writes to stdout, so both are read.
TEST_P(StartupFaultTest, ExitsNonZeroNamingTheProblem) {
  const ScratchBundle scratch("tiny", std::string("fault_") + GetParam().name);
  ServerChild server(GetParam().name);
  ASSERT_TRUE(server.Spawn(GetParam().flags(scratch)));
  const int code = server.WaitExit(std::chrono::seconds(60));
  const std::string output = server.Stdout() + server.Stderr();
  EXPECT_NE(code, 0) << output;
  EXPECT_NE(code, -1) << "it must exit by itself, not hang or crash\n" << output;
  EXPECT_NE(output.find(GetParam().message), std::string::npos) << output;
}

INSTANTIATE_TEST_SUITE_P(
    Faults, StartupFaultTest,
    ::testing::Values(StartupFault{"ExpertChecksumMismatch",
                                   [](const ScratchBundle& s) {
                                     std::string bytes = s.Read("expert.pt");
                                     bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x5a);
                                     s.Write("expert.pt", bytes);
                                     return WithModel(s.path());
                                   },
                                   "expert.pt does not match manifest field 'files.expert.sha256'"},
                      StartupFault{"ManifestNotJson",
                                   [](const ScratchBundle& s) {
                                     s.Write("manifest.json", "{\"format_version\": 1, \"name\": ");
                                     return WithModel(s.path());
                                   },
                                   "manifest.json is not valid JSON"},
                      StartupFault{"ExpertRaisesInTheDryRun",
                                   [](const ScratchBundle&) { return WithModel(TestDataPath("tiny_fault_raise")); },
                                   "injected fault"},
                      StartupFault{"ExpertReturnsTheWrongShape",
                                   [](const ScratchBundle&) { return WithModel(TestDataPath("tiny_fault_shape")); },
                                   "expert.pt returned velocity of shape"},
                      StartupFault{"ExpertOnlyBundle",
                                   [](const ScratchBundle&) { return WithModel(TestDataPath("tiny_expert_only")); },
                                   "needs prefix.pt"},
                      StartupFault{"ZeroBatchSize",
                                   [](const ScratchBundle&) {
                                     return WithModel(TestDataPath("tiny"), {"--max-batch-size", "0"});
                                   },
                                   "--max-batch-size"},
                      StartupFault{"NegativeQueue",
                                   [](const ScratchBundle&) {
                                     return WithModel(TestDataPath("tiny"), {"--queue", "-1"});
                                   },
                                   "--queue"},
                      StartupFault{"UnknownFlag",
                                   [](const ScratchBundle&) {
                                     return WithModel(TestDataPath("tiny"), {"--no-such-flag", "1"});
                                   },
                                   "--no-such-flag"},
                      StartupFault{"TlsKeyWithoutCert",
                                   [](const ScratchBundle& s) {
                                     return WithModel(TestDataPath("tiny"), {"--tls-key", s.file("manifest.json")});
                                   },
                                   "--tls-key was given without --tls-cert"},
                      StartupFault{"MetricsNotHostPort",
                                   [](const ScratchBundle&) {
                                     return std::vector<std::string>{"--model",     TestDataPath("tiny"), "--listen",
                                                                     "127.0.0.1:0", "--metrics",          "nonsense"};
                                   },
                                   "--metrics 'nonsense' is not HOST:PORT"},
                      StartupFault{"WindowPastTheHorizon",
                                   [](const ScratchBundle&) {
                                     return WithModel(TestDataPath("tiny"), {"--window", "51"});
                                   },
                                   "--window must be in [1, 50]"},
                      StartupFault{"DimsListedTwice",
                                   [](const ScratchBundle&) {
                                     return WithModel(TestDataPath("tiny"), {"--dims", "1,1"});
                                   },
                                   "--dims '1,1' lists dim 1 twice"},
                      StartupFault{"ConfigFileValueOutOfRange",
                                   [](const ScratchBundle& s) {
                                     s.Write("server.toml", "max-batch-size = 0\n");
                                     return WithModel(TestDataPath("tiny"), {"--config", s.file("server.toml")});
                                   },
                                   "--max-batch-size"},
                      StartupFault{"ConfigFileMissing",
                                   [](const ScratchBundle& s) {
                                     return WithModel(TestDataPath("tiny"), {"--config", s.file("none.toml")});
                                   },
                                   "none.toml"},
                      StartupFault{"AuthTokenFileMissing",
                                   [](const ScratchBundle& s) {
                                     return WithModel(TestDataPath("tiny"), {"--auth-token-file", s.file("no_token")});
                                   },
                                   "--auth-token-file"}),
    [](const auto& p) { return std::string(p.param.name); });

// A key the server does not know in a --config file is a typo the operator must hear
// about (main.cc: allow_config_extras(false)), not a silently ignored line.
TEST(StartupConfigTest, UnknownConfigKeyIsAStartupError) {
  const ScratchBundle scratch("tiny", "config_extra");
  scratch.Write("server.toml", "max-batch-sise = 4\n");
  ServerChild server("config_extra");
  ASSERT_TRUE(server.Spawn(WithModel(TestDataPath("tiny"), {"--config", scratch.file("server.toml")})));
  const int code = server.WaitExit(std::chrono::seconds(20));
  EXPECT_GT(code, 0) << server.Stdout() << server.Stderr();
  EXPECT_NE((server.Stdout() + server.Stderr()).find("max-batch-sise"), std::string::npos);
}

// Startup errors must reach stderr, where supervisors and `docker logs` users look first:
// the flag parser's and the server's own (a bundle that cannot load), there alone.
TEST(StartupConfigTest, BundleErrorsAreOnStderr) {
  ServerChild server("stderr_bundle");
  ASSERT_TRUE(server.Spawn(WithModel(TestDataPath("no_such_bundle"))));
  EXPECT_GT(server.WaitExit(std::chrono::seconds(30)), 0);
  EXPECT_NE(server.Stderr().find("no_such_bundle"), std::string::npos) << server.Stderr();
  EXPECT_EQ(server.Stdout().find("no_such_bundle"), std::string::npos) << server.Stdout();
}

// Startup errors must reach stderr, where supervisors and `docker logs` users look first.
// CLI11's flag errors do; this checks them there alone.
TEST(StartupConfigTest, FlagErrorsAreOnStderr) {
  ServerChild server("stderr");
  ASSERT_TRUE(server.Spawn(WithModel(TestDataPath("tiny"), {"--queue", "0"})));
  EXPECT_GT(server.WaitExit(std::chrono::seconds(30)), 0);
  EXPECT_NE(server.Stderr().find("--queue"), std::string::npos) << server.Stderr();
}

// ---------------------------------------------------------------- sessions

grpc::Status StartSession(seam::v1::PolicyService::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(System::now() + std::chrono::seconds(10));
  seam::v1::StartSessionRequest request;
  request.set_session_id(id);
  seam::v1::StartSessionResponse response;
  return stub.StartSession(&context, request, &response);
}

InferRequest InSession(const std::string& id, uint64_t chunk_id, int executed, int steps) {
  InferRequest r = WithSteps(7, steps);
  r.mutable_session()->set_session_id(id);
  r.mutable_session()->set_chunk_id(chunk_id);
  r.mutable_session()->set_executed_actions(executed);
  return r;
}

// A table of three with a two-second idle timeout. "busy" is leased by a long request the
// whole time; "old" is idle past the timeout; "recent" was used within it. A new session
// evicts "old" only; the table stays bounded; "busy" keeps its state through it all.
TEST(SessionTableTest, BoundedAndEvictionNeverTakesASessionInUse) {
  constexpr int kIdleSeconds = 2;
  constexpr int kMaxSteps = 1000;
  ServerChild server("sessions");
  ASSERT_TRUE(server.Spawn(
      server.ServingFlags({"--max-sessions", "3", "--session-idle-seconds", std::to_string(kIdleSeconds), "--workers",
                           "2", "--max-batch-size", "1", "--max-steps", std::to_string(kMaxSteps)})));
  const int port = server.WaitServing(std::chrono::seconds(60));
  ASSERT_GT(port, 0) << server.Stdout() << server.Stderr();
  auto stub = StubFor(port);

  // The long request is BID with 64 candidates; its length is calibrated on this machine to
  // about three idle timeouts, so it outlives every check below.
  const auto calibration = [] {
    InferRequest r = WithSteps(8, 10);
    testing::SetTail(r, std::vector<float>(40 * testing::kRealDims, 0.1f), 40);
    r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_BID);
    r.mutable_guidance()->set_num_candidates(64);
    return r;
  }();
  InferResponse calibrated;
  double seconds_per_10_steps = 0;
  ASSERT_TRUE(Ok(TimedInfer(*stub, calibration, &calibrated, &seconds_per_10_steps)));
  const int long_steps = std::clamp(static_cast<int>(10.0 * 3.0 * kIdleSeconds / seconds_per_10_steps), 10, kMaxSteps);

  for (const char* id : {"busy", "old", "recent"}) ASSERT_TRUE(Ok(StartSession(*stub, id))) << id;
  const auto started = Steady::now();
  const grpc::Status full = StartSession(*stub, "extra");
  EXPECT_EQ(full.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << full.error_message();
  EXPECT_NE(full.error_message().find("session table is full"), std::string::npos) << full.error_message();

  // "busy" gets a first chunk, then a long request that holds its lease.
  InferResponse first;
  double seconds = 0;
  ASSERT_TRUE(Ok(TimedInfer(*stub, InSession("busy", 0, 0, 1), &first, &seconds)));
  Completions done;
  TimedCall busy;
  busy.request = InSession("busy", first.chunk_id(), 10, long_steps);
  busy.request.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_BID);
  busy.request.mutable_guidance()->set_num_candidates(64);
  Launch(*stub, busy, std::chrono::seconds(240), done);

  // Concurrent use of the leased session is refused.
  InferResponse refused;
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(TimedInfer(*stub, InSession("busy", first.chunk_id(), 10, 1), &refused, &seconds).error_code(),
            grpc::StatusCode::ABORTED);

  // "recent" is used at 0.6 of the timeout, then a new session is asked for at 1.3 of it:
  // "old" has been idle 1.3 timeouts by then, "recent" 0.7 at most.
  const auto timeout = std::chrono::seconds(kIdleSeconds);
  std::this_thread::sleep_until(started + 0.6 * timeout);
  InferResponse recent_chunk;
  ASSERT_TRUE(Ok(TimedInfer(*stub, InSession("recent", 0, 0, 1), &recent_chunk, &seconds)));
  std::this_thread::sleep_until(started + 1.3 * timeout);
  ASSERT_TRUE(Ok(StartSession(*stub, "new"))) << "\"old\" was idle past the timeout: it is evicted to make room";
  ASSERT_FALSE(done.WaitFor(1, std::chrono::seconds(0))) << "the long request must still hold \"busy\" here";
  const grpc::Status still_full = StartSession(*stub, "extra");
  EXPECT_EQ(still_full.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << "busy (leased), recent and new are all live: " << still_full.error_message();

  InferResponse evicted;
  EXPECT_EQ(TimedInfer(*stub, InSession("old", 0, 0, 1), &evicted, &seconds).error_code(), grpc::StatusCode::NOT_FOUND);
  InferResponse recent_next;
  EXPECT_TRUE(Ok(TimedInfer(*stub, InSession("recent", recent_chunk.chunk_id(), 10, 1), &recent_next, &seconds)));
  EXPECT_FALSE(done.WaitFor(1, std::chrono::seconds(0))) << "\"busy\" was leased through all of the above";

  // The leased session survived: its long request completes, and the next one joins onto it.
  ASSERT_TRUE(done.WaitFor(1, std::chrono::seconds(240)));
  ASSERT_TRUE(Ok(busy.status));
  InferResponse joined;
  ASSERT_TRUE(Ok(TimedInfer(*stub, InSession("busy", busy.response.chunk_id(), 10, 1), &joined, &seconds)));
  EXPECT_EQ(joined.guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM) << joined.guidance().skipped_reason();
  std::cout << "sessions: long request of " << long_steps << " steps took " << SecondsBetween(busy.sent, busy.received)
            << " s\n";
  EXPECT_EQ(server.Terminate(), 0);
}

}  // namespace
}  // namespace seam
