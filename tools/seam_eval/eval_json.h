// seam-eval's JSON report (--json), read by scripts/eval_report.py.
//
// Schema (every figure a number unless noted; milliseconds unless the key says _us):
// {
//   "tool": "seam-eval", "schema_version": 1, "date": "2025-01-01T12:00:00Z",
//   "target": "HOST:PORT", "wall_s", "episodes_total", "episodes_per_s",
//   "model": {"name", "config", "version", "repository_version", "server_version", "horizon",
//             "action_dim", "real_action_dim", "state_dim", "default_num_steps",
//             "default_execute_steps", "dim_groups": {"position": [0, 1], ...}}
//            (with --model-versions, the first version's),
//   "models": {"12": {as "model"}, "13": ...} (only with --model-versions),
//   "machine": {"cpu", "hardware_threads"},
//   "settings": {"seed", "execute_steps" (K), "num_steps" (N), "delay_steps" (d),
//                "camera" ("top-view" | "none"), "parallel", "episodes_per_task", "ablation_episodes_per_task",
//                "ablations": ["lambda-dims", ...], "deadline_ms", "trajectories",
//                "model_name", "model_version", "version_label" (the requests' selector;
//                "", 0, ""  = the server's default), "model_versions": [12, 13] ([] without)},
//   "tasks": [{"index", "label": "T1", "name", "prompt", "kind": "reach" | "pick_place",
//              "max_steps", "num_routes", "start": [x, y], "goal": [x, y], "goal_radius",
//              "object": [x, y] (pick-place), "pillars": [[cx, cy, r]],
//              "walls": [[x_min, y_min, x_max, y_max]]}],
//   "methods": {"<key>": {   (with --model-versions, "<key>@v<N>" per version)
//       "kind": "seam", "server_method": "seam", "groups": ["main", "window", ...],
//       "model_version" (the version pinned by --model-versions, else 0),
//       "answered_versions": {"12": queries, ...} (InferResponse.model_version per query),
//       "params": {explicit parameters}, "effective": {parameters after server defaults},
//       "episodes_per_task", "episodes", "success_pct", "BJ", "IJ", "CD", "AV_b",
//       "boundary_count", "interior_count", "failures": {"collision": 3, ...},
//       "per_task": [{"task", "label", "name", "episodes", "successes", "success_pct",
//                     "failures": {...}, "mean_steps", "BJ", "IJ", "CD", "AV_b"}],
//       "timing": {"chunk_ms", "step_ms", "extra_ms_per_step" (null without a baseline),
//                  "d_cost" (null without a baseline), "guidance_ms_per_step", "total_ms",
//                  "queue_ms", "prefix_ms", "latency_ms", "blocked_ms", "num_steps",
//                  "queries", "guided_queries", "skipped": {"<reason>": count},
//                  "queries_per_step", "denoise_ms_per_control_step"}}},
//   "episodes": [{"method": "<key>", "task", "label", "episode", "sim_seed", "chunk_seed",
//                 "outcome": "success" | "collision" | ..., "steps", "wall_ms",
//                 and, when the method's trajectories are kept:
//                 "actions": [[dx, dy, dg], ...] (T rows, executed),
//                 "positions": [[x, y], ...] (T + 1 rows, the start first),
//                 "queries": [{"step", "denoise_us", "guidance_us", "queue_us", "prefix_us",
//                              "total_us", "num_steps", "requested", "applied",
//                              "skipped_reason", "inference_delay", "latency_ms"}]}]
// }
// Seeds are exact uint64 integers (Python's json reads them exactly; readers that parse
// numbers as doubles do not).
// Actions and positions are rounded to 1e-6 to keep the file small.
// Objects keep their insertion order (ordered_json): "methods" lists the rows in the order
// they were planned (--methods first, then the ablation grids), which the tables follow.
// Thread-safety: pure functions on values.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/common/machine_info.h"
#include "tools/seam_eval/eval_summary.h"
#include "tools/seam_eval/method_spec.h"
#include "tools/seam_eval/rollout_runner.h"

namespace seam::eval {

// Which methods' episodes carry their actions, positions and queries in the JSON.
enum class TrajectoryDetail { kAll, kMain, kNone };
std::string_view TrajectoryDetailName(TrajectoryDetail detail);

struct RunInfo {
  std::string target;
  seam::v1::ModelMetadata metadata;
  uint64_t seed = 0;
  int execute_steps = 0;
  int num_steps = 0;
  int delay_steps = 0;
  std::string camera = "top-view";  // CameraModeName
  int parallel = 1;
  int episodes_per_task = 0;
  int ablation_episodes_per_task = 0;
  std::vector<Ablation> ablations;
  std::vector<int> task_indices;
  std::optional<int> deadline_ms;
  TrajectoryDetail trajectories = TrajectoryDetail::kAll;
  std::string date;  // ISO 8601, UTC
  MachineInfo machine;
  ModelSelector model;                  // what every request names (rows may pin a version)
  std::vector<int64_t> model_versions;  // --model-versions, in order; empty = none
  double wall_s = 0.0;
};

nlohmann::ordered_json ParamsToJson(const MethodSpec& spec);
nlohmann::ordered_json EffectiveToJson(const EffectiveParams& params);
nlohmann::ordered_json MethodToJson(const PlannedMethod& method, const MethodSummary& summary);
nlohmann::ordered_json EpisodeToJson(const EpisodeRecord& episode, const PlannedMethod& method, bool with_trajectory);

// `summaries[i]` belongs to `plan.methods[i]`.
nlohmann::ordered_json EvalToJson(const RunInfo& info, const EvalPlan& plan,
                                  const std::vector<MethodSummary>& summaries,
                                  const std::vector<EpisodeRecord>& episodes);

}  // namespace seam::eval
