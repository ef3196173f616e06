// Runs the real seam-eval binary: against an in-process seam-server on the committed
// bifurcation bundle (closed loop, paired seeds, the JSON), and against a fake server for
// the checks made before any rollout (metadata, methods).
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "client/client_lib/testing/fake_policy_server.h"
#include "tools/sim/bifurcation_sim.h"
#include "server/engine/engine_loader.h"
#include "server/service/seam_server.h"
#include "tests/testing/command_runner.h"

namespace seam {
namespace {

using nlohmann::json;

using EvalRun = seam::testing::CommandRun;

EvalRun RunEval(const std::string& args) { return seam::testing::RunCommand(std::string(SEAM_EVAL_PATH) + " " + args); }

std::string TempDir() {
  char pattern[] = "/tmp/seam_eval_e2e_XXXXXX";
  const char* dir = mkdtemp(pattern);
  return dir != nullptr ? dir : "/tmp";
}

// Metadata of a server whose model fits the simulator, offering baseline and SEAM.
seam::v1::ModelMetadata SimMetadata() {
  seam::v1::ModelMetadata m;
  m.set_model_name("fake-bifurcation");
  m.set_horizon(50);
  m.set_action_dim(32);
  m.set_real_action_dim(sim::kActionDim);
  m.set_state_dim(sim::kStateDim);
  m.set_default_num_steps(10);
  m.set_default_execute_steps(10);
  m.add_cameras("base_0_rgb");
  m.set_image_size(64);
  m.add_guidance_methods()->set_name("baseline");
  seam::v1::GuidanceDefaults* seam = m.add_guidance_methods();
  seam->set_name("seam");
  seam->set_lambda(0.1);
  seam->set_window(20);
  seam->set_dims("all");
  return m;
}

class EvalChecksTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = testing::FakePolicyServer::Start();
    ASSERT_NE(server_, nullptr);
  }
  std::unique_ptr<testing::FakePolicyServer> server_;
};

TEST_F(EvalChecksTest, AModelThatDoesNotFitTheSimulatorIsRefused) {
  seam::v1::ModelMetadata m = SimMetadata();
  m.set_state_dim(8);
  server_->service().set_metadata(m);
  EvalRun run = RunEval("--target " + server_->address() + " --episodes-per-task 1");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("state_dim = 8"), std::string::npos) << run.output;

  m = SimMetadata();
  m.set_real_action_dim(7);
  server_->service().set_metadata(m);
  run = RunEval("--target " + server_->address() + " --episodes-per-task 1");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("real_action_dim = 7"), std::string::npos) << run.output;
  EXPECT_EQ(server_->service().infer_calls(), 0);
}

TEST_F(EvalChecksTest, ATopViewForAModelWithoutCamerasIsRefusedBeforeAnyRollout) {
  seam::v1::ModelMetadata m = SimMetadata();
  m.clear_cameras();
  server_->service().set_metadata(m);
  EvalRun run = RunEval("--target " + server_->address() + " --episodes-per-task 1");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("--camera none"), std::string::npos) << run.output;
  EXPECT_EQ(server_->service().infer_calls(), 0);
  run = RunEval("--target " + server_->address() + " --episodes-per-task 1 --camera wrist");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("'wrist'"), std::string::npos) << run.output;
}

TEST_F(EvalChecksTest, AMethodTheServerDoesNotOfferIsRefusedBeforeAnyRollout) {
  server_->service().set_metadata(SimMetadata());
  const EvalRun run = RunEval("--target " + server_->address() + " --methods baseline,rtc --episodes-per-task 1");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("'rtc'"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("baseline, seam"), std::string::npos) << run.output;
  EXPECT_EQ(server_->service().infer_calls(), 0);
}

TEST_F(EvalChecksTest, BadFlagsNameTheBadToken) {
  server_->service().set_metadata(SimMetadata());
  EvalRun run = RunEval("--target " + server_->address() + " --methods baseline,seam:lambda=2");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("'lambda=2'"), std::string::npos) << run.output;
  run = RunEval("--target " + server_->address() + " --tasks T1,T99");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("T99"), std::string::npos) << run.output;
  run = RunEval("--target " + server_->address() + " --ablations lambda");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("'lambda'"), std::string::npos) << run.output;
  run = RunEval("--help");
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.output.find("dims=D"), std::string::npos) << run.output;  // grammar documented
  EXPECT_EQ(server_->service().infer_calls(), 0);
}

