#include "server/guidance/vls_guidance.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam {
namespace {

constexpr double kPi = 3.14159265358979323846;

// w_h for one row at distance u from the join; the contract's formulas.
double ProfileWeight(VlsRowProfile profile, double taper, int u) {
  switch (profile) {
    case VlsRowProfile::kFlat: return 1.0;
    case VlsRowProfile::kLinear: return std::max(0.0, 1.0 - u / taper);
    case VlsRowProfile::kCosine: return u < taper ? 0.5 * (1.0 + std::cos(kPi * u / taper)) : 0.0;
    case VlsRowProfile::kExponential: return std::exp(-u / taper);
  }
  return 1.0;
}

std::string Quoted(std::string_view text) { return "'" + std::string(text) + "'"; }

}  // namespace

std::string_view VlsRowProfileName(VlsRowProfile profile) {
  switch (profile) {
    case VlsRowProfile::kFlat: return "flat";
    case VlsRowProfile::kLinear: return "linear";
    case VlsRowProfile::kCosine: return "cosine";
    case VlsRowProfile::kExponential: return "exp";
  }
  return "flat";
}

std::string_view VlsTimeScheduleName(VlsTimeSchedule schedule) {
  switch (schedule) {
    case VlsTimeSchedule::kLinear: return "linear";
    case VlsTimeSchedule::kQuadratic: return "quadratic";
    case VlsTimeSchedule::kLate: return "late";
  }
  return "linear";
}

Result<VlsRowProfile> ParseVlsRowProfile(std::string_view text, std::string_view field) {
  for (VlsRowProfile p :
       {VlsRowProfile::kFlat, VlsRowProfile::kLinear, VlsRowProfile::kCosine, VlsRowProfile::kExponential}) {
    if (text == VlsRowProfileName(p)) return p;
  }
  return InvalidArgumentError(std::string(field) + " must be flat, linear, cosine or exp, got " + Quoted(text));
}

Result<VlsTimeSchedule> ParseVlsTimeSchedule(std::string_view text, std::string_view field) {
  for (VlsTimeSchedule s : {VlsTimeSchedule::kLinear, VlsTimeSchedule::kQuadratic, VlsTimeSchedule::kLate}) {
    if (text == VlsTimeScheduleName(s)) return s;
  }
  return InvalidArgumentError(std::string(field) + " must be linear, quadratic or late for SEAM, got " + Quoted(text));
}

