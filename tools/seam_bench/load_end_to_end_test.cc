// `seam-bench load` end to end: the load generator and the real seam-bench binary against
// an in-process seam-server on the tiny test bundle (two concurrency levels, session and
// tail mode over gRPC; levels over the server's openpi endpoint, and the openpi transport
// on its own), plus the binary's exit codes for an unreachable server and bad flags.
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
#include "client/client_lib/tensor_codec.h"
#include "server/engine/engine_loader.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/command_runner.h"
#include "tools/seam_bench/load_generator.h"
#include "tools/seam_bench/openpi_transport.h"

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
    o.openpi.listen = "127.0.0.1:0";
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
  static std::string OpenpiAddress() { return "127.0.0.1:" + std::to_string(server_->openpi_port()); }

  LoadOptions OpenpiOptions() const {
    LoadOptions o;
    o.protocol = LoadProtocol::kOpenpi;
    o.openpi_target = OpenpiAddress();
    o.mix = {{LoadMethod::kSeam, 1.0}};
    o.seed = 5;
    o.image_size = 32;
    o.deadline = std::chrono::milliseconds(20000);
    return o;
  }

  // What a robot sends: an image per camera, the state, the prompt, SEAM and a seed.
  seam::v1::InferRequest Request(uint64_t seed) const {
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    obs->set_prompt("pick up the cup");
    for (int c = 0; c < std::min(3, metadata_.cameras_size()); ++c) {
      std::vector<uint8_t> pixels(16 * 16 * 3);
      for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>(i * 13 + static_cast<size_t>(c));
      auto* image = obs->add_images();
      image->set_camera(metadata_.cameras(c));
      *image->mutable_pixels() = MakeImageTensor(pixels, 16, 16, "pixels").value();
    }
    *obs->mutable_state() = MakeFloatTensor(std::vector<float>(static_cast<size_t>(metadata_.state_dim()), 0.1f),
                                            {metadata_.state_dim()}, "state")
                                .value();
    r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
    r.set_seed(seed);
    return r;
  }

  Result<std::unique_ptr<OpenpiTransport>> ConnectOpenpi(const std::string& query) const {
    OpenpiConnectOptions o;
    o.host = "127.0.0.1";
    o.port = server_->openpi_port();
    o.query = query;
    o.timeout = std::chrono::milliseconds(10000);
    return OpenpiTransport::Connect(o);
  }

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

TEST_F(LoadEndToEndTest, OpenpiLevelsChainOnEachRobotsConnection) {
  // One robot, no warm-up: only the first request of its connection has nothing to join.
  LoadOptions o = OpenpiOptions();
  o.concurrency = {1};
  o.requests_per_level = 5;
  o.warmup = 0;
  Result<std::vector<LevelStats>> levels = RunLoad(*client_, metadata_, o);
  ASSERT_TRUE(levels.ok()) << levels.status().ToString();
  ASSERT_EQ(levels->size(), 1u);
  const LevelStats& one = (*levels)[0];
  EXPECT_EQ(one.requests, 5);
  EXPECT_EQ(one.ok, 5);
  EXPECT_EQ(one.errors, 0);
  ASSERT_EQ(one.methods.size(), 1u);
  EXPECT_EQ(one.methods[0].second.guidance_skipped, 1);

  // Two robots, each warmed up on its own connection: every measured request is joined, to
  // its own robot's previous chunk (a shared session would be joined across robots, and
  // the server would refuse the stale chunk ids).
  o.concurrency = {2};
  o.requests_per_level = 8;
  o.warmup = 1;
  o.mix = {{LoadMethod::kSeam, 0.5}, {LoadMethod::kBaseline, 0.5}};
  levels = RunLoad(*client_, metadata_, o);
  ASSERT_TRUE(levels.ok()) << levels.status().ToString();
  const LevelStats& two = (*levels)[0];
  EXPECT_EQ(two.requests, 8);
  EXPECT_EQ(two.ok, 8);
  EXPECT_EQ(two.warmup_requests, 2);
  EXPECT_EQ(two.warmup_errors, 0);
  ASSERT_EQ(two.status_codes.size(), 1u);
  EXPECT_EQ(two.status_codes[0], (std::pair<std::string, int64_t>{"OK", 8}));
  ASSERT_EQ(two.methods.size(), 2u);
  EXPECT_EQ(two.methods[0].second.requests + two.methods[1].second.requests, 8);
  EXPECT_EQ(two.methods[0].second.guidance_skipped, 0);  // seam, applied
  EXPECT_EQ(two.methods[1].second.guidance_skipped, 0);  // baseline, as asked
  // openpi reports the server's total only.
  EXPECT_GT(two.server.total_ms, 0.0);
  EXPECT_EQ(two.server.prefix_ms, 0.0);
  EXPECT_LE(two.server.total_ms, two.latency.mean_ms);
  EXPECT_GE(two.client_overhead.min_ms, 0.0);
}