TEST_F(EvalChecksTest, AFailingServerFailsTheRunWithTheRpcError) {
  server_->service().set_metadata(SimMetadata());
  server_->service().set_infer_handler(
      [](grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse*) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "observation.state: NaN");
      });
  const std::string dir = TempDir();
  const EvalRun run =
      RunEval("--target " + server_->address() +
              " --methods baseline --tasks T1 --episodes-per-task 1 --quiet --json " + dir + "/out.json");
  EXPECT_EQ(run.exit_code, 3) << run.output;
  EXPECT_NE(run.output.find("INVALID_ARGUMENT: "), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("observation.state: NaN"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("method 'baseline', task T1"), std::string::npos) << run.output;
  std::filesystem::remove_all(dir);
}

// The closed loop through a real server on the trained bundle.
class EvalClosedLoopTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // SEAM_EVAL_TEST_BUNDLE points the test at another sim-compatible bundle (development).
    const char* override_bundle = std::getenv("SEAM_EVAL_TEST_BUNDLE");
    const std::string bundle = override_bundle != nullptr ? override_bundle : SEAM_BIFURCATION_BUNDLE;
    ASSERT_TRUE(std::filesystem::exists(bundle + "/manifest.json"))
        << "no bundle at " << bundle << " (the trained bundle is committed; see scripts/train_bifurcation.sh)";
    ServerOptions o;
    o.engine.model_dir = bundle;
    o.listen = "127.0.0.1:0";
    o.metrics_listen = "";
    o.service.workers = 2;
    // Batched rows agree with solo rows only to float rounding (which partners share a
    // batch changes the BLAS kernels), and closed loop amplifies that; these tests compare
    // episodes exactly, so each request runs alone.
    o.service.batching.max_batch_size = 1;
    auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = std::move(server).value();
    dir_ = TempDir();
  }
  void TearDown() override {
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  std::string target() const { return "127.0.0.1:" + std::to_string(server_->port()); }

  std::unique_ptr<SeamServer> server_;
  std::string dir_;
};

json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return json::parse(in, nullptr, /*allow_exceptions=*/false);
}

