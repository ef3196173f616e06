#include "server/runtime/euler_sampler.h"

#include <chrono>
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

// Runs each row's guidance on CPU float32 contiguous tensors.
void ApplyGuidance(const std::vector<const Guidance*>& guidance, const StepContext& ctx,
                   const at::Tensor& x, const at::Tensor& v, at::Tensor& candidate) {
  const int64_t horizon = candidate.size(1);
  const int64_t action_dim = candidate.size(2);
  const int64_t row_size = horizon * action_dim;
  const float* x_data = x.data_ptr<float>();
  const float* v_data = v.data_ptr<float>();
  float* c_data = candidate.data_ptr<float>();
  for (size_t b = 0; b < guidance.size(); ++b) {
    if (guidance[b] == nullptr) continue;
    const int64_t offset = static_cast<int64_t>(b) * row_size;
    RowStep row;
    row.x_now = x_data + offset;
    row.velocity = v_data + offset;
    row.candidate = c_data + offset;
    row.horizon = static_cast<int>(horizon);
    row.action_dim = static_cast<int>(action_dim);
    guidance[b]->AfterEulerStep(ctx, row);
  }
}

}  // namespace

Result<at::Tensor> EulerSampler::Sample(const PrefixCache& prefix, const at::Tensor& noise,
                                        const std::vector<const Guidance*>& guidance,
                                        int num_steps, SamplerStats* stats) const {
  const ExpertShape shape = expert_->shape();
  SEAM_RETURN_IF_ERROR(CheckInputs(shape, prefix, noise, guidance.size(), num_steps));
  bool any_guidance = false;
  for (const Guidance* g : guidance) any_guidance = any_guidance || g != nullptr;

  const auto loop_start = Clock::now();
  SamplerStats local;
  // Summed at clock resolution and converted once: truncating each sub-microsecond
  // guidance call to whole microseconds would report VLS as free.
  Clock::duration expert_time{}, guidance_time{};
  at::Tensor result;
  Status loop_status;  // an expert error inside the loop; exceptions are caught by GuardTorch
  Status status = GuardTorch("denoising loop", [&] {
    c10::InferenceMode inference_mode;
    const c10::Device device = expert_->device();
    const bool on_cpu = device.is_cpu();
    const int64_t batch = noise.size(0);
    const auto float_options = torch::TensorOptions().dtype(torch::kFloat32).device(device);

    at::Tensor x = noise.to(device, torch::kFloat32).contiguous();
    // One t tensor per step, made before the loop so the loop only calls the expert.
    std::vector<at::Tensor> times;
    times.reserve(static_cast<size_t>(num_steps));
    for (int i = 0; i < num_steps; ++i) {
      times.push_back(torch::full({batch}, 1.0 - static_cast<double>(i) / num_steps, float_options));
    }

    for (int i = 0; i < num_steps; ++i) {
      const StepContext ctx{i, num_steps, 1.0 - static_cast<double>(i) / num_steps,
                            1.0 - static_cast<double>(i + 1) / num_steps};
      const auto expert_start = Clock::now();
      Result<at::Tensor> velocity = expert_->Velocity(x, times[static_cast<size_t>(i)], prefix);
      expert_time += Clock::now() - expert_start;
      if (!velocity.ok()) {
        loop_status = velocity.status().WithContext("step " + std::to_string(i));
        return;
      }
      at::Tensor candidate = torch::add(x, *velocity, ctx.t_next - ctx.t_now).contiguous();
      if (any_guidance) {
        const auto guidance_start = Clock::now();
        if (on_cpu) {
          ApplyGuidance(guidance, ctx, x, velocity->contiguous(), candidate);
        } else {
          at::Tensor host_x = x.cpu();
          at::Tensor host_v = velocity->contiguous().cpu();
          at::Tensor host_c = candidate.cpu();
          ApplyGuidance(guidance, ctx, host_x, host_v, host_c);
          candidate.copy_(host_c);
        }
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
  if (stats) *stats = local;
  if (!status.ok()) return status;
  return result;
}

}  // namespace seam
