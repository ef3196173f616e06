#include "server/metrics/smoothness_telemetry.h"

#include <cmath>
#include <utility>

namespace seam {

Result<JoinSample> ComputeJoin(const float* previous_last, const float* new_head, int dim) {
  if (dim < 1) {
    return InvalidArgumentError("join: action dim must be at least 1, got " + std::to_string(dim));
  }
  if (previous_last == nullptr || new_head == nullptr) {
    return InvalidArgumentError("join: null action pointer");
  }
  const float* a_t = new_head;
  const float* a_next = new_head + dim;
  double jerk_sq = 0.0;
  double step_sq = 0.0;
  for (int d = 0; d < dim; ++d) {
    const double prev = previous_last[d];
    const double now = a_t[d];
    const double next = a_next[d];
    if (!std::isfinite(prev) || !std::isfinite(now) || !std::isfinite(next)) {
      return InvalidArgumentError("join: non-finite action value in dim " + std::to_string(d));
    }
    const double second_difference = next - 2.0 * now + prev;
    const double first_difference = now - prev;
    jerk_sq += second_difference * second_difference;
    step_sq += first_difference * first_difference;
  }
  return JoinSample{std::sqrt(jerk_sq), std::sqrt(step_sq)};
}

std::vector<double> DefaultSmoothnessBuckets() {
  return {1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0};
}

Result<std::unique_ptr<SmoothnessTelemetry>> SmoothnessTelemetry::Create(MetricsRegistry* registry,
                                                                         const SmoothnessTelemetryOptions& options) {
  if (registry == nullptr) return InvalidArgumentError("SmoothnessTelemetry: null registry");
  std::unique_ptr<SmoothnessTelemetry> telemetry(new SmoothnessTelemetry());
  const std::vector<std::string> by_method = {"method"};
  SEAM_ASSIGN_OR_RETURN(
      telemetry->joins_total_,
      registry->AddCounter("seam_joins_total", "Chunk joins recorded for smoothness telemetry.", by_method));
  SEAM_ASSIGN_OR_RETURN(telemetry->jerk_mean_,
                        registry->AddGauge("seam_join_boundary_jerk_mean",
                                           "Mean boundary jerk |a[t+1] - 2a[t] + a[t-1]| over all joins since "
                                           "start (the paper's BJ), robot units.",
                                           by_method));
  SEAM_ASSIGN_OR_RETURN(telemetry->discontinuity_mean_,
                        registry->AddGauge("seam_join_discontinuity_mean",
                                           "Mean chunk discontinuity |a[t] - a[t-1]| over all joins since start "
                                           "(the paper's CD), robot units.",
                                           by_method));
  SEAM_ASSIGN_OR_RETURN(telemetry->jerk_histogram_,
                        registry->AddHistogram("seam_join_boundary_jerk",
                                               "Boundary jerk |a[t+1] - 2a[t] + a[t-1]| per chunk join, robot units.",
                                               by_method, options.buckets));
  SEAM_ASSIGN_OR_RETURN(telemetry->discontinuity_histogram_,
                        registry->AddHistogram("seam_join_discontinuity",
                                               "Chunk discontinuity |a[t] - a[t-1]| per chunk join, robot units.",
                                               by_method, options.buckets));
  return telemetry;
}

Result<SmoothnessTelemetry::MethodState*> SmoothnessTelemetry::StateFor(std::string_view method) {
  {
    std::shared_lock<std::shared_mutex> lock(mu_);
    const auto it = methods_.find(method);
    if (it != methods_.end()) return it->second.get();
  }
  // Resolve the children before taking our own lock; the families lock internally.
  auto state = std::make_unique<MethodState>();
  SEAM_ASSIGN_OR_RETURN(state->joins_total, joins_total_->WithLabels({method}));
  SEAM_ASSIGN_OR_RETURN(state->jerk_mean, jerk_mean_->WithLabels({method}));
  SEAM_ASSIGN_OR_RETURN(state->discontinuity_mean, discontinuity_mean_->WithLabels({method}));
  SEAM_ASSIGN_OR_RETURN(state->jerk_histogram, jerk_histogram_->WithLabels({method}));
  SEAM_ASSIGN_OR_RETURN(state->discontinuity_histogram, discontinuity_histogram_->WithLabels({method}));
  std::unique_lock<std::shared_mutex> lock(mu_);
  // A racing thread may have inserted it first; emplace keeps that one, and both point at
  // the same children anyway.
  const auto inserted = methods_.emplace(std::string(method), std::move(state));
  return inserted.first->second.get();
}

Result<JoinSample> SmoothnessTelemetry::RecordJoin(std::string_view method, const float* previous_last,
                                                   const float* new_head, int dim) {
  SEAM_ASSIGN_OR_RETURN(const JoinSample sample, ComputeJoin(previous_last, new_head, dim));
  SEAM_ASSIGN_OR_RETURN(MethodState * state, StateFor(method));
  state->jerk_histogram->Observe(sample.boundary_jerk);
  state->discontinuity_histogram->Observe(sample.discontinuity);
  std::lock_guard<std::mutex> lock(state->mu);
  state->jerk_sum += sample.boundary_jerk;
  state->discontinuity_sum += sample.discontinuity;
  ++state->joins;
  const double n = static_cast<double>(state->joins);
  // Set under the lock: two racing joins could otherwise leave a gauge holding the mean
  // of an older sum, last writer winning.
  state->jerk_mean->Set(state->jerk_sum / n);
  state->discontinuity_mean->Set(state->discontinuity_sum / n);
  state->joins_total->Increment();
  return sample;
}

std::optional<SmoothnessTelemetry::MethodSummary> SmoothnessTelemetry::Summary(std::string_view method) const {
  MethodState* state = nullptr;
  {
    std::shared_lock<std::shared_mutex> lock(mu_);
    const auto it = methods_.find(method);
    if (it == methods_.end()) return std::nullopt;
    state = it->second.get();
  }
  std::lock_guard<std::mutex> lock(state->mu);
  if (state->joins == 0) return std::nullopt;
  const double n = static_cast<double>(state->joins);
  return MethodSummary{state->jerk_sum / n, state->discontinuity_sum / n, state->joins};
}

}  // namespace seam