TEST_F(EvalClosedLoopTest, PairedEpisodesThroughTheServerAreRecordedInFull) {
  const std::string path = dir_ + "/eval.json";
  const EvalRun run = RunEval("--target " + target() +
                              " --methods baseline,seam,act-te --tasks T1,T6 --episodes-per-task 1"
                              " --parallel 3 --seed 5 --quiet --json " +
                              path);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("Success per task"), std::string::npos) << run.output;
  const json out = ReadJson(path);
  ASSERT_FALSE(out.is_discarded());
  EXPECT_EQ(out["model"]["state_dim"], sim::kStateDim);
  EXPECT_EQ(out["settings"]["execute_steps"], 10);
  ASSERT_EQ(out["episodes"].size(), 3u * 2u);
  for (const char* key : {"baseline", "seam", "act-te"}) {
    const json& m = out["methods"][key];
    ASSERT_TRUE(m.is_object()) << key;
    EXPECT_EQ(m["episodes"], 2) << key;
    ASSERT_EQ(m["per_task"].size(), 2u) << key;
    EXPECT_EQ(m["per_task"][1]["label"], "T6") << key;
    EXPECT_GT(m["timing"]["chunk_ms"].get<double>(), 0.0) << key;
    EXPECT_GT(m["BJ"].get<double>() + m["IJ"].get<double>(), 0.0) << key;
  }
  EXPECT_DOUBLE_EQ(out["methods"]["baseline"]["timing"]["d_cost"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(out["methods"]["act-te"]["timing"]["queries_per_step"].get<double>(), 1.0);
  EXPECT_NEAR(out["methods"]["seam"]["timing"]["queries_per_step"].get<double>(), 0.1, 0.02);

  // Index the episodes by (task, episode) per method.
  std::map<std::string, std::map<std::pair<int, int>, json>> by_method;
  for (const json& e : out["episodes"]) {
    by_method[e["method"]][{e["task"].get<int>(), e["episode"].get<int>()}] = e;
    const int steps = e["steps"];
    ASSERT_EQ(e["actions"].size(), static_cast<size_t>(steps));
    ASSERT_EQ(e["positions"].size(), static_cast<size_t>(steps) + 1);
    EXPECT_NE(e["outcome"], "running");
    ASSERT_FALSE(e["queries"].empty());
  }
  // Every chunk row arrives in robot units: the first executed row of each chunk is of the
  // same size as the others (a server that unnormalized only row 0 once sent rows 1..H−1
  // in the model's normalized units, ~30x larger here).
  double first_rows = 0.0, other_rows = 0.0;
  int first_count = 0, other_count = 0;
  for (const auto& [pair, base] : by_method["baseline"]) {
    for (size_t t = 0; t < base["actions"].size(); ++t) {
      const double dx = base["actions"][t][0], dy = base["actions"][t][1];
      const double size = std::hypot(dx, dy);
      if (t % 10 == 0) {
        first_rows += size;
        ++first_count;
      } else {
        other_rows += size;
        ++other_count;
      }
    }
  }
  ASSERT_GT(first_count, 0);
  ASSERT_GT(other_count, 0);
  const double ratio = (other_rows / other_count) / std::max(first_rows / first_count, 1e-9);
  EXPECT_GT(ratio, 1.0 / 3.0);
  EXPECT_LT(ratio, 3.0);

  for (const auto& [pair, base] : by_method["baseline"]) {
    const json& seam = by_method["seam"][pair];
    const json& act = by_method["act-te"][pair];
    // Paired: the same start and seeds under every method.
    EXPECT_EQ(base["sim_seed"], seam["sim_seed"]);
    EXPECT_EQ(base["chunk_seed"], act["chunk_seed"]);
    EXPECT_EQ(base["positions"][0], seam["positions"][0]);
    EXPECT_EQ(base["positions"][0], act["positions"][0]);
    // The first chunk has no tail to join, so SEAM is skipped and both methods execute the
    // same K actions from the same noise; the next chunk is where they part.
    EXPECT_EQ(seam["queries"][0]["applied"], "baseline");
    EXPECT_FALSE(seam["queries"][0]["skipped_reason"].get<std::string>().empty());
    const size_t first_chunk = std::min({size_t{10}, base["actions"].size(), seam["actions"].size()});
    for (size_t t = 0; t < first_chunk; ++t) {
      EXPECT_EQ(base["actions"][t], seam["actions"][t]) << "step " << t;
    }
    // ACT's first action is the first prediction's row 0: the same first query.
    EXPECT_EQ(base["actions"][0], act["actions"][0]);
    if (seam["queries"].size() > 1) {
      EXPECT_EQ(seam["queries"][1]["applied"], "seam");
      EXPECT_EQ(seam["queries"][1]["step"], 10);
    }
  }
}

TEST_F(EvalClosedLoopTest, TheSameSeedGivesTheSameEpisodes) {
  const std::string args = "--target " + target() +
                           " --methods seam --tasks T2 --episodes-per-task 2 --parallel 2 --quiet"
                           " --seed 3 --json ";
  ASSERT_EQ(RunEval(args + dir_ + "/a.json").exit_code, 0);
  ASSERT_EQ(RunEval(args + dir_ + "/b.json").exit_code, 0);
  const json a = ReadJson(dir_ + "/a.json");
  const json b = ReadJson(dir_ + "/b.json");
  ASSERT_EQ(a["episodes"].size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(a["episodes"][i]["actions"], b["episodes"][i]["actions"]);
    EXPECT_EQ(a["episodes"][i]["outcome"], b["episodes"][i]["outcome"]);
  }
  EXPECT_NE(a["episodes"][0]["actions"], a["episodes"][1]["actions"]);
}

}  // namespace
}  // namespace seam
