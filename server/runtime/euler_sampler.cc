#include "server/runtime/euler_sampler.h"

#include <chrono>
#include <functional>
#include <string>

#include <c10/core/InferenceMode.h>
#include <torch/torch.h>

#include "server/runtime/torch_error.h"
#include "server/runtime/torchscript_modules.h"

namespace seam {
namespace {

using Clock = std::chrono::steady_clock;

int64_t MicrosSince(Clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start).count();
}

Status CheckInputs(const ExpertShape& shape, const PrefixCache& prefix, const at::Tensor& noise,
                   size_t guidance_rows, int num_steps) {
  if (!noise.defined() || noise.dim() != 3 || noise.size(1) != shape.horizon ||
      noise.size(2) != shape.action_dim) {
    return InvalidArgumentError("noise has shape " + ShapeString(noise) + "; expected [B, " +
                                std::to_string(shape.horizon) + ", " +
                                std::to_string(shape.action_dim) + "]");
  }
  const int64_t batch = noise.size(0);
  if (batch < 1) return InvalidArgumentError("batch is empty");
  if (noise.scalar_type() != at::kFloat) return InvalidArgumentError("noise must be float32");
  if (prefix.batch() != batch) {
    return InvalidArgumentError("prefix cache holds " + std::to_string(prefix.batch()) +
                                " rows but noise holds " + std::to_string(batch));
  }
  if (guidance_rows != static_cast<size_t>(batch)) {
    return InvalidArgumentError("got " + std::to_string(guidance_rows) +
                                " guidance entries for a batch of " + std::to_string(batch));
  }
  if (num_steps < 1 || num_steps > EulerSampler::kMaxSteps) {
    return InvalidArgumentError("num_steps must be in [1, " + std::to_string(EulerSampler::kMaxSteps) +
                                "], got " + std::to_string(num_steps));
  }
  return Status::Ok();
}

// Which rows use which guidance hooks, and how the batch splits into the inference-mode
// sub-batch and the autograd sub-batch.
struct RowPlan {
  std::vector<GuidanceHooks> hooks;     // per row; a null guidance uses none
  std::vector<int64_t> plain_rows;      // rows run under inference mode
  std::vector<int64_t> gradient_rows;   // rows whose guidance needs J_fᵀ·r
  std::vector<int64_t> gradient_slot;   // per row: its index among gradient_rows, or -1
  std::vector<size_t> velocity_rows;    // rows with the velocity hook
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
void ApplyAfterEulerStep(const std::vector<const Guidance*>& guidance, const RowPlan& plan,
                         const StepContext& ctx, const at::Tensor& x, const at::Tensor& v,
                         at::Tensor& candidate) {
  for (size_t b = 0; b < guidance.size(); ++b) {
    if (!plan.hooks[b].after_euler_step) continue;
    guidance[b]->AfterEulerStep(ctx, RowAt(b, x, v, candidate));
  }
}

// The velocity hook for every row that has it: residuals, one backward pass for the
// gradient rows (through `pullback`, null when there are none), then the corrected steps.
Status ApplyVelocityGuidance(const std::vector<const Guidance*>& guidance, const RowPlan& plan,
                             const StepContext& ctx, const at::Tensor& x, const at::Tensor& v,
                             at::Tensor& candidate, at::Tensor& residual, const at::Tensor& gradient_rows_host,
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

Result<at::Tensor> EulerSampler::Sample(const PrefixCache& prefix, const at::Tensor& noise,
                                        const std::vector<const Guidance*>& guidance,
                                        int num_steps, SamplerStats* stats,
                                        const std::function<Status()>& keep_going) const {
  const ExpertShape shape = expert_->shape();
  SEAM_RETURN_IF_ERROR(CheckInputs(shape, prefix, noise, guidance.size(), num_steps));
  const RowPlan plan = PlanRows(guidance);

  const auto loop_start = Clock::now();
  SamplerStats local;
  // Summed at clock resolution and converted once: truncating each sub-microsecond
  // guidance call to whole microseconds would report VLS as free.
  Clock::duration expert_time{}, guidance_time{}, vjp_time{};
  at::Tensor result;
  Status loop_status;  // an expert error inside the loop; exceptions are caught by GuardTorch
  Status status = GuardTorch("denoising loop", [&] {
    c10::InferenceMode inference_mode;
    const c10::Device device = expert_->device();
    const bool on_cpu = device.is_cpu();
    const int64_t batch = noise.size(0);
    const auto float_options = torch::TensorOptions().dtype(torch::kFloat32).device(device);

    at::Tensor x = noise.to(device, torch::kFloat32).contiguous();
    // With no gradient rows the whole batch is one inference-mode expert call per step;
    // otherwise the gradient rows get their own sub-batch over an autograd-safe cache copy.
    const bool split = !plan.gradient_rows.empty();
    const int64_t plain_count = static_cast<int64_t>(plan.plain_rows.size());
    const int64_t gradient_count = static_cast<int64_t>(plan.gradient_rows.size());
    const auto index_options = torch::TensorOptions().dtype(torch::kInt64);
    at::Tensor plain_index, gradient_index, gradient_index_host;
    PrefixCache plain_prefix, gradient_prefix;
    if (split) {
      gradient_index_host = torch::tensor(plan.gradient_rows, index_options);
      gradient_index = gradient_index_host.to(device);
      gradient_prefix = PrefixForAutograd(prefix, gradient_index);
      if (plain_count > 0) {
        plain_index = torch::tensor(plan.plain_rows, index_options).to(device);
        plain_prefix = PrefixCache{prefix.keys.index_select(1, plain_index),
                                   prefix.values.index_select(1, plain_index),
                                   prefix.mask.index_select(0, plain_index)};
      }
    }
    // One t tensor per step and sub-batch, made before the loop so the loop only calls
    // the expert.
    std::vector<at::Tensor> times, gradient_times;
    for (int i = 0; i < num_steps; ++i) {
      const double t = 1.0 - static_cast<double>(i) / num_steps;
      if (!split || plain_count > 0) times.push_back(torch::full({split ? plain_count : batch}, t, float_options));
      if (split) {
        c10::InferenceMode autograd_allowed(false);
        gradient_times.push_back(torch::full({gradient_count}, t, float_options));
      }
    }
    at::Tensor residual;  // host [B, H, D]: the velocity hook's residuals
    if (!plan.velocity_rows.empty()) {
      residual = torch::zeros({batch, shape.horizon, shape.action_dim}, torch::dtype(torch::kFloat32));
    }

    for (int i = 0; i < num_steps; ++i) {
      if (i > 0 && keep_going) {
        if (Status wanted = keep_going(); !wanted.ok()) {
          loop_status = wanted;
          return;
        }
      }
      const StepContext ctx{i, num_steps, 1.0 - static_cast<double>(i) / num_steps,
                            1.0 - static_cast<double>(i + 1) / num_steps};
      const auto expert_start = Clock::now();
      at::Tensor velocity;
      std::function<Result<at::Tensor>(const at::Tensor&)> pullback;
      if (!split) {
        Result<at::Tensor> v = expert_->Velocity(x, times[static_cast<size_t>(i)], prefix);
        if (!v.ok()) {
          loop_status = v.status().WithContext("step " + std::to_string(i));
          return;
        }
        velocity = std::move(v).value();
      } else {
        velocity = at::empty({batch, shape.horizon, shape.action_dim}, float_options);
        if (plain_count > 0) {
          Result<at::Tensor> v =
              expert_->Velocity(x.index_select(0, plain_index), times[static_cast<size_t>(i)], plain_prefix);
          if (!v.ok()) {
            loop_status = v.status().WithContext("step " + std::to_string(i));
            return;
          }
          velocity.index_copy_(0, plain_index, *v);
        }
        Result<VelocityPullback> recorded = [&]() -> Result<VelocityPullback> {
          c10::InferenceMode autograd_allowed(false);
          return expert_->VelocityWithPullback(x.index_select(0, gradient_index),
                                               gradient_times[static_cast<size_t>(i)], gradient_prefix);
        }();
        if (!recorded.ok()) {
          loop_status = recorded.status().WithContext("step " + std::to_string(i));
          return;
        }
        velocity.index_copy_(0, gradient_index, recorded->velocity);
        pullback = std::move(recorded->pullback);
      }
      expert_time += Clock::now() - expert_start;
      at::Tensor candidate = torch::add(x, velocity, ctx.t_next - ctx.t_now).contiguous();
      if (plan.any_guidance) {
        const auto guidance_start = Clock::now();
        at::Tensor host_x = x, host_v = velocity.contiguous(), host_c = candidate;
        if (!on_cpu) {
          host_x = x.cpu();
          host_v = host_v.cpu();
          host_c = candidate.cpu();
        }
        if (!plan.velocity_rows.empty()) {
          Status corrected = ApplyVelocityGuidance(guidance, plan, ctx, host_x, host_v, host_c, residual,
                                                   gradient_index_host, pullback, device, vjp_time);
          if (!corrected.ok()) {
            loop_status = corrected.WithContext("step " + std::to_string(i));
            return;
          }
        }
        ApplyAfterEulerStep(guidance, plan, ctx, host_x, host_v, host_c);
        if (!on_cpu) candidate.copy_(host_c);
        guidance_time += Clock::now() - guidance_start;
      }
      x = std::move(candidate);
      ++local.steps;
    }
    result = x.cpu();
  });
  if (status.ok() && !loop_status.ok()) status = loop_status;
  local.loop_us = MicrosSince(loop_start);
  local.expert_us = std::chrono::duration_cast<std::chrono::microseconds>(expert_time).count();
  local.guidance_us = std::chrono::duration_cast<std::chrono::microseconds>(guidance_time).count();
  local.vjp_us = std::chrono::duration_cast<std::chrono::microseconds>(vjp_time).count();
  if (stats) *stats = local;
  if (!status.ok()) return status;
  return result;
}

}  // namespace seam
