// VlsGuidance: SEAM's Velocity-guided Loss Steering, a closed-form correction after each
// Euler step that pulls the first M overlap actions toward the previous chunk's tail.
//
// Contract (the seed paper's algorithm table, in this project's time convention)
// - Aligned prior a_al = the tail extended to H rows by repeating its last row.
// - After each Euler candidate x̃_{i+1}, with s = 1 − t_{i+1}, on rows h < M_eff and on the
//   guided dims d only:
//       r = s·a_al[h, d];   g = −2·(x̃[h, d] − r);   x[h, d] = x̃[h, d] + λ·s·g.
//   Everything else keeps its Euler value bit-for-bit. No network backward pass.
// - M_eff = min(M + d, tail rows): the paper guides at most the overlap it actually has.
//   d is the inference delay (asynchronous execution; 0 = synchronous, the paper's only
//   case): the first d rows of the new chunk are never executed, because the previous
//   chunk keeps running while the request is in flight, so the window is extended by d
//   to keep M guided rows among those that will be executed. The prior itself is not
//   shifted: the tail already starts at the new chunk's row 0 (the observation's step).
// - λ = 0 leaves the candidate untouched, so the row is exactly the baseline.
// - Units: the tail is in the model's normalized action space, [tail_rows, real_dims].
// - Valid parameters: 0 ≤ λ ≤ 0.5 (at most 2λs ≤ 1, i.e. the update is a blend between
//   the candidate and the target and never overshoots it), 1 ≤ M ≤ H, guided dims unique
//   and within the real dims, 1 ≤ tail rows ≤ H, finite tail values, 0 ≤ d ≤ tail rows.
// Cost: O(M·|dims|) scalar operations per step on raw memory (sub-microsecond at M = 20,
// D = 32), which is what keeps SEAM's denoising cost at the baseline's.
// Thread-safety: immutable after Create; AfterEulerStep is safe to call concurrently.
#pragma once

#include <memory>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance.h"
#include "server/guidance/guidance_inputs.h"

namespace seam {

struct VlsOptions {
  double lambda = 0.1;    // λ, the paper's default
  int window = 20;        // M, the paper's default
  std::vector<int> dims;  // guided real dims; empty means all real dims
  int inference_delay = 0;  // d: rows the robot will not execute; widens the window by d
};

class VlsGuidance final : public Guidance {
 public:
  static constexpr std::string_view kName = "seam";
  static constexpr double kMaxLambda = 0.5;

  // `tail` is row-major [tail_rows, real_action_dim], normalized. Errors name the field.
  static Result<std::unique_ptr<VlsGuidance>> Create(const VlsOptions& options,
                                                     const ChunkGeometry& geometry,
                                                     std::vector<float> tail, int tail_rows);

  std::string_view Name() const override { return kName; }
  GuidanceHooks Hooks() const override { return {false, false, true}; }
  void AfterEulerStep(const StepContext& ctx, const RowStep& row) const override;

  double lambda() const { return lambda_; }
  int effective_window() const { return window_; }
  const std::vector<int>& dims() const { return dims_; }
  // [horizon, real_action_dim], the tail extended by repeating its last row.
  const std::vector<float>& aligned_prior() const { return prior_; }

 private:
  VlsGuidance(double lambda, int window, std::vector<int> dims, std::vector<float> prior,
              const ChunkGeometry& geometry)
      : lambda_(lambda), window_(window), dims_(std::move(dims)), prior_(std::move(prior)),
        geometry_(geometry) {}

  double lambda_;
  int window_;              // M_eff
  std::vector<int> dims_;   // sorted, unique
  std::vector<float> prior_;
  ChunkGeometry geometry_;
};

}  // namespace seam
