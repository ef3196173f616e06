#include "tools/metrics/smoothness_metrics.h"

#include <algorithm>

namespace seam {

void SmoothnessAccumulator::AddEpisode(const ActionTrajectory& actions) {
  const Eigen::Index steps = actions.rows();
  for (Eigen::Index t = 1; t + 1 < steps; ++t) {
    const double jerk = (actions.row(t + 1) - 2.0 * actions.row(t) + actions.row(t - 1)).norm();
    if (execute_steps_ > 0 && t % execute_steps_ == 0) {
      boundary_jerk_sum_ += jerk;
      boundary_jerk_sq_sum_ += jerk * jerk;
      boundary_step_sum_ += (actions.row(t) - actions.row(t - 1)).norm();
      ++boundary_count_;
    } else {
      interior_jerk_sum_ += jerk;
      ++interior_count_;
    }
  }
}

SmoothnessMetrics SmoothnessAccumulator::Summary() const {
  SmoothnessMetrics m;
  m.boundary_count = boundary_count_;
  m.interior_count = interior_count_;
  if (boundary_count_ > 0) {
    const double n = static_cast<double>(boundary_count_);
    m.boundary_jerk = boundary_jerk_sum_ / n;
    m.chunk_discontinuity = boundary_step_sum_ / n;
    m.boundary_accel_variance = std::max(0.0, boundary_jerk_sq_sum_ / n - m.boundary_jerk * m.boundary_jerk);
  }
  if (interior_count_ > 0) m.interior_jerk = interior_jerk_sum_ / static_cast<double>(interior_count_);
  return m;
}

SmoothnessMetrics AverageOverTasks(const std::vector<SmoothnessMetrics>& per_task) {
  SmoothnessMetrics mean;
  if (per_task.empty()) return mean;
  for (const auto& m : per_task) {
    mean.boundary_jerk += m.boundary_jerk;
    mean.interior_jerk += m.interior_jerk;
    mean.chunk_discontinuity += m.chunk_discontinuity;
    mean.boundary_accel_variance += m.boundary_accel_variance;
    mean.boundary_count += m.boundary_count;
    mean.interior_count += m.interior_count;
  }
  const double n = static_cast<double>(per_task.size());
  mean.boundary_jerk /= n;
  mean.interior_jerk /= n;
  mean.chunk_discontinuity /= n;
  mean.boundary_accel_variance /= n;
  return mean;
}

}  // namespace seam
