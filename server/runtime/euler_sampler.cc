#include "server/runtime/euler_sampler.h"

#include <chrono>
#include <functional>
#include <string>

#include <c10/core/InferenceMode.h>
#include <torch/torch.h>

#include "common/micros.h"
#include "server/runtime/torch_error.h"
#include "server/runtime/torchscript_modules.h"

namespace seam {
namespace {

using Clock = SteadyClock;

Status CheckInputs(const ExpertShape& shape, const PrefixCache& prefix, const at::Tensor& noise, size_t guidance_rows,
                   int num_steps) {
  if (!noise.defined() || noise.dim() != 3 || noise.size(1) != shape.horizon || noise.size(2) != shape.action_dim) {
    return InvalidArgumentError("noise has shape " + ShapeString(noise) + "; expected [B, " +
                                std::to_string(shape.horizon) + ", " + std::to_string(shape.action_dim) + "]");
  }
  const int64_t batch = noise.size(0);
  if (batch < 1) return InvalidArgumentError("batch is empty");
  if (noise.scalar_type() != at::kFloat) return InvalidArgumentError("noise must be float32");
  if (prefix.batch() != batch) {
    return InvalidArgumentError("prefix cache holds " + std::to_string(prefix.batch()) + " rows but noise holds " +
                                std::to_string(batch));
  }
  if (guidance_rows != static_cast<size_t>(batch)) {
    return InvalidArgumentError("got " + std::to_string(guidance_rows) + " guidance entries for a batch of " +
                                std::to_string(batch));
  }
  if (num_steps < 1 || num_steps > EulerSampler::kMaxSteps) {
    return InvalidArgumentError("num_steps must be in [1, " + std::to_string(EulerSampler::kMaxSteps) + "], got " +
                                std::to_string(num_steps));
  }
  return Status::Ok();
}

// Which rows use which guidance hooks, and how the batch splits into the inference-mode
// sub-batch and the autograd sub-batch.
struct RowPlan {
  std::vector<GuidanceHooks> hooks;    // per row; a null guidance uses none
  std::vector<int64_t> plain_rows;     // rows run under inference mode
  std::vector<int64_t> gradient_rows;  // rows whose guidance needs J_fᵀ·r
  std::vector<int64_t> gradient_slot;  // per row: its index among gradient_rows, or -1
  std::vector<size_t> velocity_rows;   // rows with the velocity hook
  bool any_guidance = false;
};

RowPlan PlanRows(const std::vector<const Guidance*>& guidance) {
  RowPlan plan;
  plan.hooks.resize(guidance.size());
  plan.gradient_slot.assign(guidance.size(), -1);
  for (size_t b = 0; b < guidance.size(); ++b) {
    if (guidance[b] != nullptr) {
      plan.any_guidance = true;
      plan.hooks[b] = guidance[b]->Hooks();
    }
    const GuidanceHooks& h = plan.hooks[b];
    if (h.velocity) plan.velocity_rows.push_back(b);
    if (h.velocity && h.vector_jacobian_product) {
      plan.gradient_slot[b] = static_cast<int64_t>(plan.gradient_rows.size());
      plan.gradient_rows.push_back(static_cast<int64_t>(b));
    } else {
      plan.plain_rows.push_back(static_cast<int64_t>(b));
    }
  }
  return plan;
}

// Row b of CPU float32 contiguous [B, H, D] state tensors.
RowStep RowAt(size_t b, const at::Tensor& x, const at::Tensor& v, at::Tensor& candidate) {
  const int64_t horizon = candidate.size(1);
  const int64_t action_dim = candidate.size(2);
  const int64_t offset = static_cast<int64_t>(b) * horizon * action_dim;
  RowStep row;
  row.x_now = x.data_ptr<float>() + offset;
  row.velocity = v.data_ptr<float>() + offset;
  row.candidate = candidate.data_ptr<float>() + offset;
  row.horizon = static_cast<int>(horizon);
  row.action_dim = static_cast<int>(action_dim);
  return row;
}

// Runs AfterEulerStep of each row that has it, on CPU float32 contiguous tensors.
void ApplyAfterEulerStep(const std::vector<const Guidance*>& guidance, const RowPlan& plan, const StepContext& ctx,
                         const at::Tensor& x, const at::Tensor& v, at::Tensor& candidate) {
  for (size_t b = 0; b < guidance.size(); ++b) {
    if (!plan.hooks[b].after_euler_step) continue;
    guidance[b]->AfterEulerStep(ctx, RowAt(b, x, v, candidate));
  }
}

// The velocity hook for every row that has it: residuals, one backward pass for the
// gradient rows (through `pullback`, null when there are none), then the corrected steps.
Status ApplyVelocityGuidance(const std::vector<const Guidance*>& guidance, const RowPlan& plan, const StepContext& ctx,
                             const at::Tensor& x, const at::Tensor& v, at::Tensor& candidate, at::Tensor& residual,
                             const at::Tensor& gradient_rows_host,
                             const std::function<Result<at::Tensor>(const at::Tensor&)>& pullback,
                             const c10::Device& device, Clock::duration& vjp_time) {
  const int64_t row_size = candidate.size(1) * candidate.size(2);
  float* residual_data = residual.data_ptr<float>();
  for (const size_t b : plan.velocity_rows) {
    guidance[b]->VelocityResidual(ctx, RowAt(b, x, v, candidate), residual_data + static_cast<int64_t>(b) * row_size);
  }
  at::Tensor product;
  if (pullback) {
    const auto vjp_start = Clock::now();
    Result<at::Tensor> computed = [&]() -> Result<at::Tensor> {
      c10::InferenceMode autograd_allowed(false);
      return pullback(residual.index_select(0, gradient_rows_host).to(device));
    }();
    if (!computed.ok()) return computed.status();
    product = computed->to(torch::kCPU).contiguous();
    vjp_time += Clock::now() - vjp_start;
  }
  for (const size_t b : plan.velocity_rows) {
    const int64_t slot = plan.gradient_slot[b];
    const float* vjp = slot >= 0 ? product.data_ptr<float>() + slot * row_size : nullptr;
    guidance[b]->CorrectStep(ctx, RowAt(b, x, v, candidate), residual_data + static_cast<int64_t>(b) * row_size, vjp);
  }
  return Status::Ok();
}

}  // namespace

// One Sample call: the batch's Euler state, its split into the inference-mode and the
// autograd sub-batch, the step times and the clocks. Built before the guard; Run() does all
// the LibTorch work, so any exception it throws is caught by Sample's GuardTorch.
class EulerSampler::Loop {
 public:
  using Pullback = std::function<Result<at::Tensor>(const at::Tensor&)>;

