#include "tools/seam_eval/eval_summary.h"

#include <algorithm>
#include <cstdio>
#include <map>

#include "common/median.h"

namespace seam::eval {
namespace {

std::string Format(const char* format, double value) {
  char text[64];
  std::snprintf(text, sizeof(text), format, value);
  return text;
}

std::string PadLeft(const std::string& text, size_t width) {
  return text.size() >= width ? text : std::string(width - text.size(), ' ') + text;
}

std::string PadRight(const std::string& text, size_t width) {
  return text.size() >= width ? text : text + std::string(width - text.size(), ' ');
}

// Rows of cells as aligned columns: the first left-aligned, the rest right-aligned.
std::string RenderTable(const std::vector<std::vector<std::string>>& rows) {
  std::vector<size_t> widths;
  for (const auto& row : rows) {
    if (widths.size() < row.size()) widths.resize(row.size(), 0);
    for (size_t c = 0; c < row.size(); ++c) widths[c] = std::max(widths[c], row[c].size());
  }
  std::string out;
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t c = 0; c < rows[r].size(); ++c) {
      out += c == 0 ? PadRight(rows[r][c], widths[c]) : "  " + PadLeft(rows[r][c], widths[c]);
    }
    out += "\n";
    if (r == 0) {
      size_t total = 0;
      for (size_t w : widths) total += w + 2;
      out += std::string(total - 2, '-') + "\n";
    }
  }
  return out;
}

std::string TaskLabel(int task) { return "T" + std::to_string(task + 1); }

}  // namespace

MethodSummary SummarizeMethod(const std::string& key, seam::v1::GuidanceMethod requested,
                              const std::vector<const EpisodeRecord*>& episodes, const std::vector<int>& task_indices,
                              int execute_steps) {
  MethodSummary summary;
  summary.key = key;
  std::vector<SmoothnessMetrics> per_task_metrics;
  for (int task : task_indices) {
    TaskSummary row;
    row.task = task;
    SmoothnessAccumulator accumulator(execute_steps);
    int64_t steps = 0;
    for (const EpisodeRecord* episode : episodes) {
      if (episode->job.task != task) continue;
      ++row.episodes;
      steps += episode->steps;
      if (episode->outcome == sim::EpisodeStatus::kSuccess) {
        ++row.successes;
      } else {
        ++row.failures[sim::EpisodeStatusName(episode->outcome)];
        ++summary.failures[sim::EpisodeStatusName(episode->outcome)];
      }
      ActionTrajectory actions(static_cast<Eigen::Index>(episode->actions.size()), sim::kActionDim);
      for (size_t t = 0; t < episode->actions.size(); ++t) {
        for (int d = 0; d < sim::kActionDim; ++d) {
          actions(static_cast<Eigen::Index>(t), d) = episode->actions[t][static_cast<size_t>(d)];
        }
      }
      accumulator.AddEpisode(actions);
    }
    if (row.episodes > 0) {
      row.success_pct = 100.0 * row.successes / row.episodes;
      row.mean_steps = static_cast<double>(steps) / row.episodes;
    }
    row.smoothness = accumulator.Summary();
    per_task_metrics.push_back(row.smoothness);
    summary.episodes += row.episodes;
    summary.success_pct += row.success_pct;
    summary.per_task.push_back(std::move(row));
  }
  if (!task_indices.empty()) summary.success_pct /= static_cast<double>(task_indices.size());
  summary.smoothness = AverageOverTasks(per_task_metrics);

  TimingSummary& timing = summary.timing;
  std::vector<double> chunk, guidance, total, queue, prefix, latency, blocked;
  std::map<int, int64_t> num_steps_count;
  double denoise_ms_sum = 0.0;
  int64_t control_steps = 0;
  const auto collect = [&](bool guided_only) {
    chunk.clear();
    guidance.clear();
    total.clear();
    queue.clear();
    prefix.clear();
    latency.clear();
    blocked.clear();
    for (const EpisodeRecord* episode : episodes) {
      for (const QueryRecord& q : episode->queries) {
        if (guided_only && q.applied != requested) continue;
        chunk.push_back(q.denoise_us / 1000.0);
        guidance.push_back(q.guidance_us / 1000.0 / std::max(q.num_steps, 1));
        total.push_back(q.total_us / 1000.0);
        queue.push_back(q.queue_us / 1000.0);
        prefix.push_back(q.prefix_us / 1000.0);
        latency.push_back(q.latency_ms);
        blocked.push_back(q.blocked_ms);
        ++num_steps_count[q.num_steps];
      }
    }
  };
  for (const EpisodeRecord* episode : episodes) {
    control_steps += episode->steps;
    for (const QueryRecord& q : episode->queries) {
      ++timing.queries;
      ++summary.answered_versions[q.model_version];
      denoise_ms_sum += q.denoise_us / 1000.0;
      if (q.applied == requested) {
        ++timing.guided_queries;
      } else {
        ++timing.skipped[q.skipped_reason.empty() ? "(no reason given)" : q.skipped_reason];
      }
    }
  }
  collect(/*guided_only=*/timing.guided_queries > 0);
  int64_t most_common = 0;
  for (const auto& [n, count] : num_steps_count) {
    if (count > most_common) {
      most_common = count;
      timing.num_steps = n;
    }
  }
  timing.chunk_ms = Median(chunk);
  timing.step_ms = timing.num_steps > 0 ? timing.chunk_ms / timing.num_steps : 0.0;
  timing.guidance_ms_per_step = Median(guidance);
  timing.total_ms = Median(total);
  timing.queue_ms = Median(queue);
  timing.prefix_ms = Median(prefix);
  timing.latency_ms = Median(latency);
  timing.blocked_ms = Median(blocked);
  if (control_steps > 0) {
    timing.queries_per_step = static_cast<double>(timing.queries) / static_cast<double>(control_steps);
    timing.denoise_ms_per_control_step = denoise_ms_sum / static_cast<double>(control_steps);
  }
  return summary;
}

