// RtcGuidance: real-time chunking (Black et al. 2025), ΠGDM-style inpainting guidance
// toward the previous chunk, in both variants: with the true vector-Jacobian product
// through the expert ("rtc") and without it ("rtc-nojac", g = r, as LeRobot ships it).
//
// Contract (velocity hook of guidance.h; reference note cross-chunk-methods.md)
// - At each Euler step i, t = t_i, v = v(x_i, t):
//       x̂0 = x − t·v                         (the denoised estimate)
//       r  = W ⊙ (Y − x̂0)                    (guided real dims only; 0 elsewhere)
//       g  = r − t·J_fᵀ·r   ("rtc")   or   g = r   ("rtc-nojac")
//       x_{i+1} = x_i − Δ·(v − w(t)·g) = x̃_{i+1} + Δ·w(t)·g,   Δ = t_i − t_{i+1} = 1/N
//   with W = PrefixWeights(H, d, L, schedule), Y = ShiftedTarget(tail), w = RtcGuidanceWeight
//   (prefix_weights.h). The Jacobian variant changes every entry of the row (J_f mixes
//   rows and dims); the no-Jacobian variant changes only rows i < L on the guided dims.
// - Inference delay d: w_i = 1 for the first d rows, so they are pulled hardest onto the
//   tail, which the robot executes while this request is in flight.
// - Units: the tail is in the model's normalized action space, [tail_rows, real_dims],
//   row 0 at the new chunk's row 0 (the observation's step); L = tail_rows.
// - Valid parameters: β > 0 finite, 0 ≤ d ≤ tail rows, 1 ≤ tail rows ≤ H, guided dims
//   unique within the real dims, finite tail values. Errors name the request field.
// Cost: O(H·D) scalar work per step on raw memory plus, for "rtc", the sampler's backward
// pass through the expert (about one more forward pass).
// Thread-safety: immutable after Create; the hooks are safe to call concurrently.
#pragma once

#include <memory>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance.h"
#include "server/guidance/guidance_inputs.h"
#include "server/guidance/prefix_weights.h"

namespace seam {

struct RtcOptions {
  double beta = 5.0;  // β, the paper's setting in the seed comparison
  PrefixSchedule schedule = PrefixSchedule::kExp;
  int inference_delay = 0;   // d
  bool use_jacobian = true;  // false: "rtc-nojac"
  std::vector<int> dims;     // guided real dims; empty means all real dims
};

class RtcGuidance final : public Guidance {
 public:
  static constexpr std::string_view kName = "rtc";
  static constexpr std::string_view kNoJacobianName = "rtc-nojac";

  static Result<std::unique_ptr<RtcGuidance>> Create(const RtcOptions& options, const ChunkGeometry& geometry,
                                                     std::vector<float> tail, int tail_rows);

  std::string_view Name() const override { return use_jacobian_ ? kName : kNoJacobianName; }
  GuidanceHooks Hooks() const override { return {true, use_jacobian_, false}; }
  void VelocityResidual(const StepContext& ctx, const RowStep& row, float* residual) const override;
  void CorrectStep(const StepContext& ctx, const RowStep& row, const float* residual, const float* vjp) const override;

  double beta() const { return beta_; }
  PrefixSchedule schedule() const { return prefix_.schedule; }
  int inference_delay() const { return prefix_.inference_delay; }
  bool use_jacobian() const { return use_jacobian_; }
  int guided_end() const { return prefix_.guided_end; }                  // L
  const std::vector<float>& weights() const { return prefix_.weights; }  // W [H]
  const std::vector<float>& target() const { return prefix_.target; }    // Y [H, real_dims]
  const std::vector<int>& dims() const { return prefix_.dims; }

 private:
  RtcGuidance() = default;

  double beta_ = 0;
  bool use_jacobian_ = true;
  PrefixTarget prefix_;
};

}  // namespace seam
