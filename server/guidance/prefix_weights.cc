#include "server/guidance/prefix_weights.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

namespace seam {

std::string_view PrefixScheduleName(PrefixSchedule schedule) {
  switch (schedule) {
    case PrefixSchedule::kExp: return "exp";
    case PrefixSchedule::kLinear: return "linear";
    case PrefixSchedule::kOnes: return "ones";
    case PrefixSchedule::kZeros: return "zeros";
  }
  return "unknown";
}

Result<PrefixSchedule> ParsePrefixSchedule(std::string_view name) {
  for (PrefixSchedule s :
       {PrefixSchedule::kExp, PrefixSchedule::kLinear, PrefixSchedule::kOnes, PrefixSchedule::kZeros}) {
    if (name == PrefixScheduleName(s)) return s;
  }
  return InvalidArgumentError("guidance.schedule '" + std::string(name) +
                              "' is unknown; RTC and BID take exp, linear, ones or zeros");
}

Result<std::vector<float>> PrefixWeights(int horizon, int inference_delay, int guided_end, PrefixSchedule schedule) {
  if (guided_end < 0 || guided_end > horizon) {
    return InvalidArgumentError("guided end (the tail's length) must be in [0, " + std::to_string(horizon) + "], got " +
                                std::to_string(guided_end));
  }
  if (inference_delay < 0 || inference_delay > guided_end) {
    return InvalidArgumentError("inference_delay must be in [0, " + std::to_string(guided_end) +
                                "] (the previous tail's rows), got " + std::to_string(inference_delay));
  }
  const double e_minus_1 = std::exp(1.0) - 1.0;
  std::vector<float> weights(static_cast<size_t>(horizon), 0.0f);
  for (int i = 0; i < guided_end; ++i) {
    double w = 1.0;
    if (i >= inference_delay) {
      const double c = static_cast<double>(guided_end - i) / (guided_end - inference_delay + 1);
      switch (schedule) {
        case PrefixSchedule::kExp: w = c * std::expm1(c) / e_minus_1; break;
        case PrefixSchedule::kLinear: w = c; break;
        case PrefixSchedule::kOnes: w = 1.0; break;
        case PrefixSchedule::kZeros: w = 0.0; break;
      }
    }
    weights[static_cast<size_t>(i)] = static_cast<float>(w);
  }
  return weights;
}

double RtcGuidanceWeight(double t, double beta) {
  if (t >= 1.0 || t <= 0.0) return beta;  // the 1/r² weight diverges at both ends
  const double inverse_r2 = (t * t + (1.0 - t) * (1.0 - t)) / (t * (1.0 - t));
  return std::min(beta, inverse_r2);
}

std::vector<float> ShiftedTarget(const std::vector<float>& tail, int tail_rows, int real_dims, int horizon) {
  std::vector<float> target(static_cast<size_t>(horizon) * static_cast<size_t>(real_dims), 0.0f);
  const size_t rows = static_cast<size_t>(std::min(tail_rows, horizon));
  std::copy_n(tail.begin(), rows * static_cast<size_t>(real_dims), target.begin());
  return target;
}

Result<PrefixTarget> MakePrefixTarget(const ChunkGeometry& geometry, const std::vector<float>& tail, int tail_rows,
                                      std::vector<int> dims, int inference_delay, PrefixSchedule schedule) {
  SEAM_RETURN_IF_ERROR(CheckTail(geometry, tail, tail_rows));
  SEAM_RETURN_IF_ERROR(CheckInferenceDelay(inference_delay, tail_rows));
  PrefixTarget out;
  SEAM_ASSIGN_OR_RETURN(out.dims, SortedGuidedDims(std::move(dims), geometry.real_action_dim));
  SEAM_ASSIGN_OR_RETURN(out.weights, PrefixWeights(geometry.horizon, inference_delay, tail_rows, schedule));
  out.geometry = geometry;
  out.schedule = schedule;
  out.inference_delay = inference_delay;
  out.guided_end = tail_rows;
  out.target = ShiftedTarget(tail, tail_rows, geometry.real_action_dim, geometry.horizon);
  return out;
}

}  // namespace seam