Result<std::unique_ptr<VlsGuidance>> VlsGuidance::Create(const VlsOptions& options, const ChunkGeometry& geometry,
                                                         std::vector<float> tail, int tail_rows) {
  SEAM_RETURN_IF_ERROR(CheckGeometry(geometry));
  const int horizon = geometry.horizon;
  const int real_dims = geometry.real_action_dim;
  if (!std::isfinite(options.lambda) || options.lambda < 0.0 || options.lambda > kMaxLambda) {
    return InvalidArgumentError("guidance.lambda must be in [0, 0.5], got " + std::to_string(options.lambda));
  }
  if (options.window < 1 || options.window > horizon) {
    return InvalidArgumentError("guidance.window (M) must be in [1, " + std::to_string(horizon) + "], got " +
                                std::to_string(options.window));
  }
  if (options.profile != VlsRowProfile::kFlat && !(std::isfinite(options.taper) && options.taper > 0.0)) {
    return InvalidArgumentError("guidance.taper must be a finite number of rows > 0 for the '" +
                                std::string(VlsRowProfileName(options.profile)) + "' row profile, got " +
                                std::to_string(options.taper));
  }
  if (options.schedule == VlsTimeSchedule::kLate && options.late_steps < 1) {
    return InvalidArgumentError("guidance.late_steps must be >= 1 for the 'late' schedule, got " +
                                std::to_string(options.late_steps));
  }
  if (!std::isfinite(options.gate) || options.gate < 0.0) {
    return InvalidArgumentError("guidance.gate must be a finite threshold >= 0 (0 = off), got " +
                                std::to_string(options.gate));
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
  if (options.window_start < 0 || options.window_start >= window) {
    return InvalidArgumentError("guidance.window_start must be in [0, " + std::to_string(window) +
                                ") (the effective window min(M + inference_delay, tail rows)), got " +
                                std::to_string(options.window_start));
  }
  std::vector<float> weights(static_cast<size_t>(window), 0.0f);
  for (int h = options.window_start; h < window; ++h) {
    const int u = std::max(0, h - options.inference_delay);
    weights[static_cast<size_t>(h)] = static_cast<float>(ProfileWeight(options.profile, options.taper, u));
  }
  return std::unique_ptr<VlsGuidance>(
      new VlsGuidance(options, window, std::move(dims), std::move(prior), std::move(weights), geometry));
}

double VlsGuidance::Disagreement(const StepContext& ctx, const RowStep& row) const {
  const int action_dim = row.action_dim;
  const int real_dims = geometry_.real_action_dim;
  double sum = 0.0;
  int count = 0;
  for (int h = options_.window_start; h < window_; ++h) {
    const float* x = row.x_now + static_cast<ptrdiff_t>(h) * action_dim;
    const float* v = row.velocity + static_cast<ptrdiff_t>(h) * action_dim;
    const float* prior = prior_.data() + static_cast<ptrdiff_t>(h) * real_dims;
    for (const int d : dims_) {
      const double clean = static_cast<double>(x[d]) - ctx.t_now * static_cast<double>(v[d]);  // x̂0
      const double diff = clean - static_cast<double>(prior[d]);
      sum += diff * diff;
      ++count;
    }
  }
  return count > 0 ? std::sqrt(sum / count) : 0.0;
}

double VlsGuidance::StepStrength(const StepContext& ctx, const RowStep& row) const {
  const double progress = 1.0 - ctx.t_next;  // s = 1 − t_{i+1}
  double kappa = 0.0;
  switch (options_.schedule) {
    case VlsTimeSchedule::kLinear: kappa = lambda_ * progress; break;
    case VlsTimeSchedule::kQuadratic: kappa = lambda_ * progress * progress; break;
    case VlsTimeSchedule::kLate:
      kappa = ctx.step >= ctx.num_steps - options_.late_steps ? lambda_ * progress : 0.0;
      break;
  }
  if (kappa == 0.0 || options_.gate == 0.0) return kappa;
  const double ratio = Disagreement(ctx, row) / options_.gate;
  return kappa * std::exp(-ratio * ratio);
}

void VlsGuidance::AfterEulerStep(const StepContext& ctx, const RowStep& row) const {
  if (lambda_ == 0.0) return;  // exactly the baseline
  const double strength = StepStrength(ctx, row);
  if (strength == 0.0) return;  // a "late" schedule's early steps, or a fully closed gate
  const int action_dim = row.action_dim;
  const int real_dims = geometry_.real_action_dim;
  const float s = static_cast<float>(1.0 - ctx.t_next);
  // With the paper's flat profile, the gate off and the linear schedule this is λ·s·1, so
  // the update is bit-identical to the paper's formula.
  const float step = static_cast<float>(strength);
  float* candidate = row.candidate;
  // Guided dims are almost always one contiguous run (all real dims, or a group such as
  // the position dims); that case gets a branch-free loop the compiler vectorizes.
  const bool contiguous = dims_.back() - dims_.front() + 1 == static_cast<int>(dims_.size());
  const int first = dims_.front();
  const int count = static_cast<int>(dims_.size());
  for (int h = options_.window_start; h < window_; ++h) {
    const float weight = row_weights_[static_cast<size_t>(h)];
    if (weight == 0.0f) continue;  // past a linear or cosine taper's end: the Euler value
    const float row_step = step * weight;
    float* out = candidate + static_cast<ptrdiff_t>(h) * action_dim;
    const float* prior = prior_.data() + static_cast<ptrdiff_t>(h) * real_dims;
    if (contiguous) {
      float* __restrict o = out + first;
      const float* __restrict p = prior + first;
      for (int j = 0; j < count; ++j) {
        const float x = o[j];
        o[j] = x + row_step * (-2.0f * (x - s * p[j]));
      }
      continue;
    }
    for (const int d : dims_) {
      const float x = out[d];
      out[d] = x + row_step * (-2.0f * (x - s * prior[d]));
    }
  }
}

}  // namespace seam