void FillRelativeTiming(std::vector<MethodSummary>& summaries, size_t baseline_index) {
  if (baseline_index >= summaries.size()) return;
  const TimingSummary base = summaries[baseline_index].timing;
  for (size_t i = 0; i < summaries.size(); ++i) {
    TimingSummary& t = summaries[i].timing;
    if (i == baseline_index) {
      t.extra_ms_per_step = 0.0;
      t.d_cost = 1.0;
      continue;
    }
    t.extra_ms_per_step = t.step_ms - base.step_ms;
    if (base.chunk_ms > 0.0) t.d_cost = t.chunk_ms / base.chunk_ms;
  }
}

void FillRelativeTimingPerVersion(std::vector<MethodSummary>& summaries, const EvalPlan& plan) {
  const size_t rows = std::min(summaries.size(), plan.methods.size());
  std::map<int64_t, size_t> baseline_of;  // version -> its first baseline row
  for (size_t i = 0; i < rows; ++i) {
    if (plan.methods[i].spec.kind == MethodKind::kBaseline) baseline_of.emplace(plan.methods[i].model_version, i);
  }
  for (size_t i = 0; i < rows; ++i) {
    const auto base = baseline_of.find(plan.methods[i].model_version);
    if (base == baseline_of.end()) continue;
    TimingSummary& t = summaries[i].timing;
    if (i == base->second) {
      t.extra_ms_per_step = 0.0;
      t.d_cost = 1.0;
      continue;
    }
    const TimingSummary& b = summaries[base->second].timing;
    t.extra_ms_per_step = t.step_ms - b.step_ms;
    if (b.chunk_ms > 0.0) t.d_cost = t.chunk_ms / b.chunk_ms;
  }
}

std::string FormatMainTable(const std::vector<MethodSummary>& summaries) {
  std::vector<std::vector<std::string>> rows = {{"method", "ep/task", "succ%", "BJ", "IJ", "CD", "AV_b", "Extra",
                                                 "Step", "Chunk", "D-Cost", "guid ms/step", "q/step"}};
  for (const MethodSummary& s : summaries) {
    const TimingSummary& t = s.timing;
    const int per_task = s.per_task.empty() ? 0 : s.per_task.front().episodes;
    rows.push_back({s.key, std::to_string(per_task), Format("%.1f", s.success_pct),
                    Format("%.4f", s.smoothness.boundary_jerk), Format("%.4f", s.smoothness.interior_jerk),
                    Format("%.4f", s.smoothness.chunk_discontinuity),
                    Format("%.6f", s.smoothness.boundary_accel_variance),
                    t.extra_ms_per_step ? Format("%.3f", *t.extra_ms_per_step) : "-", Format("%.3f", t.step_ms),
                    Format("%.2f", t.chunk_ms), t.d_cost ? Format("%.2fx", *t.d_cost) : "-",
                    Format("%.4f", t.guidance_ms_per_step), Format("%.3f", t.queries_per_step)});
  }
  return RenderTable(rows);
}

std::string FormatPerTaskTable(const std::vector<MethodSummary>& summaries) {
  if (summaries.empty()) return "";
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> header = {"task"};
  for (const MethodSummary& s : summaries) header.push_back(s.key + " %");
  rows.push_back(std::move(header));
  const auto& suite = sim::TaskSuite();
  for (size_t i = 0; i < summaries.front().per_task.size(); ++i) {
    const int task = summaries.front().per_task[i].task;
    std::string label = TaskLabel(task);
    if (task >= 0 && static_cast<size_t>(task) < suite.size()) {
      label += " " + suite[static_cast<size_t>(task)].name;
    }
    std::vector<std::string> row = {label};
    for (const MethodSummary& s : summaries) {
      row.push_back(i < s.per_task.size() ? Format("%.1f", s.per_task[i].success_pct) : "-");
    }
    rows.push_back(std::move(row));
  }
  std::vector<std::string> overall = {"overall"};
  for (const MethodSummary& s : summaries) overall.push_back(Format("%.1f", s.success_pct));
  rows.push_back(std::move(overall));
  return RenderTable(rows);
}

}  // namespace seam::eval
