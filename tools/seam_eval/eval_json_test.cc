#include "tools/seam_eval/eval_json.h"

#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam::eval {
namespace {

using json = nlohmann::ordered_json;

PlannedMethod Planned(const std::string& text, std::vector<std::string> groups) {
  PlannedMethod m;
  m.spec = *ParseMethodSpec(text);
  m.params.kind = m.spec.kind;
  if (m.spec.kind == MethodKind::kSeam) {
    m.params.lambda = m.spec.lambda.value_or(0.1);
    m.params.window = m.spec.window.value_or(20);
    m.params.dims = m.spec.dims.empty() ? "all" : m.spec.dims;
  }
  m.episodes_per_task = 1;
  m.groups = std::move(groups);
  return m;
}

EpisodeRecord Rollout(size_t method, int task, int steps) {
  EpisodeRecord e;
  e.job.method = method;
  e.job.task = task;
  e.job.episode = 0;
  e.job.seeds = PairedSeedsFor(7, task, 0);
  e.outcome = sim::EpisodeStatus::kSuccess;
  e.steps = steps;
  e.positions.push_back({0.5f, -0.25f});
  for (int t = 0; t < steps; ++t) {
    e.actions.push_back({0.01f * static_cast<float>(t), -0.02f, 0.5f});
    e.positions.push_back({0.5f + 0.01f * static_cast<float>(t), -0.25f});
  }
  QueryRecord q;
  q.denoise_us = 1234;
  q.guidance_us = 5;
  q.num_steps = 10;
  q.requested = seam::v1::GUIDANCE_METHOD_SEAM;
  q.applied = seam::v1::GUIDANCE_METHOD_NONE;
  q.skipped_reason = "no previous tail";
  e.queries.push_back(q);
  return e;
}

class EvalJsonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    plan_.methods = {Planned("baseline", {"main", "window"}), Planned("seam:window=4", {"window"})};
    episodes_ = {Rollout(0, 0, 12), Rollout(1, 0, 12), Rollout(0, 1, 3), Rollout(1, 1, 3)};
    for (size_t m = 0; m < plan_.methods.size(); ++m) {
      std::vector<const EpisodeRecord*> mine;
      for (const EpisodeRecord& e : episodes_) {
        if (e.job.method == m) mine.push_back(&e);
      }
      summaries_.push_back(SummarizeMethod(plan_.methods[m].spec.key, ServerGuidanceMethod(plan_.methods[m].spec.kind),
                                           mine, {0, 1}, 10));
    }
    info_.target = "127.0.0.1:1";
    info_.metadata.set_model_name("bifurcation");
    info_.metadata.set_horizon(50);
    info_.metadata.set_state_dim(4);
    (*info_.metadata.mutable_dim_groups())["position"].add_dims(0);
    info_.seed = 7;
    info_.execute_steps = 10;
    info_.num_steps = 10;
    info_.episodes_per_task = 1;
    info_.ablations = {Ablation::kWindow};
    info_.task_indices = {0, 1};
    info_.date = UtcNowIso8601();
    info_.machine = ReadMachineInfo();
    info_.wall_s = 2.0;
  }

  EvalPlan plan_;
  std::vector<EpisodeRecord> episodes_;
  std::vector<MethodSummary> summaries_;
  RunInfo info_;
};

TEST_F(EvalJsonTest, TopLevelHoldsTheRunMetadata) {
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  for (const char* key : {"tool", "date", "target", "model", "machine", "settings", "tasks", "methods", "episodes",
                          "wall_s", "episodes_per_s"}) {
    EXPECT_TRUE(out.contains(key)) << key;
  }
  EXPECT_EQ(out["model"]["name"], "bifurcation");
  EXPECT_EQ(out["model"]["dim_groups"]["position"], json::array({0}));
  EXPECT_EQ(out["settings"]["seed"], 7);
  EXPECT_EQ(out["settings"]["execute_steps"], 10);
  EXPECT_EQ(out["settings"]["ablations"], json({"window"}));
  EXPECT_DOUBLE_EQ(out["episodes_per_s"].get<double>(), 2.0);  // 4 episodes in 2 s
  ASSERT_EQ(out["tasks"].size(), 2u);
  EXPECT_EQ(out["tasks"][1]["label"], "T2");
  EXPECT_EQ(out["tasks"][1]["name"], sim::TaskSuite()[1].name);
  EXPECT_EQ(out["date"].get<std::string>().size(), 20u);  // 2025-01-01T12:00:00Z
}

