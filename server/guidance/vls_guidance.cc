#include "server/guidance/vls_guidance.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam {

Result<std::unique_ptr<VlsGuidance>> VlsGuidance::Create(const VlsOptions& options,
                                                         const ChunkGeometry& geometry,
                                                         std::vector<float> tail,
                                                         int tail_rows) {
  SEAM_RETURN_IF_ERROR(CheckGeometry(geometry));
  const int horizon = geometry.horizon;
  const int real_dims = geometry.real_action_dim;
  if (!std::isfinite(options.lambda) || options.lambda < 0.0 || options.lambda > kMaxLambda) {
    return InvalidArgumentError("guidance.lambda must be in [0, 0.5], got " +
                                std::to_string(options.lambda));
  }
  if (options.window < 1 || options.window > horizon) {
    return InvalidArgumentError("guidance.window (M) must be in [1, " + std::to_string(horizon) +
                                "], got " + std::to_string(options.window));
  }
  SEAM_RETURN_IF_ERROR(CheckTail(geometry, tail, tail_rows));
  SEAM_RETURN_IF_ERROR(CheckInferenceDelay(options.inference_delay, tail_rows));
  SEAM_ASSIGN_OR_RETURN(std::vector<int> dims, SortedGuidedDims(options.dims, real_dims));

  // Extend(a_tail, H): keep the tail, then repeat its last row up to H rows.
  std::vector<float> prior(static_cast<size_t>(horizon) * real_dims);
  for (int h = 0; h < horizon; ++h) {
    const int source = std::min(h, tail_rows - 1);
    std::copy_n(tail.begin() + static_cast<ptrdiff_t>(source) * real_dims, real_dims,
                prior.begin() + static_cast<ptrdiff_t>(h) * real_dims);
  }
  const int window = std::min(options.window + options.inference_delay, tail_rows);
  return std::unique_ptr<VlsGuidance>(
      new VlsGuidance(options.lambda, window, std::move(dims), std::move(prior), geometry));
}

void VlsGuidance::AfterEulerStep(const StepContext& ctx, const RowStep& row) const {
  if (lambda_ == 0.0) return;  // exactly the baseline
  const int action_dim = row.action_dim;
  const int real_dims = geometry_.real_action_dim;
  const double progress = 1.0 - ctx.t_next;  // s = 1 − t_{i+1}
  const float s = static_cast<float>(progress);
  const float step = static_cast<float>(lambda_ * progress);  // λ·s
  float* candidate = row.candidate;
  // Guided dims are almost always one contiguous run (all real dims, or a group such as
  // the position dims); that case gets a branch-free loop the compiler vectorizes.
  const bool contiguous = dims_.back() - dims_.front() + 1 == static_cast<int>(dims_.size());
  const int first = dims_.front();
  const int count = static_cast<int>(dims_.size());
  for (int h = 0; h < window_; ++h) {
    float* out = candidate + static_cast<ptrdiff_t>(h) * action_dim;
    const float* prior = prior_.data() + static_cast<ptrdiff_t>(h) * real_dims;
    if (contiguous) {
      float* __restrict o = out + first;
      const float* __restrict p = prior + first;
      for (int j = 0; j < count; ++j) {
        const float x = o[j];
        o[j] = x + step * (-2.0f * (x - s * p[j]));
      }
      continue;
    }
    for (const int d : dims_) {
      const float x = out[d];
      out[d] = x + step * (-2.0f * (x - s * prior[d]));
    }
  }
}

}  // namespace seam
