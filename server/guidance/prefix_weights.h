// RTC's building blocks, shared by RTC (rtc_guidance.h) and BID (bid_selection.h): the
// prefix weights W over the new chunk, the guidance weight w(t) and the target Y.
// Formulas as in /work/shared/reference/cross-chunk-methods.md, in this project's time
// convention (x_t = (1 − t)·x0 + t·ε, t from 1 to 0).
//
// Contract
// - PrefixWeights(H, d, end, schedule) returns W [H] with end = the guided end, H − K,
//   i.e. the length L of the previous chunk's unexecuted tail:
//     w_i = 1                                  for i < d (rows frozen by the delay),
//     w_i = f(c_i), c_i = (end − i)/(end − d + 1) for d ≤ i < end,
//     w_i = 0                                  for i ≥ end,
//   with f(c) = c·(eᶜ − 1)/(e − 1) for "exp" (the RTC paper's), f(c) = c for "linear";
//   "ones" is 1 for every i < end, "zeros" is [i < d]. Requires 0 ≤ d ≤ end ≤ H.
//   Worked example (H = 50, d = 4, K = 25, exp): 1, 1, 1, 1, .887, .784, .689, …, .001,
//   then 0 from i = 25.
// - RtcGuidanceWeight(t, β) = β at t = 1, else min(β, (t² + (1 − t)²)/(t·(1 − t))):
//   ΠGDM's 1/r² weighting, clipped at β (so t = 0 also gives β).
// - ShiftedTarget: Y = the tail (already in the new chunk's frame: its row 0 is the new
//   chunk's row 0) zero-padded to H rows, [H, real_action_dim] row-major, normalized
//   units.
// - MakePrefixTarget: what RTC and BID both compare a chunk with, built once per request:
//   the tail, d and dims checked (guidance_inputs.h), then W, Y and the sorted dims. The
//   geometry must already have passed CheckGeometry.
// Thread-safety: pure functions.
#pragma once

#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance_inputs.h"

namespace seam {

enum class PrefixSchedule { kExp, kLinear, kOnes, kZeros };

// "exp", "linear", "ones", "zeros".
std::string_view PrefixScheduleName(PrefixSchedule schedule);
// INVALID_ARGUMENT naming guidance.schedule for anything else.
Result<PrefixSchedule> ParsePrefixSchedule(std::string_view name);

Result<std::vector<float>> PrefixWeights(int horizon, int inference_delay, int guided_end, PrefixSchedule schedule);

double RtcGuidanceWeight(double t, double beta);

// `tail` is [tail_rows, real_dims] row-major; tail_rows ≤ horizon.
std::vector<float> ShiftedTarget(const std::vector<float>& tail, int tail_rows, int real_dims, int horizon);

struct PrefixTarget {
  ChunkGeometry geometry;
  PrefixSchedule schedule = PrefixSchedule::kExp;
  int inference_delay = 0;     // d
  int guided_end = 0;          // L, the tail's rows
  std::vector<float> weights;  // W [H]
  std::vector<float> target;   // Y [H, real_action_dim]
  std::vector<int> dims;       // sorted, unique
};

Result<PrefixTarget> MakePrefixTarget(const ChunkGeometry& geometry, const std::vector<float>& tail, int tail_rows,
                                      std::vector<int> dims, int inference_delay, PrefixSchedule schedule);

}  // namespace seam
