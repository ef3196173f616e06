// `seam-bench load` end to end: the load generator and the real seam-bench binary against
// an in-process seam-server on the tiny test bundle (two concurrency levels, session and
// tail mode), plus the binary's exit codes for an unreachable server and bad flags.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "client/client_lib/policy_client.h"
#include "server/engine/engine_loader.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/command_runner.h"
#include "tools/seam_bench/load_generator.h"

namespace seam::load {
namespace {

using nlohmann::json;

class LoadEndToEndTest : public ::testing::Test {
 protected:
  // One server for the suite: loading and warming the bundle is the slow part.
  static void SetUpTestSuite() {
    ServerOptions o;
    o.engine.model_dir = seam::testing::TestDataPath("tiny");
    o.listen = "127.0.0.1:0";
    o.metrics_listen = "";
    Result<std::unique_ptr<SeamServer>> server = SeamServer::Start(o, LoadTorchPolicyEngine);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = std::move(server).value().release();
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) server_->Drain(std::chrono::milliseconds(1000));
    delete server_;
    server_ = nullptr;
  }

  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    PolicyClientOptions options;
    options.targets = {Address()};
    options.retry.max_retries = 0;
    Result<std::unique_ptr<PolicyClient>> client = PolicyClient::Create(options);
    ASSERT_TRUE(client.ok()) << client.status().ToString();
    client_ = std::move(client).value();
    Result<seam::v1::ModelMetadata> metadata = client_->GetMetadata();
    ASSERT_TRUE(metadata.ok()) << metadata.status().ToString();
    metadata_ = *metadata;
  }

  static std::string Address() { return "127.0.0.1:" + std::to_string(server_->port()); }

  // Two levels (1 and 2 robots), 6 measured requests each after one warm-up per robot,
  // half SEAM and half baseline.
  void RunTwoLevels(ChainMode mode) {
    LoadOptions o;
    o.concurrency = {1, 2};
    o.requests_per_level = 6;
    o.warmup = 1;
    o.mode = mode;
    o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBaseline, 0.5}};
    o.seed = 3;
    o.deadline = std::chrono::milliseconds(20000);
    Result<std::vector<LevelStats>> levels = RunLoad(*client_, metadata_, o);
    ASSERT_TRUE(levels.ok()) << levels.status().ToString();
    ASSERT_EQ(levels->size(), 2u);
    for (size_t i = 0; i < levels->size(); ++i) {
      const LevelStats& l = (*levels)[i];
      SCOPED_TRACE("concurrency " + std::to_string(l.concurrency));
      EXPECT_EQ(l.concurrency, o.concurrency[i]);
      // Every request succeeds, and the counts add up.
      EXPECT_EQ(l.requests, 6);
      EXPECT_EQ(l.ok, 6);
      EXPECT_EQ(l.errors, 0);
      EXPECT_EQ(l.warmup_requests, l.concurrency);
      EXPECT_EQ(l.warmup_errors, 0);
      ASSERT_EQ(l.status_codes.size(), 1u);
      EXPECT_EQ(l.status_codes[0], (std::pair<std::string, int64_t>{"OK", 6}));
      ASSERT_EQ(l.methods.size(), 2u);
      EXPECT_EQ(l.methods[0].first, "seam");
      EXPECT_EQ(l.methods[1].first, "baseline");
      EXPECT_EQ(l.methods[0].second.requests + l.methods[1].second.requests, l.requests);
      EXPECT_EQ(l.methods[0].second.ok + l.methods[1].second.ok, l.ok);
      // After a warm-up request every robot has a previous chunk: SEAM is applied.
      EXPECT_EQ(l.methods[0].second.guidance_skipped, 0);
      // Throughput and ordered percentiles.
      EXPECT_GT(l.wall_s, 0.0);
      EXPECT_GT(l.throughput_rps, 0.0);
      EXPECT_DOUBLE_EQ(l.throughput_rps, static_cast<double>(l.ok) / l.wall_s);
      EXPECT_EQ(l.latency.count, 6);
      EXPECT_GT(l.latency.min_ms, 0.0);
      EXPECT_LE(l.latency.min_ms, l.latency.p50_ms);
      EXPECT_LE(l.latency.p50_ms, l.latency.p90_ms);
      EXPECT_LE(l.latency.p90_ms, l.latency.p95_ms);
      EXPECT_LE(l.latency.p95_ms, l.latency.p99_ms);
      EXPECT_LE(l.latency.p99_ms, l.latency.max_ms);
      EXPECT_GE(l.latency.mean_ms, l.latency.min_ms);
      EXPECT_LE(l.latency.mean_ms, l.latency.max_ms);
      // The server's own breakdown, averaged from the replies.
      EXPECT_GT(l.server.preprocess_ms, 0.0);
      EXPECT_GT(l.server.prefix_ms, 0.0);
      EXPECT_GT(l.server.denoise_ms, 0.0);
      EXPECT_GT(l.server.total_ms, 0.0);
      EXPECT_GE(l.server.queue_ms, 0.0);
      EXPECT_GE(l.server.total_ms, l.server.prefix_ms + l.server.denoise_ms);
      EXPECT_LE(l.server.total_ms, l.latency.mean_ms);  // the client sees the server's time and more
    }
  }

  static SeamServer* server_;
  std::unique_ptr<PolicyClient> client_;
  seam::v1::ModelMetadata metadata_;
};

