#include "tools/sim/demo_file.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tools/sim/demo_svg.h"

namespace seam::sim {
namespace {

using nlohmann::json;

// The documented mixer, written out independently of the implementation.
uint64_t ReferenceSplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

std::vector<const TaskSpec*> Tasks(std::initializer_list<const char*> labels) {
  std::vector<const TaskSpec*> tasks;
  for (const char* label : labels) tasks.push_back(FindTask(label).value());
  return tasks;
}

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/seam_demo_file_test_" + name; }

TEST(SimDemoEpisodeSeedTest, IsTheDocumentedSplitMixChainAndDistinctPerEpisode) {
  EXPECT_EQ(ReferenceSplitMix64(0), 0xe220a8397b1dcdafULL);  // SplitMix64's published first output
  EXPECT_EQ(DemoEpisodeSeed(1, 2, 3), ReferenceSplitMix64(ReferenceSplitMix64(ReferenceSplitMix64(1) + 2) + 3));
  std::set<uint64_t> seeds;
  for (int task = 0; task < 10; ++task) {
    for (int episode = 0; episode < 300; ++episode) seeds.insert(DemoEpisodeSeed(1, task, episode));
  }
  EXPECT_EQ(seeds.size(), 3000u);
  EXPECT_NE(DemoEpisodeSeed(1, 0, 0), DemoEpisodeSeed(2, 0, 0));
}

TEST(SimGenerateDemoSetTest, PlansEachTaskWithDerivedSeedsAndReportsProgress) {
  int calls = 0;
  const DemoSet demos = GenerateDemoSet(7, 3, Tasks({"T2", "T5"}), PlannerOptions{}, [&](const TaskSpec&, int done) {
    ++calls;
    EXPECT_GE(done, 1);
    EXPECT_LE(done, 3);
  });
  EXPECT_EQ(calls, 6);
  ASSERT_EQ(demos.tasks.size(), 2u);
  EXPECT_EQ(demos.tasks[0].index, 1);
  EXPECT_EQ(demos.tasks[1].name, TaskSuite()[4].name);
  EXPECT_EQ(demos.tasks[1].kind, TaskKind::kPickPlace);
  ASSERT_EQ(demos.episodes.size(), 6u);
  for (int i = 0; i < 6; ++i) {
    const Demonstration& demo = demos.episodes[i];
    const int task = i < 3 ? 1 : 4;
    EXPECT_EQ(demo.task, task);
    EXPECT_EQ(demo.seed, DemoEpisodeSeed(7, task, i % 3));
    const Demonstration direct = PlanDemonstration(TaskSuite()[task], demo.seed);
    EXPECT_EQ(demo.actions, direct.actions);
    EXPECT_EQ(demo.outcome, EpisodeStatus::kSuccess);
  }
}

TEST(SimDemoFileTest, JsonHasTheDocumentedLayout) {
  const DemoSet demos = GenerateDemoSet(5, 1, Tasks({"T1", "T7"}), PlannerOptions{});
  const json root = json::parse(DemoSetToJson(demos));
  EXPECT_EQ(root["format"], "seam-demos/1");
  EXPECT_EQ(root["generator"]["seed"], 5u);
  EXPECT_EQ(root["generator"]["episodes_per_task"], 1);
  EXPECT_DOUBLE_EQ(root["generator"]["planner"]["speed"].get<double>(), PlannerOptions{}.speed);
  EXPECT_DOUBLE_EQ(root["generator"]["planner"]["action_noise"].get<double>(), PlannerOptions{}.action_noise);
  EXPECT_EQ(root["state_names"], json({"x", "y", "gripper", "holding"}));
  EXPECT_EQ(root["action_names"], json({"dx", "dy", "dgrip"}));
  EXPECT_EQ(root["dim_groups"]["position"], json({0, 1}));
  EXPECT_EQ(root["dim_groups"]["gripper"], json({2}));
  ASSERT_EQ(root["tasks"].size(), 2u);
  EXPECT_EQ(root["tasks"][1]["index"], 6);
  EXPECT_EQ(root["tasks"][1]["kind"], "pick_place");
  EXPECT_EQ(root["tasks"][1]["num_routes"], 4);
  EXPECT_EQ(root["tasks"][0]["max_steps"], TaskSuite()[0].max_steps);
  EXPECT_EQ(root["tasks"][0]["prompt"], TaskSuite()[0].prompt);
  ASSERT_EQ(root["episodes"].size(), 2u);
  const json& episode = root["episodes"][1];
  EXPECT_EQ(episode["task"], 6);
  EXPECT_EQ(episode["seed"], demos.episodes[1].seed);
  EXPECT_EQ(episode["routes"].size(), 2u);
  EXPECT_EQ(episode["outcome"], "success");
  EXPECT_EQ(episode["states"].size(), demos.episodes[1].states.size());
  EXPECT_EQ(episode["actions"].size(), demos.episodes[1].actions.size());
  EXPECT_EQ(episode["states"][0].size(), 4u);
  EXPECT_EQ(episode["actions"][0].size(), 3u);
  // Six significant digits: no number is printed longer than that.
  const std::string number = episode["states"][10][0].dump();
  int digits = 0;
  for (char c : number) digits += c >= '0' && c <= '9';
  EXPECT_LE(digits, 7) << number;  // a leading "0." adds one
}

TEST(SimDemoFileTest, WriteThenReadRoundTripsEveryField) {
  PlannerOptions planner;
  planner.speed_jitter = 0.1;
  planner.action_noise = 0.003;
  const DemoSet demos = GenerateDemoSet(0xfedcba9876543210ULL, 2, Tasks({"T3", "T6"}), planner);
  const std::string path = TempPath("round_trip.json");
  ASSERT_TRUE(WriteDemoFile(demos, path).ok());
  Result<DemoSet> read = ReadDemoFile(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(read->generator_seed, 0xfedcba9876543210ULL);
  EXPECT_EQ(read->episodes_per_task, 2);
  EXPECT_DOUBLE_EQ(read->planner.speed_jitter, 0.1);
  EXPECT_DOUBLE_EQ(read->planner.action_noise, 0.003);
  EXPECT_DOUBLE_EQ(read->planner.clearance, planner.clearance);
  ASSERT_EQ(read->tasks.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(read->tasks[i].index, demos.tasks[i].index);
    EXPECT_EQ(read->tasks[i].name, demos.tasks[i].name);
    EXPECT_EQ(read->tasks[i].prompt, demos.tasks[i].prompt);
    EXPECT_EQ(read->tasks[i].kind, demos.tasks[i].kind);
    EXPECT_EQ(read->tasks[i].max_steps, demos.tasks[i].max_steps);
    EXPECT_EQ(read->tasks[i].num_routes, demos.tasks[i].num_routes);
  }
  ASSERT_EQ(read->episodes.size(), demos.episodes.size());
  for (size_t e = 0; e < demos.episodes.size(); ++e) {
    const Demonstration& want = demos.episodes[e];
    const Demonstration& got = read->episodes[e];
    EXPECT_EQ(got.task, want.task);
    EXPECT_EQ(got.seed, want.seed);
    EXPECT_EQ(got.routes, want.routes);
    EXPECT_EQ(got.outcome, want.outcome);
    ASSERT_EQ(got.states.size(), want.states.size());
    ASSERT_EQ(got.actions.size(), want.actions.size());
    for (size_t t = 0; t < want.states.size(); ++t) {
      for (int d = 0; d < kStateDim; ++d) {
        EXPECT_NEAR(got.states[t][d], want.states[t][d], 5.1e-6 * std::abs(want.states[t][d]) + 1e-12);
      }
      for (int d = 0; d < kActionDim; ++d) {
        EXPECT_NEAR(got.actions[t][d], want.actions[t][d], 5.1e-6 * std::abs(want.actions[t][d]) + 1e-12);
      }
    }
    // The rounded actions still replay to the recorded outcome.
    Episode episode(TaskSuite()[got.task], got.seed);
    for (const Action& action : got.actions) episode.Step(action);
    EXPECT_EQ(episode.status(), want.outcome);
  }
  std::remove(path.c_str());
}

TEST(SimDemoFileTest, DisturbedDemonstrationsRoundTripTheirPerturbations) {
  PlannerOptions planner;
  planner.perturbation = 0.006;
  const DemoSet demos = GenerateDemoSet(11, 2, Tasks({"T1", "T5"}), planner);
  const json file = json::parse(DemoSetToJson(demos));
  EXPECT_DOUBLE_EQ(file["generator"]["planner"]["perturbation"].get<double>(), 0.006);
  Result<DemoSet> read = DemoSetFromJson(DemoSetToJson(demos));
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_DOUBLE_EQ(read->planner.perturbation, 0.006);
  ASSERT_EQ(read->episodes.size(), demos.episodes.size());
  for (const Demonstration& got : read->episodes) {
    ASSERT_EQ(got.perturbations.size(), got.actions.size());
    // The rounded actions plus the rounded perturbations still replay to the outcome.
    Episode episode(TaskSuite()[got.task], got.seed);
    for (size_t t = 0; t < got.actions.size(); ++t) episode.Step(ExecutedMove(got, t));
    EXPECT_EQ(episode.status(), got.outcome);
  }
  // An undisturbed file has neither field on its episodes, and reads back with 0.
  const json plain = json::parse(DemoSetToJson(GenerateDemoSet(3, 1, Tasks({"T1"}), PlannerOptions{})));
  EXPECT_FALSE(plain["episodes"][0].contains("perturbations"));
  json old = plain;
  old["generator"]["planner"].erase("perturbation");
  Result<DemoSet> old_read = DemoSetFromJson(old.dump());
  ASSERT_TRUE(old_read.ok()) << old_read.status().ToString();
  EXPECT_EQ(old_read->planner.perturbation, 0.0);
  // A perturbations array of the wrong length is named.
  json bad = json::parse(DemoSetToJson(demos));
  bad["episodes"][0]["perturbations"].erase(0);
  Result<DemoSet> bad_read = DemoSetFromJson(bad.dump());
  ASSERT_FALSE(bad_read.ok());
  EXPECT_NE(bad_read.status().message().find("perturbations"), std::string::npos) << bad_read.status().message();
}

json SmallFile() { return json::parse(DemoSetToJson(GenerateDemoSet(3, 1, Tasks({"T1"}), PlannerOptions{}))); }

TEST(SimDemoFileTest, KickedDemonstrationsRecordTheKickOnlyWhenUsed) {
  PlannerOptions planner;
  planner.kick = 0.04;
  planner.kick_after_decision = true;
  const DemoSet demos = GenerateDemoSet(11, 2, Tasks({"T6", "T8"}), planner);
  const json file = json::parse(DemoSetToJson(demos));
  EXPECT_DOUBLE_EQ(file["generator"]["planner"]["kick"].get<double>(), 0.04);
  EXPECT_TRUE(file["generator"]["planner"]["kick_after_decision"].get<bool>());
  Result<DemoSet> read = DemoSetFromJson(DemoSetToJson(demos));
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_DOUBLE_EQ(read->planner.kick, 0.04);
  EXPECT_TRUE(read->planner.kick_after_decision);
  json bad = file;
  bad["generator"]["planner"]["kick_after_decision"] = 1;
  Result<DemoSet> bad_read = DemoSetFromJson(bad.dump());
  ASSERT_FALSE(bad_read.ok());
  EXPECT_NE(bad_read.status().message().find("kick_after_decision"), std::string::npos) << bad_read.status().message();
  for (const Demonstration& got : read->episodes) {
    ASSERT_EQ(got.perturbations.size(), got.actions.size());
    Episode episode(TaskSuite()[got.task], got.seed);
    for (size_t t = 0; t < got.actions.size(); ++t) episode.Step(ExecutedMove(got, t));
    EXPECT_EQ(episode.status(), got.outcome);
  }
  // Without kicks the planner object has no "kick" key, as files written before it existed,
  // which read back as no kick.
  const json plain = SmallFile();
  EXPECT_FALSE(plain["generator"]["planner"].contains("kick"));
  EXPECT_FALSE(plain["generator"]["planner"].contains("kick_after_decision"));
  Result<DemoSet> plain_read = DemoSetFromJson(plain.dump());
  ASSERT_TRUE(plain_read.ok()) << plain_read.status().ToString();
  EXPECT_EQ(plain_read->planner.kick, 0.0);
  EXPECT_FALSE(plain_read->planner.kick_after_decision);
}

void ExpectDataLoss(const json& document, const std::string& mentions) {
  Result<DemoSet> read = DemoSetFromJson(document.dump());
  ASSERT_FALSE(read.ok()) << "accepted a file that should mention " << mentions;
  EXPECT_EQ(read.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(read.status().message().find(mentions), std::string::npos) << read.status().message();
}

TEST(SimDemoFileTest, MalformedFilesAreDataLossNamingTheField) {
  ASSERT_TRUE(DemoSetFromJson(SmallFile().dump()).ok());

  Result<DemoSet> not_json = DemoSetFromJson("{\"format\": ");
  ASSERT_FALSE(not_json.ok());
  EXPECT_EQ(not_json.status().code(), StatusCode::kDataLoss);

  json file = SmallFile();
  file["format"] = "seam-demos/2";
  ExpectDataLoss(file, "seam-demos/2");

  file = SmallFile();
  file["state_names"] = json({"x", "y"});
  ExpectDataLoss(file, "state_names");

  file = SmallFile();
  file["generator"].erase("seed");
  ExpectDataLoss(file, "missing field 'seed'");

  file = SmallFile();
  file["generator"]["planner"]["speed"] = "fast";
  ExpectDataLoss(file, "generator.planner.speed");

  file = SmallFile();
  file["tasks"][0]["kind"] = "juggle";
  ExpectDataLoss(file, "tasks[0].kind");

  file = SmallFile();
  file["episodes"][0]["states"][7] = json({0.1, 0.2, 0.0});
  ExpectDataLoss(file, "episodes[0].states[7]: expected 4 numbers");

  file = SmallFile();
  file["episodes"][0]["actions"].erase(0);
  ExpectDataLoss(file, "episodes[0]: states has");

  file = SmallFile();
  file["episodes"][0]["outcome"] = "great";
  ExpectDataLoss(file, "episodes[0].outcome");

  file = SmallFile();
  file["episodes"][0]["routes"] = json({2});
  ExpectDataLoss(file, "episodes[0].routes");

  file = SmallFile();
  file["episodes"][0]["task"] = 5;
  ExpectDataLoss(file, "episodes[0].task");

  file = SmallFile();
  file["episodes"][0]["seed"] = -4;
  ExpectDataLoss(file, "episodes[0].seed");
}

TEST(SimDemoFileTest, UnreadableAndUnwritablePathsAreReported) {
  Result<DemoSet> missing = ReadDemoFile(TempPath("does_not_exist.json"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);

  const Status unwritable = WriteDemoFile(DemoSet{}, TempPath("no_such_dir/demos.json"));
  EXPECT_EQ(unwritable.code(), StatusCode::kFailedPrecondition);

  const std::string path = TempPath("truncated.json");
  {
    std::ofstream file(path);
    file << DemoSetToJson(GenerateDemoSet(3, 1, Tasks({"T1"}), PlannerOptions{})).substr(0, 500);
  }
  Result<DemoSet> truncated = ReadDemoFile(path);
  ASSERT_FALSE(truncated.ok());
  EXPECT_EQ(truncated.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(truncated.status().message().find(path), std::string::npos);
  std::remove(path.c_str());
}

TEST(SimNamesTest, KindsAndStatusesParseBackFromTheirNames) {
  for (TaskKind kind : {TaskKind::kReach, TaskKind::kPickPlace}) {
    EXPECT_EQ(ParseTaskKind(TaskKindName(kind)).value(), kind);
  }
  EXPECT_FALSE(ParseTaskKind("reaching").ok());
  for (int value = 0; value <= static_cast<int>(EpisodeStatus::kInvalidAction); ++value) {
    const auto status = static_cast<EpisodeStatus>(value);
    EXPECT_EQ(ParseEpisodeStatus(EpisodeStatusName(status)).value(), status);
  }
  EXPECT_FALSE(ParseEpisodeStatus("Success").ok());
}

TEST(SimRenderTaskSvgTest, DrawsTheGeometryAndOnePathPerDemonstration) {
  const TaskSpec& task = *FindTask("pick_box_place_pillar").value();
  const DemoSet demos = GenerateDemoSet(1, 5, {&task}, PlannerOptions{});
  const std::string svg = RenderTaskSvg(task, demos.episodes, 300);
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  auto count = [&](const std::string& needle) {
    size_t n = 0;
    for (size_t at = svg.find(needle); at != std::string::npos; at = svg.find(needle, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count("<polyline"), 5u);
  // Pillars + goal + start are circles; walls + object + frame are rects.
  EXPECT_EQ(count("<circle"), task.pillars.size() + 2);
  EXPECT_EQ(count("<rect"), task.walls.size() + 2);
  EXPECT_NE(svg.find(task.name), std::string::npos);
  EXPECT_NE(svg.find("width=\"300\""), std::string::npos);
}

TEST(SimRenderSuiteSvgTest, LaysTasksOutInAGridWithTheirOwnPaths) {
  const std::vector<const TaskSpec*> tasks = Tasks({"T1", "T2", "T3"});
  const DemoSet demos = GenerateDemoSet(1, 2, tasks, PlannerOptions{});
  const std::string svg = RenderSuiteSvg(tasks, demos.episodes, 2, 100);
  EXPECT_NE(svg.find("width=\"200\" height=\"200\""), std::string::npos);
  EXPECT_NE(svg.find("translate(100,0)"), std::string::npos);
  EXPECT_NE(svg.find("translate(0,100)"), std::string::npos);
  size_t polylines = 0;
  for (size_t at = svg.find("<polyline"); at != std::string::npos; at = svg.find("<polyline", at + 1)) {
    ++polylines;
  }
  EXPECT_EQ(polylines, 6u);
  for (const TaskSpec* task : tasks) EXPECT_NE(svg.find(task->name), std::string::npos);
}

}  // namespace
}  // namespace seam::sim