TEST_F(LoadEndToEndTest, OpenpiTransportJoinsEachRequestToTheLastChunk) {
  const int k = metadata_.default_execute_steps();
  Result<std::unique_ptr<OpenpiTransport>> transport = ConnectOpenpi("execute=" + std::to_string(k));
  ASSERT_TRUE(transport.ok()) << transport.status().ToString();
  OpenpiTransport& t = **transport;
  EXPECT_EQ(t.server_info().protocol, "openpi");
  EXPECT_EQ(t.server_info().horizon, metadata_.horizon());
  EXPECT_EQ(t.server_info().action_dim, metadata_.real_action_dim());
  EXPECT_EQ(t.server_info().execute_steps, k);

  uint64_t last_chunk = 0;
  std::vector<float> first_actions;
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE("request " + std::to_string(i));
    Result<seam::v1::InferResponse> r = t.Infer(Request(100 + static_cast<uint64_t>(i)), std::chrono::seconds(20));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    Result<std::vector<float>> actions =
        ReadFloatTensor(r->actions(), "actions", {metadata_.horizon(), metadata_.real_action_dim()});
    ASSERT_TRUE(actions.ok()) << actions.status().ToString();
    EXPECT_EQ(r->guidance().requested(), seam::v1::GUIDANCE_METHOD_SEAM);
    if (i == 0) {
      // Nothing sent on this connection yet: the plain policy's chunk, and why.
      EXPECT_EQ(r->guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
      EXPECT_FALSE(r->guidance().skipped_reason().empty());
      first_actions = *actions;
    } else {
      EXPECT_EQ(r->guidance().applied(), seam::v1::GUIDANCE_METHOD_SEAM);
      EXPECT_EQ(r->guidance().skipped_reason(), "");
    }
    EXPECT_GT(r->chunk_id(), last_chunk);
    last_chunk = r->chunk_id();
    EXPECT_GT(r->timing().total_us(), 0);
  }

  // The observation arrived as sent: over gRPC, the same request (nothing to join, the same
  // seed) gives the same chunk.
  Result<seam::v1::InferResponse> grpc = client_->Infer(Request(100), std::chrono::milliseconds(20000));
  ASSERT_TRUE(grpc.ok()) << grpc.status().ToString();
  Result<std::vector<float>> grpc_actions = ReadFloatTensor(grpc->actions(), "actions");
  ASSERT_TRUE(grpc_actions.ok());
  ASSERT_EQ(grpc_actions->size(), first_actions.size());
  for (size_t i = 0; i < first_actions.size(); ++i) EXPECT_NEAR((*grpc_actions)[i], first_actions[i], 1e-5) << i;
}

