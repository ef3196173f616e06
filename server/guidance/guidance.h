// Guidance: a per-row strategy that corrects the Euler state inside the denoising loop.
//
// Contract
// - The sampler calls AfterEulerStep once per row per Euler step, after it has formed
//   the Euler candidate x̃_{i+1} = x_i + (t_{i+1} − t_i)·v(x_i, t_i). The guidance may
//   rewrite entries of `candidate` in place; every entry it does not write keeps its
//   Euler value bit-for-bit, so a row whose guidance does nothing is bit-identical to
//   the baseline.
// - All arrays are float32, row-major [horizon, action_dim] in the model's normalized
//   action space (padded width D). Only the robot's real dims are ever guided.
// - Time follows x_t = (1 − t)·x0 + t·ε: t runs from 1 (noise) to 0 (actions).
// - A row without guidance is represented by a null Guidance pointer.
// Thread-safety: AfterEulerStep is const and touches only the row it is given, so one
// Guidance object may serve concurrent samplers; instances are immutable after Create.
#pragma once

#include <string_view>

namespace seam {

// Where the sampler stands in the loop when it calls a guidance.
struct StepContext {
  int step = 0;        // i, 0-based
  int num_steps = 0;   // N
  double t_now = 1.0;  // t_i
  double t_next = 0.0; // t_{i+1}
};

// One row's Euler state for one step. Pointers stay valid for the call only.
struct RowStep {
  const float* x_now = nullptr;     // x_i            [horizon, action_dim]
  const float* velocity = nullptr;  // v(x_i, t_i)    [horizon, action_dim]
  float* candidate = nullptr;       // x̃_{i+1}, rewritten in place
  int horizon = 0;
  int action_dim = 0;
};

class Guidance {
 public:
  virtual ~Guidance() = default;

  // Stable method name as it appears in requests, metrics and benchmark JSON.
  virtual std::string_view Name() const = 0;

  virtual void AfterEulerStep(const StepContext& ctx, const RowStep& row) const = 0;
};

}  // namespace seam
