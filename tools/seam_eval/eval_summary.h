// Per-task and per-method figures for seam-eval: success and failure counts, the seed
// paper's smoothness metrics, and the timing columns.
//
// Contract
// - Smoothness (BJ, IJ, CD, AV_b) is computed on executed actions exactly as
//   tools/metrics/smoothness_metrics.h defines it, with boundaries every K steps: pooled
//   over the episodes of one task (SmoothnessAccumulator), then averaged over tasks with
//   equal weight (AverageOverTasks). Success % is likewise the mean of the per-task
//   success rates (in percent).
// - Failures are counted per outcome, under sim::EpisodeStatusName's spellings.
// - Timing (milliseconds; medians over the method's queries): Chunk = denoise_us (the
//   server's whole denoising loop, guidance included), Step = Chunk / N, guidance ms per
//   step = guidance_us / N. Queries whose guidance the server skipped (e.g. the first chunk
//   of an episode has no tail) ran the baseline loop, so the medians use only the queries
//   that ran the requested method; all queries when none did. Extra = Step − the baseline
//   row's Step and D-Cost = Chunk / the baseline row's Chunk (FillRelativeTiming; 0 and 1
//   for the baseline itself, unset without a baseline row; per model version with
//   --model-versions). Queries per control step shows
//   what a method really costs per step (1 for ACT temporal ensembling, 1/K chunked).
// Thread-safety: pure functions on values.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "tools/metrics/smoothness_metrics.h"
#include "tools/seam_eval/rollout_runner.h"

namespace seam::eval {

struct TaskSummary {
  int task = 0;  // sim::TaskSpec::index
  int episodes = 0;
  int successes = 0;
  double success_pct = 0.0;
  std::map<std::string, int> failures;  // outcome name -> count (success excluded)
  double mean_steps = 0.0;
  SmoothnessMetrics smoothness;
};

struct TimingSummary {
  int64_t queries = 0;
  int64_t guided_queries = 0;                // the requested method was applied
  std::map<std::string, int64_t> skipped;    // skipped_reason -> count
  double chunk_ms = 0.0;                     // median denoise_us / 1000
  double step_ms = 0.0;                      // chunk_ms / N
  double guidance_ms_per_step = 0.0;         // median guidance_us / 1000 / N
  double total_ms = 0.0;                     // median server total (queue + preprocess + prefix + loop)
  double queue_ms = 0.0;                     // median
  double prefix_ms = 0.0;                    // median
  double latency_ms = 0.0;                   // median client round trip
  double blocked_ms = 0.0;                   // median time the control loop waited
  double queries_per_step = 0.0;             // queries / executed control steps
  double denoise_ms_per_control_step = 0.0;  // all denoise time / executed control steps
  int num_steps = 0;                         // N (the most common among the queries)
  std::optional<double> extra_ms_per_step;
  std::optional<double> d_cost;
};

struct MethodSummary {
  std::string key;
  int episodes = 0;
  double success_pct = 0.0;
  SmoothnessMetrics smoothness;  // AverageOverTasks of the per-task figures
  std::map<std::string, int> failures;
  std::vector<TaskSummary> per_task;  // in `task_indices` order
  TimingSummary timing;
  std::map<int64_t, int64_t> answered_versions;  // model version that answered -> queries
};

// `episodes` are the method's (any order); tasks without episodes get a zero row.
MethodSummary SummarizeMethod(const std::string& key, seam::v1::GuidanceMethod requested,
                              const std::vector<const EpisodeRecord*>& episodes, const std::vector<int>& task_indices,
                              int execute_steps);

// Sets Extra and D-Cost of every summary against summaries[baseline_index].
void FillRelativeTiming(std::vector<MethodSummary>& summaries, size_t baseline_index);
// The same per model version (summaries[i] belongs to plan.methods[i]): each row against
// the first baseline row of its own version (PlannedMethod::model_version), so each
// checkpoint's costs are relative to its own baseline; rows of a version without a
// baseline row are left unset. With no pinned versions, FillRelativeTiming against the
// first baseline row.
void FillRelativeTimingPerVersion(std::vector<MethodSummary>& summaries, const EvalPlan& plan);

// Fixed-width text tables for stdout: the main table (Table 1's columns plus queries per
// step) and per-task success (Table 2's shape).
std::string FormatMainTable(const std::vector<MethodSummary>& summaries);
std::string FormatPerTaskTable(const std::vector<MethodSummary>& summaries);

}  // namespace seam::eval