TEST_F(EvalJsonTest, MethodsCarryTheTableColumnsAndPerTaskRows) {
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  ASSERT_TRUE(out["methods"].contains("baseline"));
  ASSERT_TRUE(out["methods"].contains("seam:window=4"));
  const json& seam = out["methods"]["seam:window=4"];
  for (const char* key :
       {"success_pct", "BJ", "IJ", "CD", "AV_b", "per_task", "timing", "groups", "params", "effective", "failures"}) {
    EXPECT_TRUE(seam.contains(key)) << key;
  }
  EXPECT_EQ(seam["kind"], "seam");
  EXPECT_EQ(seam["params"], json({{"window", 4}}));
  EXPECT_EQ(seam["effective"]["window"], 4);
  EXPECT_EQ(seam["effective"]["dims"], "all");
  EXPECT_EQ(seam["groups"], json({"window"}));
  EXPECT_DOUBLE_EQ(seam["success_pct"].get<double>(), 100.0);
  ASSERT_EQ(seam["per_task"].size(), 2u);
  EXPECT_EQ(seam["per_task"][0]["label"], "T1");
  EXPECT_EQ(seam["per_task"][0]["episodes"], 1);
  EXPECT_TRUE(seam["per_task"][0].contains("BJ"));
  EXPECT_TRUE(seam["per_task"][0].contains("failures"));
  // No relative timing was filled in (no baseline comparison made): null, not 0.
  EXPECT_TRUE(seam["timing"]["d_cost"].is_null());
  // No query was guided, so the medians fall back to all of them.
  EXPECT_DOUBLE_EQ(seam["timing"]["chunk_ms"].get<double>(), 1.234);
  EXPECT_EQ(seam["timing"]["skipped"]["no previous tail"], 2);
}

TEST_F(EvalJsonTest, MethodsKeepThePlanOrder) {
  std::swap(plan_.methods[0], plan_.methods[1]);
  std::swap(summaries_[0], summaries_[1]);
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  std::vector<std::string> keys;
  for (const auto& item : out["methods"].items()) keys.push_back(item.key());
  EXPECT_EQ(keys, (std::vector<std::string>{"seam:window=4", "baseline"}));
}

TEST_F(EvalJsonTest, EveryEpisodeIsListedWithItsTrajectoryAndQueries) {
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  ASSERT_EQ(out["episodes"].size(), 4u);
  const json& e = out["episodes"][0];
  EXPECT_EQ(e["method"], "baseline");
  EXPECT_EQ(e["outcome"], "success");
  EXPECT_EQ(e["sim_seed"].get<uint64_t>(), PairedSeedsFor(7, 0, 0).sim_seed);
  ASSERT_EQ(e["actions"].size(), 12u);
  EXPECT_EQ(e["actions"][0].size(), 3u);
  EXPECT_DOUBLE_EQ(e["actions"][3][0].get<double>(), 0.03);  // rounded from 0.03f
  ASSERT_EQ(e["positions"].size(), 13u);
  ASSERT_EQ(e["queries"].size(), 1u);
  EXPECT_EQ(e["queries"][0]["denoise_us"], 1234);
  EXPECT_EQ(e["queries"][0]["applied"], "baseline");
  EXPECT_EQ(e["queries"][0]["requested"], "seam");
  EXPECT_EQ(e["queries"][0]["skipped_reason"], "no previous tail");
}

TEST_F(EvalJsonTest, MainTrajectoriesDropTheAblationRowsArrays) {
  info_.trajectories = TrajectoryDetail::kMain;
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  ASSERT_EQ(out["episodes"].size(), 4u);
  EXPECT_TRUE(out["episodes"][0].contains("actions"));   // baseline is a main row
  EXPECT_FALSE(out["episodes"][1].contains("actions"));  // seam:window=4 is ablation only
  EXPECT_EQ(out["episodes"][1]["steps"], 12);
  EXPECT_EQ(out["settings"]["trajectories"], "main");
}

