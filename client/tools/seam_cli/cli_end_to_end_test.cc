// Runs the seam-cli binary against an in-process fake server: exit codes, JSON on stdout,
// and what reaches the server.
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "client/client_lib/tensor_codec.h"
#include "client/client_lib/testing/fake_policy_server.h"
#include "client/tools/seam_cli/cli_json.h"
#include "tests/testing/command_runner.h"

namespace seam {
namespace {

using nlohmann::json;

using CliRun = seam::testing::CommandRun;

CliRun RunCli(const std::string& args) {
  return seam::testing::RunCommand(std::string(SEAM_CLI_PATH) + " " + args);
}

json ParseOutput(const CliRun& run) {
  return json::parse(run.output, nullptr, /*allow_exceptions=*/false);
}

class CliEndToEndTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = testing::FakePolicyServer::Start();
    ASSERT_NE(server_, nullptr);
    char pattern[] = "/tmp/seam_cli_e2e_XXXXXX";
    dir_ = mkdtemp(pattern);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& bytes) {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path, std::ios::binary) << bytes;
    return path;
  }

  std::unique_ptr<testing::FakePolicyServer> server_;
  std::string dir_;
};

TEST_F(CliEndToEndTest, MetadataPrintsJson) {
  const CliRun run = RunCli("metadata --target " + server_->address());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json out = ParseOutput(run);
  ASSERT_FALSE(out.is_discarded()) << run.output;
  EXPECT_EQ(out["model_name"], "fake");
  EXPECT_EQ(out["horizon"], 6);
  EXPECT_EQ(out["default_guidance"], "GUIDANCE_METHOD_SEAM");
}

TEST_F(CliEndToEndTest, HealthExitCodeFollowsTheServingStatus) {
  CliRun run = RunCli("health --target " + server_->address());
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ParseOutput(run)["status"], "SERVING");

  server_->SetServing(false);
  run = RunCli("health --target " + server_->address());
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_EQ(ParseOutput(run)["status"], "NOT_SERVING");
}

TEST_F(CliEndToEndTest, HealthOfAnUnreachableServerIsOne) {
  const std::string dead = [] {
    auto server = testing::FakePolicyServer::Start();
    return server->address();
  }();
  const CliRun run = RunCli("health --deadline-ms 1000 --target " + dead);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("UNREACHABLE"), std::string::npos) << run.output;
}

TEST_F(CliEndToEndTest, InferSendsTheObservationAndPrintsTheChunk) {
  Write("cam.png", std::string("\x89PNG\r\n\x1a\n", 8) + "pixels");
  const std::string observation = Write(
      "obs.json", json{{"prompt", "stack the blocks"},
                       {"state", {0.1, 0.2}},
                       {"images",
                        {{{"camera", "base_0_rgb"}, {"file", "cam.png"}},
                         {{"camera", "left_wrist_0_rgb"}, {"width", 1}, {"height", 1},
                          {"rgb_base64", Base64Encode("abc")}}}}}
                      .dump());
  const std::string tail = Write("tail.json", json{{1, 2}, {3, 4}, {5, 6}}.dump());
  const CliRun run = RunCli("infer --target " + server_->address() + " --observation " +
                         observation + " --method seam --seed 11 --lambda 0.2 --tail " + tail +
                         " --executed 1 --steps 5");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json out = ParseOutput(run);
  ASSERT_FALSE(out.is_discarded()) << run.output;
  EXPECT_EQ(out["chunk_id"], 1);
  EXPECT_EQ(out["seed"], 11);
  EXPECT_EQ(out["shape"], (json{6, 2}));
  EXPECT_EQ(out["actions"].size(), 6u);
  EXPECT_EQ(out["guidance"]["requested"], "seam");
  EXPECT_TRUE(out["timing"].contains("client_round_trip_us"));

  const auto requests = server_->service().infer_requests();
  ASSERT_EQ(requests.size(), 1u);
  const seam::v1::InferRequest& r = requests[0];
  EXPECT_EQ(r.observation().prompt(), "stack the blocks");
  ASSERT_EQ(r.observation().images_size(), 2);
  EXPECT_TRUE(r.observation().images(0).has_encoded());
  EXPECT_TRUE(r.observation().images(1).has_pixels());
  EXPECT_EQ(r.guidance().method(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_DOUBLE_EQ(r.guidance().lambda(), 0.2);
  EXPECT_FALSE(r.guidance().has_window());
  EXPECT_EQ(r.seed(), 11u);
  EXPECT_EQ(r.num_steps(), 5);
  EXPECT_EQ(ShapeOf(r.previous_tail()), (std::vector<int64_t>{2, 2}));
}

TEST_F(CliEndToEndTest, BadInputIsTwoAndRpcFailureIsThree) {
  const std::string bad = Write("bad.json", json{{"prompt", 3}}.dump());
  CliRun run = RunCli("infer --target " + server_->address() + " --observation " + bad);
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("observation.prompt"), std::string::npos) << run.output;

  server_->service().set_infer_handler(
      [](grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse*) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "observation.state: NaN");
      });
  const std::string good = Write("good.json", json{{"prompt", "x"}}.dump());
  run = RunCli("infer --target " + server_->address() + " --observation " + good);
  EXPECT_EQ(run.exit_code, 3) << run.output;
  EXPECT_NE(run.output.find("INVALID_ARGUMENT: observation.state: NaN"), std::string::npos)
      << run.output;

  run = RunCli("");  // no subcommand
  EXPECT_EQ(run.exit_code, 2) << run.output;
  run = RunCli("infer --help");
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.output.find("rgb_base64"), std::string::npos);  // the format is documented
}

}  // namespace
}  // namespace seam
