// Guidance: a per-row strategy that steers the Euler state inside the denoising loop.
//
// Contract
// - A guidance uses one or both of two hooks per Euler step, and says which in Hooks()
//   (asked once per Sample call, so the sampler skips the hooks a row does not use):
//   1. Velocity guidance (RTC, ΠGDM-style), before the candidate is final:
//      a. VelocityResidual: given x_i and v = v(x_i, t_i), the guidance writes the
//         residual r [horizon, action_dim] for every entry (zero where it does not guide).
//      b. The sampler forms J_fᵀ·r, the vector-Jacobian product of the expert's velocity
//         with respect to x at (x_i, t_i), by a backward pass through the expert, only
//         when Hooks().vector_jacobian_product; otherwise it passes null.
//      c. CorrectStep: the guidance rewrites the Euler candidate x̃_{i+1} from r and
//         (possibly null) J_fᵀ·r. The candidate it receives is the plain Euler one.
//   2. AfterEulerStep (SEAM / VLS), after the candidate (and any velocity guidance) is
//      formed: the guidance may rewrite entries of `candidate` in place.
//   Every entry a guidance does not write keeps its Euler value bit-for-bit, so a row
//   whose guidance does nothing is bit-identical to the baseline.
// - All arrays are float32, row-major [horizon, action_dim] in the model's normalized
//   action space (padded width D). Only the robot's real dims are ever guided directly
//   (a vector-Jacobian product may spread a correction to any entry).
// - Time follows x_t = (1 − t)·x0 + t·ε: t runs from 1 (noise) to 0 (actions).
// - A row without guidance is represented by a null Guidance pointer.
// Thread-safety: the hooks are const and touch only the row (and buffers) they are given,
// so one Guidance object may serve concurrent samplers; instances are immutable after
// Create.
#pragma once

#include <string_view>

namespace seam {

// Where the sampler stands in the loop when it calls a guidance.
struct StepContext {
  int step = 0;         // i, 0-based
  int num_steps = 0;    // N
  double t_now = 1.0;   // t_i
  double t_next = 0.0;  // t_{i+1}
};

// One row's Euler state for one step. Pointers stay valid for the call only.
struct RowStep {
  const float* x_now = nullptr;     // x_i            [horizon, action_dim]
  const float* velocity = nullptr;  // v(x_i, t_i)    [horizon, action_dim]
  float* candidate = nullptr;       // x̃_{i+1}, rewritten in place
  int horizon = 0;
  int action_dim = 0;
};

// Which hooks a guidance implements; see the contract above.
struct GuidanceHooks {
  bool velocity = false;                 // VelocityResidual + CorrectStep
  bool vector_jacobian_product = false;  // CorrectStep needs J_fᵀ·r (only with velocity)
  bool after_euler_step = false;         // AfterEulerStep
};

class Guidance {
 public:
  virtual ~Guidance() = default;

  // Stable method name as it appears in requests, metrics and benchmark JSON.
  virtual std::string_view Name() const = 0;

  virtual GuidanceHooks Hooks() const = 0;

  // Velocity hook, step a: writes all horizon·action_dim entries of `residual`.
  virtual void VelocityResidual(const StepContext& /*ctx*/, const RowStep& /*row*/, float* /*residual*/) const {}
  // Velocity hook, step c: `vjp` is J_fᵀ·residual, or null without the Jacobian.
  virtual void CorrectStep(const StepContext& /*ctx*/, const RowStep& /*row*/, const float* /*residual*/,
                           const float* /*vjp*/) const {}

  virtual void AfterEulerStep(const StepContext& /*ctx*/, const RowStep& /*row*/) const {}
};

}  // namespace seam
