// Checks shared by every guidance factory: chunk geometry, the previous chunk's tail, the
// guided dims and the inference delay. Each error is INVALID_ARGUMENT naming the field as
// a request spells it ("guidance.dims", "inference_delay", "tail[3][1]").
// Thread-safety: pure functions.
#pragma once

#include <vector>

#include "common/status.h"

namespace seam {

// The chunk geometry guidance needs, from the bundle manifest.
struct ChunkGeometry {
  int horizon = 0;          // H
  int action_dim = 0;       // D, padded
  int real_action_dim = 0;  // the robot's dims, the first ones of D
};

Status CheckGeometry(const ChunkGeometry& geometry);

// `tail` is row-major [tail_rows, real_action_dim] with 1 ≤ tail_rows ≤ H, all finite.
Status CheckTail(const ChunkGeometry& geometry, const std::vector<float>& tail, int tail_rows);

// Sorted, unique dims within [0, real_action_dim); empty `dims` means all real dims.
Result<std::vector<int>> SortedGuidedDims(std::vector<int> dims, int real_action_dim);

// 0 ≤ d ≤ tail_rows: the delayed rows must be rows the tail covers.
Status CheckInferenceDelay(int inference_delay, int tail_rows);

}  // namespace seam
