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

#include "client/client_lib/default_observation.h"
#include "client/client_lib/tensor_codec.h"
#include "client/client_lib/testing/fake_policy_server.h"
#include "client/seam_cli/cli_json.h"
#include "tests/testing/command_runner.h"

namespace seam {
namespace {

using nlohmann::json;

using CliRun = seam::testing::CommandRun;

CliRun RunCli(const std::string& args) { return seam::testing::RunCommand(std::string(SEAM_CLI_PATH) + " " + args); }

json ParseOutput(const CliRun& run) { return json::parse(run.output, nullptr, /*allow_exceptions=*/false); }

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
  const std::string observation =
      Write("obs.json",
            json{{"prompt", "stack the blocks"},
                 {"state", {0.1, 0.2}},
                 {"images",
                  {{{"camera", "base_0_rgb"}, {"file", "cam.png"}},
                   {{"camera", "left_wrist_0_rgb"}, {"width", 1}, {"height", 1}, {"rgb_base64", Base64Encode("abc")}}}}}
                .dump());
  const std::string tail = Write("tail.json", json{{1, 2}, {3, 4}, {5, 6}}.dump());
  const CliRun run = RunCli("infer --target " + server_->address() + " --observation " + observation +
                            " --method seam --seed 11 --lambda 0.2 --tail " + tail + " --executed 1 --steps 5");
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

TEST_F(CliEndToEndTest, InferWithoutAnObservationBuildsOneFromTheMetadata) {
  seam::v1::ModelMetadata m = server_->service().metadata();
  m.set_image_size(16);
  m.add_example_prompts("reach past pillar");
  m.add_example_prompts("carry past block");
  server_->service().set_metadata(m);
  CliRun run = RunCli("infer --target " + server_->address() + " --method baseline");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ParseOutput(run)["shape"], (json{6, 2}));
  auto requests = server_->service().infer_requests();
  ASSERT_EQ(requests.size(), 1u);
  const seam::v1::Observation& obs = requests[0].observation();
  EXPECT_EQ(obs.prompt(), "reach past pillar");
  ASSERT_EQ(obs.images_size(), m.cameras_size());
  for (int c = 0; c < obs.images_size(); ++c) {
    EXPECT_EQ(obs.images(c).camera(), m.cameras(c));
    EXPECT_EQ(ShapeOf(obs.images(c).pixels()), (std::vector<int64_t>{16, 16, 3}));
  }
  EXPECT_EQ(ShapeOf(obs.state()), (std::vector<int64_t>{m.state_dim()}));

  // --prompt replaces it; a model listing no prompts gets the short fallback.
  m.clear_example_prompts();
  server_->service().set_metadata(m);
  run = RunCli("infer --target " + server_->address());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  run = RunCli("infer --target " + server_->address() + " --prompt 'stack the blocks'");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  requests = server_->service().infer_requests();
  ASSERT_EQ(requests.size(), 3u);
  EXPECT_EQ(requests[1].observation().prompt(), kFallbackPrompt);
  EXPECT_EQ(requests[2].observation().prompt(), "stack the blocks");
}

TEST_F(CliEndToEndTest, InferAndMetadataNameTheModel) {
  server_->service().set_infer_handler(
      [this](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        grpc::Status status = server_->service().DefaultInfer(r, out);
        out->set_model_name(r.model_name());
        out->set_model_version(r.model_version());
        return status;
      });
  const std::string observation = Write("obs.json", json{{"prompt", "x"}}.dump());
  CliRun run = RunCli("infer --target " + server_->address() + " --observation " + observation +
                      " --model-name bifurcation --model-version 13");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json out = ParseOutput(run);
  EXPECT_EQ(out["model_name"], "bifurcation");
  EXPECT_EQ(out["model_version"], 13);
  run = RunCli("infer --target " + server_->address() + " --observation " + observation + " --version-label canary");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const auto requests = server_->service().infer_requests();
  ASSERT_EQ(requests.size(), 2u);
  EXPECT_EQ(requests[0].model_name(), "bifurcation");
  EXPECT_EQ(requests[0].model_version(), 13);
  EXPECT_EQ(requests[1].model_name(), "");
  EXPECT_EQ(requests[1].version_label(), "canary");

  run = RunCli("metadata --target " + server_->address() + " --model-name bifurcation --version-label stable");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const auto metadata_requests = server_->service().metadata_requests();
  ASSERT_EQ(metadata_requests.size(), 1u);
  EXPECT_EQ(metadata_requests[0].model_name(), "bifurcation");
  EXPECT_EQ(metadata_requests[0].version_label(), "stable");

  // A version and a label together are bad usage, refused before any call.
  run = RunCli("metadata --target " + server_->address() + " --model-version 2 --version-label stable");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  run = RunCli("infer --target " + server_->address() + " --observation " + observation + " --model-version -1");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_EQ(server_->service().metadata_calls(), 1);
  EXPECT_EQ(server_->service().infer_calls(), 2);
}

// The fake serves PolicyService only, as seam-server does without --model-control: every
// models command reaches it, and its refusal comes back as the code, the message and exit 3.
TEST_F(CliEndToEndTest, ModelsCommandsReportTheServersRefusal) {
  const std::string target = " --target " + server_->address();
  for (const std::string& command :
       {"models list" + target, "models list --model bifurcation" + target, "models load bifurcation" + target,
        "models load bifurcation --version 13 --wait-s 5" + target, "models unload bifurcation --version 12" + target,
        "models label bifurcation canary --version 13" + target, "models reload" + target}) {
    const CliRun run = RunCli(command);
    EXPECT_EQ(run.exit_code, 3) << command << "\n" << run.output;
    EXPECT_NE(run.output.find("seam-cli: UNIMPLEMENTED: "), std::string::npos) << command << "\n" << run.output;
    EXPECT_NE(run.output.find("--model-control"), std::string::npos) << command << "\n" << run.output;
  }
}

TEST_F(CliEndToEndTest, ModelsUsageErrorsAreTwo) {
  const std::string target = " --target " + server_->address();
  const std::vector<std::string> commands = {
      "models" + target,
      "models unload bifurcation" + target,              // --version is required
      "models unload bifurcation --version 0" + target,  // and positive
      "models label bifurcation" + target,
      "models label bifurcation canary" + target,
      "models load" + target,
      "models list" + target + target,  // one server only
  };
  for (const std::string& command : commands) {
    const CliRun run = RunCli(command);
    EXPECT_EQ(run.exit_code, 2) << command << "\n" << run.output;
  }
  const CliRun help = RunCli("models --help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.output.find("--version 0 removes it"), std::string::npos) << help.output;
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
  EXPECT_NE(run.output.find("INVALID_ARGUMENT: observation.state: NaN"), std::string::npos) << run.output;

  run = RunCli("");  // no subcommand
  EXPECT_EQ(run.exit_code, 2) << run.output;
  run = RunCli("infer --help");
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.output.find("rgb_base64"), std::string::npos);  // the format is documented
}

}  // namespace
}  // namespace seam
