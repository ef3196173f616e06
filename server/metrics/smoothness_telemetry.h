// SmoothnessTelemetry: live smoothness where action chunks join, per method, exported as
// Prometheus metrics, so a dashboard shows what the paper measures offline.
//
// Contract
// - One join at boundary t takes a_{t−1}, the last action the robot executed from the
//   previous chunk, and a_t, a_{t+1}, the first two actions it executes from the new
//   chunk (rows d and d+1 if the robot skips the first d rows of the new chunk because
//   of inference delay). D floats each, in robot units (denormalized, what the robot
//   executes), the same units for every method, or the means below compare nothing.
// - Per join: boundary jerk j_t = ‖a_{t+1} − 2a_t + a_{t−1}‖₂ and discontinuity
//   c_t = ‖a_t − a_{t−1}‖₂. These are exactly the per-boundary samples that the paper's
//   BJ and CD average (tools/metrics/smoothness_metrics.h), so the running means here
//   are BJ and CD pooled over every join this server has seen for that method.
// - a_{t−2} is not taken: both definitions are centred at the boundary t and use only
//   a_{t−1}, a_t, a_{t+1}. (The jerk centred at t−1 would need it, but the paper does not
//   count that centre as a boundary.)
// - Metrics, each labelled {method}, registered on the registry passed to Create:
//     seam_joins_total                  counter, joins recorded
//     seam_join_boundary_jerk_mean      gauge, mean j_t since start (BJ)
//     seam_join_discontinuity_mean      gauge, mean c_t since start (CD)
//     seam_join_boundary_jerk           histogram of j_t, robot units
//     seam_join_discontinuity           histogram of c_t, robot units
//   For a mean over a recent window rather than since start, use the histograms:
//   rate(seam_join_boundary_jerk_sum[5m]) / rate(seam_join_boundary_jerk_count[5m]).
// - A join with dim < 1, a null pointer or a non-finite value is INVALID_ARGUMENT and is
//   not recorded.
// - The method label is used as given, bytes unchecked (prometheus-cpp writes label values
//   as they are, escaping only backslash, quote and newline): callers bound its cardinality and keep
//   it valid UTF-8, as ServerMetrics does (its labels are [A-Za-z0-9_.-] tokens).
// Thread-safety: RecordJoin and Summary may be called concurrently from any thread. Per
// method, a small mutex keeps the sums, the count and the two mean gauges consistent with
// one another; joins arrive once per chunk (tens per second), so it is never hot, and
// different methods only share the lookup of their state (a shared lock). Each histogram
// observation also takes that histogram's own mutex (prometheus-cpp).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/metrics/metrics_registry.h"

namespace seam {

// The two numbers of one join, robot units.
struct JoinSample {
  double boundary_jerk = 0.0;  // ‖a_{t+1} − 2a_t + a_{t−1}‖₂
  double discontinuity = 0.0;  // ‖a_t − a_{t−1}‖₂
};

// `previous_last` = a_{t−1}, [dim]; `new_head` = a_t then a_{t+1}, row-major [2, dim]
// (so a pointer to row d of a row-major chunk works as is). Computed in double.
Result<JoinSample> ComputeJoin(const float* previous_last, const float* new_head, int dim);

// The bucket upper bounds used by default for both histograms: a 1-2-5 series from 1e-5
// to 10 robot units (radians or metres per control step cover that range).
std::vector<double> DefaultSmoothnessBuckets();

struct SmoothnessTelemetryOptions {
  std::vector<double> buckets = DefaultSmoothnessBuckets();
};

class SmoothnessTelemetry {
 public:
  // Registers the five families on `registry`, which must outlive this object. Fails if
  // the names are taken or the buckets are invalid.
  static Result<std::unique_ptr<SmoothnessTelemetry>> Create(MetricsRegistry* registry,
                                                             const SmoothnessTelemetryOptions& options = {});

  // Computes the join (see ComputeJoin), records it under `method`, and returns it.
  Result<JoinSample> RecordJoin(std::string_view method, const float* previous_last, const float* new_head, int dim);

  struct MethodSummary {
    double mean_boundary_jerk = 0.0;
    double mean_discontinuity = 0.0;
    uint64_t joins = 0;
  };
  // What the gauges show for `method`; nullopt if it never recorded a join.
  std::optional<MethodSummary> Summary(std::string_view method) const;

 private:
  struct MethodState {
    std::mutex mu;
    double jerk_sum = 0.0;           // guarded by mu
    double discontinuity_sum = 0.0;  // guarded by mu
    uint64_t joins = 0;              // guarded by mu
    prometheus::Counter* joins_total = nullptr;
    prometheus::Gauge* jerk_mean = nullptr;
    prometheus::Gauge* discontinuity_mean = nullptr;
    prometheus::Histogram* jerk_histogram = nullptr;
    prometheus::Histogram* discontinuity_histogram = nullptr;
  };

  SmoothnessTelemetry() = default;
  Result<MethodState*> StateFor(std::string_view method);

  CounterFamily* joins_total_ = nullptr;
  GaugeFamily* jerk_mean_ = nullptr;
  GaugeFamily* discontinuity_mean_ = nullptr;
  HistogramFamily* jerk_histogram_ = nullptr;
  HistogramFamily* discontinuity_histogram_ = nullptr;

  mutable std::shared_mutex mu_;
  std::map<std::string, std::unique_ptr<MethodState>, std::less<>> methods_;  // guarded by mu_
};

}  // namespace seam
