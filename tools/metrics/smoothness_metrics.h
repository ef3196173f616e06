// Smoothness of executed action sequences, exactly as the seed paper defines it.
//
// Contract
// - Input: the executed, post-processed actions of one episode, [T, D] (one row per
//   control step, robot units), and K, the actions executed per chunk.
// - Per-step jerk j_t = ‖a_{t+1} − 2a_t + a_{t−1}‖₂ at valid centres 1 ≤ t ≤ T−2.
//   Boundaries B = {t : t mod K = 0, t > 0} among the valid centres; I = the other valid
//   centres. BJ = mean j over B; IJ = mean j over I; CD = mean ‖a_t − a_{t−1}‖₂ over B;
//   AV_b = population variance of j over B.
// - SmoothnessAccumulator pools every episode of one task (the paper accumulates per
//   task), and AverageOverTasks averages the per-task figures with equal weight.
// - A metric with no samples (e.g. an episode shorter than K + 2) reports 0 and a zero
//   count, so callers can tell "smooth" from "unmeasured".
// Thread-safety: not synchronized; one accumulator per thread or task.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace seam {

struct SmoothnessMetrics {
  double boundary_jerk = 0.0;            // BJ
  double interior_jerk = 0.0;            // IJ
  double chunk_discontinuity = 0.0;      // CD
  double boundary_accel_variance = 0.0;  // AV_b
  int64_t boundary_count = 0;
  int64_t interior_count = 0;
};

using ActionTrajectory = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class SmoothnessAccumulator {
 public:
  explicit SmoothnessAccumulator(int execute_steps) : execute_steps_(execute_steps) {}

  void AddEpisode(const ActionTrajectory& actions);
  SmoothnessMetrics Summary() const;

 private:
  int execute_steps_;
  double boundary_jerk_sum_ = 0.0;
  double boundary_jerk_sq_sum_ = 0.0;
  double boundary_step_sum_ = 0.0;
  double interior_jerk_sum_ = 0.0;
  int64_t boundary_count_ = 0;
  int64_t interior_count_ = 0;
};

SmoothnessMetrics AverageOverTasks(const std::vector<SmoothnessMetrics>& per_task);

}  // namespace seam