SeamServer* LoadEndToEndTest::server_ = nullptr;

TEST_F(LoadEndToEndTest, SessionModeTwoLevels) { RunTwoLevels(ChainMode::kSession); }

TEST_F(LoadEndToEndTest, TailModeTwoLevels) { RunTwoLevels(ChainMode::kTail); }

seam::testing::CommandRun RunBench(const std::string& args) {
  return seam::testing::RunCommand(std::string(SEAM_BENCH_PATH) + " load " + args);
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_F(LoadEndToEndTest, BinaryPrintsTheTableAndWritesJsonAndCsv) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("seam_load_e2e_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string json_path = (dir / "load.json").string();
  const std::string csv_path = (dir / "load.csv").string();
  const seam::testing::CommandRun run = RunBench("--target " + Address() +
                                                 " --concurrency 1,2 --requests 4 --warmup 1 --mode session "
                                                 "--mix seam=0.5,baseline=0.5 --execute-steps 5 --seed 1 --json " +
                                                 json_path + " --csv " + csv_path);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("| concurrency |"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("[load 2/2 c=2]"), std::string::npos) << run.output;  // progress line

  const json report = json::parse(ReadText(json_path), nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(report.is_discarded()) << ReadText(json_path);
  EXPECT_EQ(report["benchmark"], "load");
  EXPECT_EQ(report["settings"]["mode"], "session");
  EXPECT_EQ(report["settings"]["execute_steps"], 5);
  EXPECT_EQ(report["settings"]["requests_per_level"], 4);
  EXPECT_EQ(report["settings"]["targets"], json::array({Address()}));
  EXPECT_EQ(report["settings"]["mix"]["seam"], 0.5);
  EXPECT_EQ(report["model"]["config"], "tiny");
  EXPECT_TRUE(report["machine"].contains("cpu"));
  ASSERT_EQ(report["levels"].size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const json& l = report["levels"][i];
    EXPECT_EQ(l["concurrency"], i + 1);
    EXPECT_EQ(l["requests"], 4);
    EXPECT_EQ(l["errors"], 0);
    EXPECT_EQ(l["status_codes"]["OK"], 4);
    EXPECT_GT(l["throughput_rps"].get<double>(), 0.0);
    EXPECT_LE(l["p50_ms"].get<double>(), l["p99_ms"].get<double>());
    EXPECT_GT(l["server_mean_ms"]["total"].get<double>(), 0.0);
  }
  const std::string csv = ReadText(csv_path);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3);  // header + 2 levels
  EXPECT_EQ(csv.rfind("concurrency,", 0), 0u);
  std::filesystem::remove_all(dir);
}

TEST(LoadCommandTest, UnreachableServerExitsOneWithAClearMessage) {
  // Port 1 on loopback: nothing listens there.
  const seam::testing::CommandRun run =
      RunBench("--target 127.0.0.1:1 --concurrency 1 --requests 1 --deadline-ms 3000");
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("cannot reach seam-server at 127.0.0.1:1"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("UNAVAILABLE"), std::string::npos) << run.output;
}

TEST(LoadCommandTest, BadFlagsExitTwo) {
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"--target 127.0.0.1:1 --mix seam=0.5,baseline=0.4", "sum to 0.9"},
      {"--target 127.0.0.1:1 --mix seam=0.5,fast=0.5", "unknown method 'fast'"},
      {"--target 127.0.0.1:1 --concurrency 0", "--concurrency '0'"},
      {"--target 127.0.0.1:1 --mode stateless", "--mode"},
      {"--target 127.0.0.1:1 --requests 5 --duration 3", "excludes"},
      {"--target 127.0.0.1:1 --bogus", "bogus"},
      {"--concurrency 1", "--target is required"},
  };
  for (const Case& c : cases) {
    const seam::testing::CommandRun run = RunBench(c.args);
    EXPECT_EQ(run.exit_code, 2) << c.args << "\n" << run.output;
    EXPECT_NE(run.output.find(c.message), std::string::npos) << c.args << "\n" << run.output;
  }
  EXPECT_EQ(RunBench("--help").exit_code, 0);
}

}  // namespace
}  // namespace seam::load
