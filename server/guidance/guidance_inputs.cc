#include "server/guidance/guidance_inputs.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam {

Status CheckGeometry(const ChunkGeometry& geometry) {
  if (geometry.horizon <= 0 || geometry.real_action_dim <= 0 || geometry.real_action_dim > geometry.action_dim) {
    return InvalidArgumentError("chunk geometry is invalid: horizon " + std::to_string(geometry.horizon) +
                                ", action_dim " + std::to_string(geometry.action_dim) + ", real_action_dim " +
                                std::to_string(geometry.real_action_dim));
  }
  return Status::Ok();
}

Status CheckTail(const ChunkGeometry& geometry, const std::vector<float>& tail, int tail_rows) {
  const int horizon = geometry.horizon;
  const int real_dims = geometry.real_action_dim;
  if (tail_rows < 1 || tail_rows > horizon) {
    return InvalidArgumentError("tail must have between 1 and " + std::to_string(horizon) + " rows, got " +
                                std::to_string(tail_rows));
  }
  if (tail.size() != static_cast<size_t>(tail_rows) * static_cast<size_t>(real_dims)) {
    return InvalidArgumentError("tail holds " + std::to_string(tail.size()) + " values; expected " +
                                std::to_string(tail_rows) + " rows x " + std::to_string(real_dims) + " real dims");
  }
  for (size_t i = 0; i < tail.size(); ++i) {
    if (!std::isfinite(tail[i])) {
      return InvalidArgumentError("tail[" + std::to_string(i / static_cast<size_t>(real_dims)) + "][" +
                                  std::to_string(i % static_cast<size_t>(real_dims)) + "] is not finite");
    }
  }
  return Status::Ok();
}

Result<std::vector<int>> SortedGuidedDims(std::vector<int> dims, int real_action_dim) {
  if (dims.empty()) {
    dims.resize(static_cast<size_t>(real_action_dim));
    for (int d = 0; d < real_action_dim; ++d) dims[static_cast<size_t>(d)] = d;
  }
  std::sort(dims.begin(), dims.end());
  for (size_t i = 0; i < dims.size(); ++i) {
    if (dims[i] < 0 || dims[i] >= real_action_dim) {
      return InvalidArgumentError("guidance.dims entry " + std::to_string(dims[i]) +
                                  " is outside the real action dims [0, " + std::to_string(real_action_dim) + ")");
    }
    if (i > 0 && dims[i] == dims[i - 1]) {
      return InvalidArgumentError("guidance.dims lists dim " + std::to_string(dims[i]) + " twice");
    }
  }
  return dims;
}

Status CheckInferenceDelay(int inference_delay, int tail_rows) {
  if (inference_delay < 0 || inference_delay > tail_rows) {
    return InvalidArgumentError("inference_delay must be in [0, " + std::to_string(tail_rows) +
                                "] (the previous tail's rows), got " + std::to_string(inference_delay));
  }
  return Status::Ok();
}

}  // namespace seam
