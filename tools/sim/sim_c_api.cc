#include "tools/sim/sim_c_api.h"

#include <new>

#include "tools/sim/bifurcation_sim.h"
#include "tools/sim/top_view.h"

using seam::sim::Episode;
using seam::sim::EpisodeStatus;
using seam::sim::TaskSpec;
using seam::sim::TaskSuite;

struct SeamSimEpisode {
  Episode episode;
};

namespace {

const TaskSpec* TaskAt(int task) {
  const auto& suite = TaskSuite();
  if (task < 0 || task >= static_cast<int>(suite.size())) return nullptr;
  return &suite[task];
}

}  // namespace

extern "C" {

int seam_sim_num_tasks(void) { return static_cast<int>(TaskSuite().size()); }

const char* seam_sim_task_name(int task) {
  const TaskSpec* spec = TaskAt(task);
  return spec != nullptr ? spec->name.c_str() : nullptr;
}

const char* seam_sim_task_prompt(int task) {
  const TaskSpec* spec = TaskAt(task);
  return spec != nullptr ? spec->prompt.c_str() : nullptr;
}

int seam_sim_task_max_steps(int task) {
  const TaskSpec* spec = TaskAt(task);
  return spec != nullptr ? spec->max_steps : -1;
}

int seam_sim_task_kind(int task) {
  const TaskSpec* spec = TaskAt(task);
  if (spec == nullptr) return -1;
  return spec->kind == seam::sim::TaskKind::kReach ? 0 : 1;
}

int seam_sim_task_num_routes(int task) {
  const TaskSpec* spec = TaskAt(task);
  return spec != nullptr ? spec->num_routes : -1;
}

SeamSimEpisode* seam_sim_episode_new(int task, uint64_t seed) {
  const TaskSpec* spec = TaskAt(task);
  if (spec == nullptr) return nullptr;
  return new (std::nothrow) SeamSimEpisode{Episode(*spec, seed)};
}

void seam_sim_episode_state(const SeamSimEpisode* episode, float* out4) {
  if (episode == nullptr) return;
  const seam::sim::State state = episode->episode.state();
  for (int i = 0; i < seam::sim::kStateDim; ++i) out4[i] = state[i];
}

int seam_sim_episode_step(SeamSimEpisode* episode, const float* action3) {
  if (episode == nullptr) return -1;
  return static_cast<int>(episode->episode.Step({action3[0], action3[1], action3[2]}));
}

int seam_sim_episode_status(const SeamSimEpisode* episode) {
  return episode != nullptr ? static_cast<int>(episode->episode.status()) : -1;
}

int seam_sim_render_top_view(int task, const float* state4, int size, uint8_t* out_rgb) {
  const TaskSpec* spec = TaskAt(task);
  if (spec == nullptr || state4 == nullptr || out_rgb == nullptr) return -1;
  if (size < seam::sim::kMinTopViewSize || size > seam::sim::kMaxTopViewSize) return -1;
  seam::sim::RenderTopView(*spec, {state4[0], state4[1], state4[2], state4[3]}, size, out_rgb);
  return 0;
}

int seam_sim_episode_steps(const SeamSimEpisode* episode) { return episode != nullptr ? episode->episode.steps() : -1; }

void seam_sim_episode_free(SeamSimEpisode* episode) { delete episode; }

const char* seam_sim_status_name(int status) {
  if (status < static_cast<int>(EpisodeStatus::kRunning) || status > static_cast<int>(EpisodeStatus::kInvalidAction)) {
    return "unknown";
  }
  return seam::sim::EpisodeStatusName(static_cast<EpisodeStatus>(status));
}

}  // extern "C"