TEST_F(EvalJsonTest, AVersionedRunKeysEachRowByVersionAndListsEveryModel) {
  // The fixture's rows at versions 12 and 13, as BuildVersionedPlan lays them out.
  EvalPlan versioned;
  std::vector<MethodSummary> summaries;
  std::vector<EpisodeRecord> episodes;
  for (int64_t version : {12, 13}) {
    for (size_t m = 0; m < plan_.methods.size(); ++m) {
      PlannedMethod method = plan_.methods[m];
      method.spec.key = VersionedKey(method.spec.key, version);
      method.model_version = version;
      versioned.methods.push_back(method);
      MethodSummary summary = summaries_[m];
      summary.key = method.spec.key;
      summary.answered_versions = {{version, 2}};
      summaries.push_back(summary);
    }
    seam::v1::ModelMetadata metadata = info_.metadata;
    metadata.set_version(version);
    versioned.version_metadata[version] = metadata;
  }
  for (const EpisodeRecord& e : episodes_) {
    for (size_t offset : {size_t{0}, plan_.methods.size()}) {
      EpisodeRecord copy = e;
      copy.job.method += offset;
      episodes.push_back(copy);
    }
  }
  info_.model.model_name = "bifurcation";
  info_.model_versions = {12, 13};
  info_.metadata.set_version(12);
  const json out = EvalToJson(info_, versioned, summaries, episodes);

  std::vector<std::string> keys;
  for (const auto& item : out["methods"].items()) keys.push_back(item.key());
  EXPECT_EQ(keys, (std::vector<std::string>{"baseline@v12", "seam:window=4@v12", "baseline@v13", "seam:window=4@v13"}));
  EXPECT_EQ(out["methods"]["seam:window=4@v13"]["model_version"], 13);
  EXPECT_EQ(out["methods"]["seam:window=4@v13"]["answered_versions"], json({{"13", 2}}));
  EXPECT_EQ(out["methods"]["seam:window=4@v13"]["kind"], "seam");
  // Paired: the same episode of the same task under both versions, same seeds.
  std::map<std::string, std::vector<uint64_t>> seeds;
  for (const json& e : out["episodes"]) seeds[e["method"].get<std::string>()].push_back(e["sim_seed"].get<uint64_t>());
  EXPECT_EQ(seeds.at("baseline@v12"), seeds.at("baseline@v13"));
  EXPECT_EQ(seeds.size(), 4u);

  EXPECT_EQ(out["model"]["repository_version"], 12);
  ASSERT_TRUE(out.contains("models"));
  EXPECT_EQ(out["models"]["13"]["repository_version"], 13);
  std::vector<std::string> top;
  for (const auto& item : out.items()) top.push_back(item.key());
  ASSERT_GE(top.size(), 9u);
  EXPECT_EQ(top[7], "model");
  EXPECT_EQ(top[8], "models");  // next to "model"
  EXPECT_EQ(out["settings"]["model_name"], "bifurcation");
  EXPECT_EQ(out["settings"]["model_versions"], json({12, 13}));
  EXPECT_EQ(out["settings"]["model_version"], 0);
  EXPECT_EQ(out["settings"]["version_label"], "");
}

TEST_F(EvalJsonTest, AnUnversionedRunHasNoModelsBlock) {
  const json out = EvalToJson(info_, plan_, summaries_, episodes_);
  EXPECT_FALSE(out.contains("models"));
  EXPECT_EQ(out["settings"]["model_versions"], json::array());
  EXPECT_EQ(out["methods"]["baseline"]["model_version"], 0);
}

TEST(PairedSeedsTest, DependOnTaskEpisodeAndRunSeedOnly) {
  const PairedSeeds a = PairedSeedsFor(1, 2, 3);
  EXPECT_EQ(a.sim_seed, PairedSeedsFor(1, 2, 3).sim_seed);
  EXPECT_EQ(a.chunk_seed, PairedSeedsFor(1, 2, 3).chunk_seed);
  EXPECT_NE(a.sim_seed, a.chunk_seed);
  EXPECT_NE(a.sim_seed, PairedSeedsFor(1, 2, 4).sim_seed);
  EXPECT_NE(a.sim_seed, PairedSeedsFor(1, 3, 3).sim_seed);
  EXPECT_NE(a.sim_seed, PairedSeedsFor(2, 2, 3).sim_seed);
  // Task and episode must not be interchangeable.
  EXPECT_NE(PairedSeedsFor(1, 2, 3).sim_seed, PairedSeedsFor(1, 3, 2).sim_seed);
}

TEST(PlanJobsTest, EpisodeMajorAndEachMethodItsOwnCount) {
  EvalPlan plan;
  plan.methods.resize(2);
  plan.methods[0].episodes_per_task = 2;
  plan.methods[1].episodes_per_task = 1;
  const std::vector<EpisodeJob> jobs = PlanJobs(plan, {4, 0}, 9);
  ASSERT_EQ(jobs.size(), 6u);  // (2 + 1) episodes x 2 tasks
  // Episode 0 of every task and method first; methods of one paired episode together.
  EXPECT_EQ(jobs[0].task, 4);
  EXPECT_EQ(jobs[0].method, 0u);
  EXPECT_EQ(jobs[1].task, 4);
  EXPECT_EQ(jobs[1].method, 1u);
  EXPECT_EQ(jobs[0].seeds.sim_seed, jobs[1].seeds.sim_seed);
  EXPECT_EQ(jobs[0].seeds.chunk_seed, jobs[1].seeds.chunk_seed);
  EXPECT_EQ(jobs[2].task, 0);
  EXPECT_EQ(jobs[4].episode, 1);
  EXPECT_EQ(jobs[4].method, 0u);
  EXPECT_EQ(jobs[5].episode, 1);
  EXPECT_EQ(jobs[5].task, 0);
}

}  // namespace
}  // namespace seam::eval