  Loop(const ActionExpert& expert, const ExpertShape& shape, const PrefixCache& prefix, const at::Tensor& noise,
       const std::vector<const Guidance*>& guidance, int num_steps, const std::function<Status()>& keep_going)
      : expert_(expert),
        shape_(shape),
        prefix_(prefix),
        noise_(noise),
        guidance_(guidance),
        plan_(PlanRows(guidance)),
        num_steps_(num_steps),
        keep_going_(keep_going) {}

  // The N steps under inference mode; the chunk [B, H, D] on CPU.
  Result<at::Tensor> Run();
  // What the loop did (so far, after an error), with its wall time since `start`.
  SamplerStats Stats(Clock::time_point start) const;

 private:
  // With gradient rows: their index tensors and autograd-safe cache copy, and the plain
  // rows' own cache. Without, the whole batch is one inference-mode sub-batch.
  void SplitBatch();
  // One t tensor per step and sub-batch, made before the loop so the loop only calls the expert.
  void MakeStepTimes();
  // Step i: asks keep_going, takes the Euler step, lets the guidance correct it, x ← x̃_{i+1}.
  Status Step(int i);
  // v(x_i, t_i) for the whole batch: one expert call, or one per sub-batch, in which case
  // `pullback` is set for the gradient rows.
  Result<at::Tensor> Velocity(int i, Pullback& pullback);
  // Every row's guidance on `candidate` (x̃_{i+1}), staged through host memory off the CPU.
  Status Guide(const StepContext& ctx, const at::Tensor& velocity, const Pullback& pullback, at::Tensor& candidate);

