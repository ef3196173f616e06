#include "server/runtime/action_expert.h"

#include <stdexcept>

#include <c10/core/InferenceMode.h>
#include <torch/torch.h>

#include "server/runtime/torch_error.h"

namespace seam {

Result<VelocityPullback> ActionExpert::VelocityWithPullback(const at::Tensor& x_t, const at::Tensor& t,
                                                            const PrefixCache& prefix) const {
  at::Tensor x, time;
  Status prepared = GuardTorch("vector-Jacobian product: inputs", [&] {
    c10::InferenceMode autograd_allowed(false);
    // Fresh leaves: x_t (and t) may be inference tensors or carry a caller's history.
    x = x_t.detach().clone().requires_grad_(true);
    time = t.detach().clone();
  });
  SEAM_RETURN_IF_ERROR(prepared);
  Result<at::Tensor> velocity = [&]() -> Result<at::Tensor> {
    c10::InferenceMode autograd_allowed(false);
    return Velocity(x, time, prefix);
  }();
  SEAM_RETURN_IF_ERROR(velocity.status());
  VelocityPullback out;
  at::Tensor recorded = *velocity;
  Status detached = GuardTorch("vector-Jacobian product: forward", [&] {
    if (!recorded.requires_grad()) {
      throw std::runtime_error("the expert's velocity does not depend on x_t through autograd");
    }
    out.velocity = recorded.detach();
  });
  SEAM_RETURN_IF_ERROR(detached);
  out.pullback = [x, recorded](const at::Tensor& cotangent) -> Result<at::Tensor> {
    at::Tensor gradient;
    Status status = GuardTorch("vector-Jacobian product: backward", [&] {
      c10::InferenceMode autograd_allowed(false);
      at::Tensor c = cotangent.to(recorded.device(), recorded.scalar_type());
      gradient = torch::autograd::grad({recorded}, {x}, {c}, /*retain_graph=*/false,
                                       /*create_graph=*/false)[0];
    });
    SEAM_RETURN_IF_ERROR(status);
    return gradient;
  };
  return out;
}

PrefixCache PrefixForAutograd(const PrefixCache& cache, const at::Tensor& rows) {
  c10::InferenceMode autograd_allowed(false);
  // A functional op outside inference mode yields normal tensors; index_select is the copy.
  return PrefixCache{cache.keys.index_select(1, rows), cache.values.index_select(1, rows),
                     cache.mask.index_select(0, rows)};
}

}  // namespace seam
