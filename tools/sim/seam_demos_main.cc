// seam-demos: plans the bifurcation suite's demonstrations and writes them as a
// "seam-demos/1" file (DEMO_FORMAT.md), with a per-task summary; or draws one task's
// geometry and demonstration paths as SVG.
//
//   seam-demos --out demos.json [--episodes-per-task 200] [--seed 1] [--tasks all|T1,T3]
//   seam-demos --render-svg t1.svg --task T1|T1,T2|all [--episodes 20] [--seed 1]
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "tools/sim/bifurcation_sim.h"
#include "tools/sim/demo_file.h"
#include "tools/sim/demo_svg.h"

namespace seam::sim {
namespace {

Result<std::vector<const TaskSpec*>> ParseTaskList(const std::string& list) {
  std::vector<const TaskSpec*> tasks;
  if (list == "all") {
    for (const TaskSpec& task : TaskSuite()) tasks.push_back(&task);
    return tasks;
  }
  size_t begin = 0;
  while (begin <= list.size()) {
    const size_t end = std::min(list.find(',', begin), list.size());
    SEAM_ASSIGN_OR_RETURN(const TaskSpec* task, FindTask(list.substr(begin, end - begin)));
    tasks.push_back(task);
    begin = end + 1;
  }
  return tasks;
}

std::string RouteLabel(const std::vector<int>& routes) {
  std::string label;
  for (int side : routes) label += side == 0 ? 'L' : 'R';
  return label;
}

void PrintSummary(const DemoSet& demos) {
  std::printf("%-4s %-24s %8s %8s %8s  %s\n", "task", "name", "episodes", "mean_len", "success",
              "routes (L/R per obstacle: share)");
  for (const DemoTaskInfo& task : demos.tasks) {
    int episodes = 0;
    int successes = 0;
    double total_length = 0.0;
    std::map<std::string, int> routes;
    for (const Demonstration& demo : demos.episodes) {
      if (demo.task != task.index) continue;
      ++episodes;
      successes += demo.outcome == EpisodeStatus::kSuccess;
      total_length += static_cast<double>(demo.states.size());
      ++routes[RouteLabel(demo.routes)];
    }
    const double n = std::max(episodes, 1);
    std::printf("T%-3d %-24s %8d %8.1f %7.1f%% ", task.index + 1, task.name.c_str(), episodes, total_length / n,
                100.0 * successes / n);
    for (const auto& [label, count] : routes) std::printf(" %s:%.0f%%", label.c_str(), 100.0 * count / n);
    std::printf("\n");
  }
}

int GenerateCommand(const std::string& out_path, int episodes_per_task, uint64_t seed, const std::string& task_list,
                    const PlannerOptions& planner) {
  Result<std::vector<const TaskSpec*>> tasks = ParseTaskList(task_list);
  if (!tasks.ok()) {
    std::fprintf(stderr, "seam-demos: --tasks: %s\n", tasks.status().ToString().c_str());
    return 2;
  }
  const bool interactive = isatty(STDERR_FILENO) != 0;
  const DemoSet demos = GenerateDemoSet(seed, episodes_per_task, *tasks, planner, [&](const TaskSpec& task, int done) {
    if (interactive || done == episodes_per_task) {
      std::fprintf(stderr, "%sT%d %s: %d/%d episodes%s", interactive ? "\r" : "", task.index + 1, task.name.c_str(),
                   done, episodes_per_task, done == episodes_per_task ? "\n" : "");
    }
  });
  const Status written = WriteDemoFile(demos, out_path);
  if (!written.ok()) {
    std::fprintf(stderr, "seam-demos: %s\n", written.ToString().c_str());
    return 1;
  }
  PrintSummary(demos);
  std::printf("wrote %zu episodes to %s\n", demos.episodes.size(), out_path.c_str());
  return 0;
}

int RenderCommand(const std::string& svg_path, const std::string& task_list, int episodes, uint64_t seed,
                  const PlannerOptions& planner) {
  Result<std::vector<const TaskSpec*>> tasks = ParseTaskList(task_list);
  if (!tasks.ok()) {
    std::fprintf(stderr, "seam-demos: --task: %s\n", tasks.status().ToString().c_str());
    return 2;
  }
  const DemoSet demos = GenerateDemoSet(seed, episodes, *tasks, planner);
  std::ofstream file(svg_path, std::ios::trunc);
  file << (tasks->size() == 1 ? RenderTaskSvg(*tasks->front(), demos.episodes)
                              : RenderSuiteSvg(*tasks, demos.episodes));
  file.close();
  if (!file) {
    std::fprintf(stderr, "seam-demos: cannot write '%s'\n", svg_path.c_str());
    return 1;
  }
  std::printf("drew %d paths of %zu task(s) to %s\n", episodes, tasks->size(), svg_path.c_str());
  return 0;
}

}  // namespace
}  // namespace seam::sim

int main(int argc, char** argv) {
  using seam::sim::PlannerOptions;
  CLI::App app{"Plans the bifurcation suite's demonstrations (seam-demos/1 JSON), or draws a task."};
  std::string out_path;
  std::string svg_path;
  int episodes_per_task = 200;
  uint64_t seed = 1;
  std::string task_list = "all";
  std::string svg_task = "T1";
  int svg_episodes = 20;
  PlannerOptions planner;
  app.add_option("--out", out_path, "demonstration file to write");
  app.add_option("--episodes-per-task", episodes_per_task, "episodes per task")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--seed", seed, "generator seed (episode seeds derive from it)")->capture_default_str();
  app.add_option("--tasks", task_list, "'all' or a comma list of T<n>, <n> or names")->capture_default_str();
  app.add_option("--render-svg", svg_path, "draw the --task task(s) and their demonstration paths to this SVG");
  app.add_option("--task", svg_task, "the task(s) to draw: T<n>, a comma list or 'all' (a grid)")
      ->capture_default_str();
  app.add_option("--episodes", svg_episodes, "paths to draw per task")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--speed", planner.speed, "planner: nominal distance per step")->capture_default_str();
  app.add_option("--speed-jitter", planner.speed_jitter, "planner: per-demo speed scale ±")->capture_default_str();
  app.add_option("--clearance", planner.clearance, "planner: distance from obstacles")->capture_default_str();
  app.add_option("--clearance-jitter", planner.clearance_jitter, "planner: per-waypoint clearance ±")
      ->capture_default_str();
  app.add_option("--action-noise", planner.action_noise, "planner: std of the smoothed action noise")
      ->capture_default_str();
  app.add_option("--perturbation", planner.perturbation,
                 "planner: std of the smoothed disturbance added to executed moves but not to the "
                 "recorded actions (DART); 0 records what was executed")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--kick", planner.kick,
                 "planner: std per axis of one kick per episode, pushed in over " +
                     std::to_string(seam::sim::kKickSteps) +
                     " moves at a random move and not recorded in the actions; 0 for none")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--kick-after-decision", planner.kick_after_decision,
               "planner: kick only at or after the first decision point (the waypoint from which "
               "the first obstacle is passed)");
  CLI11_PARSE(app, argc, argv);

  if (out_path.empty() == svg_path.empty()) {
    std::fprintf(stderr, "seam-demos: give exactly one of --out FILE or --render-svg FILE\n");
    return 2;
  }
  if (!svg_path.empty()) {
    return seam::sim::RenderCommand(svg_path, svg_task, svg_episodes, seed, planner);
  }
  return seam::sim::GenerateCommand(out_path, episodes_per_task, seed, task_list, planner);
}