  const ActionExpert& expert_;
  const ExpertShape shape_;
  const PrefixCache& prefix_;
  const at::Tensor& noise_;
  const std::vector<const Guidance*>& guidance_;
  const RowPlan plan_;
  const int num_steps_;
  const std::function<Status()>& keep_going_;

  // Set by Run().
  c10::Device device_ = c10::Device(c10::kCPU);
  bool on_cpu_ = true;
  int64_t batch_ = 0;
  torch::TensorOptions float_options_;
  at::Tensor x_;  // x_i [B, H, D] on the device
  bool split_ = false;
  int64_t plain_count_ = 0, gradient_count_ = 0;
  at::Tensor plain_index_, gradient_index_, gradient_index_host_;
  PrefixCache plain_prefix_, gradient_prefix_;
  std::vector<at::Tensor> times_, gradient_times_;
  at::Tensor residual_;  // host [B, H, D]: the velocity hook's residuals

  // Summed at clock resolution and converted once: truncating each sub-microsecond
  // guidance call to whole microseconds would report VLS as free.
  Clock::duration expert_time_{}, guidance_time_{}, vjp_time_{};
  int steps_ = 0;
};

Result<at::Tensor> EulerSampler::Loop::Run() {
  c10::InferenceMode inference_mode;
  device_ = expert_.device();
  on_cpu_ = device_.is_cpu();
  batch_ = noise_.size(0);
  float_options_ = torch::TensorOptions().dtype(torch::kFloat32).device(device_);
  x_ = noise_.to(device_, torch::kFloat32).contiguous();
  SplitBatch();
  MakeStepTimes();
  if (!plan_.velocity_rows.empty()) {
    residual_ = torch::zeros({batch_, shape_.horizon, shape_.action_dim}, torch::dtype(torch::kFloat32));
  }
  for (int i = 0; i < num_steps_; ++i) SEAM_RETURN_IF_ERROR(Step(i));
  return x_.cpu();
}

void EulerSampler::Loop::SplitBatch() {
  split_ = !plan_.gradient_rows.empty();
  plain_count_ = static_cast<int64_t>(plan_.plain_rows.size());
  gradient_count_ = static_cast<int64_t>(plan_.gradient_rows.size());
  if (!split_) return;
  const auto index_options = torch::TensorOptions().dtype(torch::kInt64);
  gradient_index_host_ = torch::tensor(plan_.gradient_rows, index_options);
  gradient_index_ = gradient_index_host_.to(device_);
  gradient_prefix_ = PrefixForAutograd(prefix_, gradient_index_);
  if (plain_count_ > 0) {
    plain_index_ = torch::tensor(plan_.plain_rows, index_options).to(device_);
    plain_prefix_ =
        PrefixCache{prefix_.keys.index_select(1, plain_index_), prefix_.values.index_select(1, plain_index_),
                    prefix_.mask.index_select(0, plain_index_)};
  }
}

void EulerSampler::Loop::MakeStepTimes() {
  for (int i = 0; i < num_steps_; ++i) {
    const double t = 1.0 - static_cast<double>(i) / num_steps_;
    if (!split_ || plain_count_ > 0) times_.push_back(torch::full({split_ ? plain_count_ : batch_}, t, float_options_));
    if (split_) {
      c10::InferenceMode autograd_allowed(false);
      gradient_times_.push_back(torch::full({gradient_count_}, t, float_options_));
    }
  }
}

Status EulerSampler::Loop::Step(int i) {
  if (i > 0 && keep_going_) SEAM_RETURN_IF_ERROR(keep_going_());
  const StepContext ctx{i, num_steps_, 1.0 - static_cast<double>(i) / num_steps_,
                        1.0 - static_cast<double>(i + 1) / num_steps_};
  const auto expert_start = Clock::now();
  Pullback pullback;
  Result<at::Tensor> velocity = Velocity(i, pullback);
  if (!velocity.ok()) return velocity.status().WithContext("step " + std::to_string(i));
  expert_time_ += Clock::now() - expert_start;
  at::Tensor candidate = torch::add(x_, *velocity, ctx.t_next - ctx.t_now).contiguous();
  if (plan_.any_guidance) {
    if (Status guided = Guide(ctx, *velocity, pullback, candidate); !guided.ok()) {
      return guided.WithContext("step " + std::to_string(i));
    }
  }
  x_ = std::move(candidate);
  ++steps_;
  return Status::Ok();
}

Result<at::Tensor> EulerSampler::Loop::Velocity(int i, Pullback& pullback) {
  const size_t step = static_cast<size_t>(i);
  if (!split_) return expert_.Velocity(x_, times_[step], prefix_);
  at::Tensor velocity = at::empty({batch_, shape_.horizon, shape_.action_dim}, float_options_);
  if (plain_count_ > 0) {
    Result<at::Tensor> v = expert_.Velocity(x_.index_select(0, plain_index_), times_[step], plain_prefix_);
    if (!v.ok()) return v.status();
    velocity.index_copy_(0, plain_index_, *v);
  }
  Result<VelocityPullback> recorded = [&]() -> Result<VelocityPullback> {
    c10::InferenceMode autograd_allowed(false);
    return expert_.VelocityWithPullback(x_.index_select(0, gradient_index_), gradient_times_[step], gradient_prefix_);
  }();
  if (!recorded.ok()) return recorded.status();
  velocity.index_copy_(0, gradient_index_, recorded->velocity);
  pullback = std::move(recorded->pullback);
  return velocity;
}

Status EulerSampler::Loop::Guide(const StepContext& ctx, const at::Tensor& velocity, const Pullback& pullback,
                                 at::Tensor& candidate) {
  const auto guidance_start = Clock::now();
  at::Tensor host_x = x_, host_v = velocity.contiguous(), host_c = candidate;
  if (!on_cpu_) {
    host_x = x_.cpu();
    host_v = host_v.cpu();
    host_c = candidate.cpu();
  }
  if (!plan_.velocity_rows.empty()) {
    SEAM_RETURN_IF_ERROR(ApplyVelocityGuidance(guidance_, plan_, ctx, host_x, host_v, host_c, residual_,
                                               gradient_index_host_, pullback, device_, vjp_time_));
  }
  ApplyAfterEulerStep(guidance_, plan_, ctx, host_x, host_v, host_c);
  if (!on_cpu_) candidate.copy_(host_c);
  guidance_time_ += Clock::now() - guidance_start;
  return Status::Ok();
}

SamplerStats EulerSampler::Loop::Stats(Clock::time_point start) const {
  SamplerStats stats;
  stats.loop_us = MicrosSince(start);
  stats.expert_us = Micros(expert_time_);
  stats.guidance_us = Micros(guidance_time_);
  stats.vjp_us = Micros(vjp_time_);
  stats.steps = steps_;
  return stats;
}

Result<at::Tensor> EulerSampler::Sample(const PrefixCache& prefix, const at::Tensor& noise,
                                        const std::vector<const Guidance*>& guidance, int num_steps,
                                        SamplerStats* stats, const std::function<Status()>& keep_going) const {
  const ExpertShape shape = expert_->shape();
  SEAM_RETURN_IF_ERROR(CheckInputs(shape, prefix, noise, guidance.size(), num_steps));
  Loop loop(*expert_, shape, prefix, noise, guidance, num_steps, keep_going);
  const auto loop_start = Clock::now();
  Result<at::Tensor> result = GuardTorch("denoising loop", [&] { return loop.Run(); });
  if (stats) *stats = loop.Stats(loop_start);
  return result;
}

}  // namespace seam
