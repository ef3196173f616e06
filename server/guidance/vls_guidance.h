// VlsGuidance: SEAM's Velocity-guided Loss Steering, a closed-form correction after each
// Euler step that pulls the first M overlap actions toward the previous chunk's tail.
//
// Contract (the seed paper's algorithm table, in this project's time convention, plus
// the schedules below, which default to the paper's)
// - Aligned prior a_al = the tail extended to H rows by repeating its last row.
// - After each Euler candidate x̃_{i+1}, with s = 1 − t_{i+1}, on the guided rows
//   h ∈ [start, M_eff) and the guided dims d only:
//       r = s·a_al[h, d];   g = −2·(x̃[h, d] − r);   x[h, d] = x̃[h, d] + κ_i·w_h·γ_i·g.
//   Everything else keeps its Euler value bit-for-bit. No network backward pass.
//   * κ_i, the time schedule: "linear" λ·s (the paper's), "quadratic" λ·s², or "late"
//     λ·s on the last `late_steps` of the N steps and 0 before them.
//   * w_h, the row profile, with u = max(0, h − d) the row's distance from the join (d the
//     inference delay below, so u = 0 is the first executed row): "flat" 1 (the paper's),
//     "linear" max(0, 1 − u/τ), "cosine" ½(1 + cos(π·u/τ)) for u < τ else 0, "exp"
//     exp(−u/τ); τ = `taper`, in rows.
//   * γ_i, the disagreement gate, with threshold τ_g in normalized action units (0 = off,
//     γ = 1): δ = the RMS over the guided rows and dims of (x̂0 − a_al), where
//     x̂0 = x_i − t_i·v(x_i, t_i) is the step's clean-action estimate; γ_i = exp(−(δ/τ_g)²).
//     A chunk whose overlap has left the prior (another route, on purpose) is let go.
//   Since 0 ≤ w, γ ≤ 1 and κ ≤ λ ≤ 0.5, every update is a blend between the candidate and
//   r that never overshoots r (2κwγ ≤ 1).
// - M_eff = min(M + d, tail rows): the paper guides at most the overlap it actually has.
//   d is the inference delay (asynchronous execution; 0 = synchronous, the paper's only
//   case): the first d rows of the new chunk are never executed, because the previous
//   chunk keeps running while the request is in flight, so the window is extended by d
//   to keep M guided rows among those that will be executed. The prior itself is not
//   shifted: the tail already starts at the new chunk's row 0 (the observation's step).
//   `start` (default 0) skips the window's first rows; it must be < M_eff.
// - λ = 0 leaves the candidate untouched, so the row is exactly the baseline.
// - Units: the tail is in the model's normalized action space, [tail_rows, real_dims].
// - Valid parameters: 0 ≤ λ ≤ 0.5, 1 ≤ M ≤ H, 0 ≤ start < M_eff, τ > 0 for a profile
//   other than flat, 1 ≤ late_steps for "late", finite τ_g ≥ 0, guided dims unique and
//   within the real dims, 1 ≤ tail rows ≤ H, finite tail values, 0 ≤ d ≤ tail rows.
// Cost: O(M·|dims|) scalar operations per step on raw memory (twice that with the gate),
// which keeps SEAM's denoising cost at the baseline's (measured: docs/methods.md, "Their
// cost in the denoising loop").
// Thread-safety: immutable after Create; AfterEulerStep is safe to call concurrently.
#pragma once

#include <memory>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance.h"
#include "server/guidance/guidance_inputs.h"

namespace seam {

// The row profile w_h and the time schedule κ_i of the contract above.
enum class VlsRowProfile { kFlat, kLinear, kCosine, kExponential };
enum class VlsTimeSchedule { kLinear, kQuadratic, kLate };

// "flat", "linear", "cosine", "exp"; and "linear", "quadratic", "late".
std::string_view VlsRowProfileName(VlsRowProfile profile);
std::string_view VlsTimeScheduleName(VlsTimeSchedule schedule);
// INVALID_ARGUMENT naming `field` and the accepted names for any other text.
Result<VlsRowProfile> ParseVlsRowProfile(std::string_view text, std::string_view field);
Result<VlsTimeSchedule> ParseVlsTimeSchedule(std::string_view text, std::string_view field);

struct VlsOptions {
  double lambda = 0.1;      // λ, the paper's default
  int window = 20;          // M, the paper's default
  std::vector<int> dims;    // guided real dims; empty means all real dims
  int inference_delay = 0;  // d: rows the robot will not execute; widens the window by d
  int window_start = 0;     // first guided row (0-based); rows before it are not guided
  VlsRowProfile profile = VlsRowProfile::kFlat;
  double taper = 0.0;  // τ in rows, for every profile but flat
  VlsTimeSchedule schedule = VlsTimeSchedule::kLinear;
  int late_steps = 0;  // "late": how many final Euler steps are guided
  double gate = 0.0;   // τ_g in normalized action units; 0 = no gate
};

class VlsGuidance final : public Guidance {
 public:
  static constexpr std::string_view kName = "seam";
  static constexpr double kMaxLambda = 0.5;

  // `tail` is row-major [tail_rows, real_action_dim], normalized. Errors name the field.
  static Result<std::unique_ptr<VlsGuidance>> Create(const VlsOptions& options, const ChunkGeometry& geometry,
                                                     std::vector<float> tail, int tail_rows);

  std::string_view Name() const override { return kName; }
  GuidanceHooks Hooks() const override { return {false, false, true}; }
  void AfterEulerStep(const StepContext& ctx, const RowStep& row) const override;

  double lambda() const { return lambda_; }
  int effective_window() const { return window_; }
  int window_start() const { return options_.window_start; }
  const VlsOptions& options() const { return options_; }
  const std::vector<int>& dims() const { return dims_; }
  // [horizon, real_action_dim], the tail extended by repeating its last row.
  const std::vector<float>& aligned_prior() const { return prior_; }
  // w_h for h in [0, M_eff): 0 before `start`.
  const std::vector<float>& row_weights() const { return row_weights_; }
  // κ_i·γ_i for one step (γ = 1 without a gate); exposed for tests and telemetry.
  double StepStrength(const StepContext& ctx, const RowStep& row) const;

 private:
  VlsGuidance(const VlsOptions& options, int window, std::vector<int> dims, std::vector<float> prior,
              std::vector<float> row_weights, const ChunkGeometry& geometry)
      : options_(options),
        lambda_(options.lambda),
        window_(window),
        dims_(std::move(dims)),
        prior_(std::move(prior)),
        row_weights_(std::move(row_weights)),
        geometry_(geometry) {}

  // δ of the contract: RMS of x̂0 − a_al over the guided rows and dims.
  double Disagreement(const StepContext& ctx, const RowStep& row) const;

  VlsOptions options_;
  double lambda_;
  int window_;             // M_eff
  std::vector<int> dims_;  // sorted, unique
  std::vector<float> prior_;
  std::vector<float> row_weights_;  // [window_]
  ChunkGeometry geometry_;
};

}  // namespace seam
