#include "server/guidance/rtc_guidance.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam {

Result<std::unique_ptr<RtcGuidance>> RtcGuidance::Create(const RtcOptions& options, const ChunkGeometry& geometry,
                                                         std::vector<float> tail, int tail_rows) {
  SEAM_RETURN_IF_ERROR(CheckGeometry(geometry));
  if (!std::isfinite(options.beta) || options.beta <= 0.0) {
    return InvalidArgumentError("guidance.beta must be a finite number > 0, got " + std::to_string(options.beta));
  }
  SEAM_ASSIGN_OR_RETURN(PrefixTarget prefix, MakePrefixTarget(geometry, tail, tail_rows, options.dims,
                                                              options.inference_delay, options.schedule));
  std::unique_ptr<RtcGuidance> rtc(new RtcGuidance());
  rtc->beta_ = options.beta;
  rtc->use_jacobian_ = options.use_jacobian;
  rtc->prefix_ = std::move(prefix);
  return rtc;
}

void RtcGuidance::VelocityResidual(const StepContext& ctx, const RowStep& row, float* residual) const {
  const int action_dim = row.action_dim;
  const int real_dims = prefix_.geometry.real_action_dim;
  std::fill_n(residual, static_cast<size_t>(row.horizon) * static_cast<size_t>(action_dim), 0.0f);
  const float t = static_cast<float>(ctx.t_now);
  for (int h = 0; h < prefix_.guided_end; ++h) {
    const float w = prefix_.weights[static_cast<size_t>(h)];
    const ptrdiff_t offset = static_cast<ptrdiff_t>(h) * action_dim;
    const float* x = row.x_now + offset;
    const float* v = row.velocity + offset;
    const float* y = prefix_.target.data() + static_cast<ptrdiff_t>(h) * real_dims;
    float* r = residual + offset;
    for (const int d : prefix_.dims) r[d] = w * (y[d] - (x[d] - t * v[d]));
  }
}

void RtcGuidance::CorrectStep(const StepContext& ctx, const RowStep& row, const float* residual,
                              const float* vjp) const {
  const float step = static_cast<float>((ctx.t_now - ctx.t_next) * RtcGuidanceWeight(ctx.t_now, beta_));
  float* candidate = row.candidate;
  if (vjp == nullptr) {
    // g = r is zero outside the guided block: touch only that block, so every other entry
    // keeps its Euler value bit-for-bit.
    for (int h = 0; h < prefix_.guided_end; ++h) {
      const ptrdiff_t offset = static_cast<ptrdiff_t>(h) * row.action_dim;
      for (const int d : prefix_.dims) candidate[offset + d] += step * residual[offset + d];
    }
    return;
  }
  const float t = static_cast<float>(ctx.t_now);
  const size_t size = static_cast<size_t>(row.horizon) * static_cast<size_t>(row.action_dim);
  for (size_t i = 0; i < size; ++i) candidate[i] += step * (residual[i] - t * vjp[i]);
}

}  // namespace seam