TEST_F(LoadEndToEndTest, OpenpiBadOptionsFailClearly) {
  // A URI option the server refuses: 400 at the upgrade, naming it.
  for (const std::string query : {"execute=abc", "method=fast"}) {
    Result<std::unique_ptr<OpenpiTransport>> t = ConnectOpenpi(query);
    ASSERT_FALSE(t.ok()) << query;
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument) << t.status().ToString();
    EXPECT_NE(t.status().message().find("HTTP 400"), std::string::npos) << t.status().ToString();
    EXPECT_NE(t.status().message().find(query.substr(0, query.find('='))), std::string::npos) << t.status().ToString();
  }

  // An observation the server refuses: its error text comes back with its code, and the
  // connection is over.
  Result<std::unique_ptr<OpenpiTransport>> t = ConnectOpenpi("");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  seam::v1::InferRequest bad = Request(1);
  *bad.mutable_observation()->mutable_state() = MakeFloatTensor(std::vector<float>{1.0f}, {1}, "state").value();
  Result<seam::v1::InferResponse> r = (*t)->Infer(bad, std::chrono::seconds(20));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().ToString();
  EXPECT_EQ(r.status().message().rfind("observation/state", 0), 0u) << r.status().ToString();
  EXPECT_FALSE((*t)->connected());
  r = (*t)->Infer(Request(2), std::chrono::seconds(20));
  EXPECT_EQ(r.status().code(), StatusCode::kUnavailable) << r.status().ToString();

  // The generator: session mode does not apply, and a robot that cannot connect fails the run.
  LoadOptions o = OpenpiOptions();
  o.requests_per_level = 1;
  o.mode = ChainMode::kSession;
  Status valid = ValidateLoadOptions(o, metadata_);
  EXPECT_EQ(valid.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(valid.message().find("--mode session"), std::string::npos) << valid.ToString();
  o.mode = ChainMode::kTail;
  o.openpi_target = "127.0.0.1:1";
  Result<std::vector<LevelStats>> levels = RunLoad(*client_, metadata_, o);
  ASSERT_FALSE(levels.ok());
  EXPECT_EQ(levels.status().code(), StatusCode::kUnavailable) << levels.status().ToString();
  EXPECT_NE(levels.status().message().find("robot 0"), std::string::npos) << levels.status().ToString();
  o.openpi_target = "";
  EXPECT_EQ(ValidateLoadOptions(o, metadata_).code(), StatusCode::kInvalidArgument);
}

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
  EXPECT_EQ(report["settings"]["protocol"], "grpc");
  EXPECT_TRUE(report["settings"]["openpi_target"].is_null());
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

TEST_F(LoadEndToEndTest, BinaryRunsOverOpenpi) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("seam_load_e2e_openpi_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string json_path = (dir / "load.json").string();
  const seam::testing::CommandRun run =
      RunBench("--target " + Address() + " --protocol openpi --openpi-target " + OpenpiAddress() +
               " --concurrency 2 --requests 4 --warmup 1 --image-size 32 --seed 2 --json " + json_path);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("ws://" + OpenpiAddress()), std::string::npos) << run.output;
  const json report = json::parse(ReadText(json_path), nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(report.is_discarded()) << ReadText(json_path);
  EXPECT_EQ(report["settings"]["protocol"], "openpi");
  EXPECT_EQ(report["settings"]["openpi_target"], OpenpiAddress());
  EXPECT_EQ(report["settings"]["mode"], "connection");
  ASSERT_EQ(report["levels"].size(), 1u);
  const json& l = report["levels"][0];
  EXPECT_EQ(l["status_codes"]["OK"], 4);
  EXPECT_EQ(l["errors"], 0);
  EXPECT_EQ(l["methods"]["seam"]["guidance_skipped"], 0);
  EXPECT_GT(l["server_mean_ms"]["total"].get<double>(), 0.0);
  EXPECT_TRUE(l["client_overhead_percentiles_ms"].contains("p90"));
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
      {"--target 127.0.0.1:1 --protocol openpi", "--protocol openpi needs --openpi-target"},
      {"--target 127.0.0.1:1 --protocol websocket", "--protocol"},
      {"--target 127.0.0.1:1 --protocol openpi --openpi-target nohost", "--openpi-target 'nohost'"},
      {"--target 127.0.0.1:1 --openpi-target 127.0.0.1:2", "--openpi-target is for --protocol openpi"},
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
