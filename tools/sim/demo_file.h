// The demonstration file of the bifurcation suite ("seam-demos/1", JSON; DEMO_FORMAT.md
// documents every field): how planned demonstrations reach the Python trainer.
//
// Contract
// - DemoSet mirrors the file: the generator's settings, the tasks it covers and one entry
//   per demonstration. states[t] (x, y, g, holding) is observed before actions[t]
//   (dx, dy, dg); both have the episode's length T. Floats are written with 6 significant
//   digits, so a read-back value differs from the planned one by at most 5e-6 relative.
// - Episode seeds are DemoEpisodeSeed(generator seed, task index, episode number), so a
//   file can be regenerated, or extended, episode by episode.
// - Reading checks the format tag, every field's type and the shapes, and answers
//   DATA_LOSS naming the field (e.g. "episodes[3].states[7]: expected 4 numbers");
//   an unreadable path is NOT_FOUND, an unwritable one FAILED_PRECONDITION.
// Thread-safety: free functions on values; GenerateDemoSet calls `progress` on the
// calling thread.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "tools/sim/bifurcation_sim.h"
#include "common/status.h"

namespace seam::sim {

inline constexpr std::string_view kDemoFormat = "seam-demos/1";

// What the file records about a task, so a trainer needs no C++ to know the suite.
struct DemoTaskInfo {
  int index = 0;
  std::string name;
  std::string prompt;
  TaskKind kind = TaskKind::kReach;
  int max_steps = 0;
  int num_routes = 2;
};

struct DemoSet {
  uint64_t generator_seed = 0;
  int episodes_per_task = 0;
  PlannerOptions planner;
  std::vector<DemoTaskInfo> tasks;
  std::vector<Demonstration> episodes;  // task by task, episode number ascending
};

// SplitMix64(SplitMix64(SplitMix64(generator_seed) + task_index) + episode): distinct,
// well-mixed seeds for every (task, episode), reproducible in any language.
uint64_t DemoEpisodeSeed(uint64_t generator_seed, int task_index, int episode);

DemoTaskInfo DescribeTask(const TaskSpec& task);

// "reach" / "pick_place"; ParseTaskKind is its inverse.
const char* TaskKindName(TaskKind kind);
Result<TaskKind> ParseTaskKind(std::string_view name);
// The inverse of EpisodeStatusName.
Result<EpisodeStatus> ParseEpisodeStatus(std::string_view name);

// Plans episodes_per_task demonstrations of each task in `tasks` (pointers into
// TaskSuite()), in order. `progress(task, episodes_done)` is called after each episode.
DemoSet GenerateDemoSet(uint64_t generator_seed, int episodes_per_task, const std::vector<const TaskSpec*>& tasks,
                        const PlannerOptions& planner, const std::function<void(const TaskSpec&, int)>& progress = {});

// One episode per line, so the file diffs and greps sensibly.
std::string DemoSetToJson(const DemoSet& demos);
Result<DemoSet> DemoSetFromJson(std::string_view text);

Status WriteDemoFile(const DemoSet& demos, const std::string& path);
Result<DemoSet> ReadDemoFile(const std::string& path);

}  // namespace seam::sim
