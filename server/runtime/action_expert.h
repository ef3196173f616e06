// ActionExpert: the velocity field v(x_t, t | prefix) of a flow-matching policy.
//
// Contract
// - Velocity takes x_t [B, H, D] float32, t [B] float32 in [0, 1] and a PrefixCache of
//   batch B, all on device(), and returns v [B, H, D] float32 on device(). Rows are
//   independent. It never modifies its inputs.
// - VelocityWithPullback returns the same v together with its pullback: a function that
//   maps a cotangent c [B, H, D] to J_fᵀ·c, where J_f = ∂v/∂x_t at this (x_t, t), row by
//   row (rows are independent, so the batch Jacobian is block-diagonal). It is what RTC
//   needs (g = r − t·J_fᵀ·r). The default implementation records the forward pass with
//   LibTorch autograd and runs one backward pass per pullback; the expert's parameters
//   are frozen, so only the input gradient is formed. Preconditions: the prefix cache
//   must hold normal tensors, not inference tensors (LibTorch cannot save inference
//   tensors for backward; see PrefixForAutograd), and the pullback may be called once.
//   It may be called inside or outside c10::InferenceMode: it switches inference mode off
//   for its own work. Subclasses may override it with an analytic Jacobian.
// - Errors (including LibTorch exceptions) come back as a Status; nothing throws.
// - Implementations: TorchScriptActionExpert (expert.pt) and, in tests, analytic fields.
// Thread-safety: Velocity and VelocityWithPullback are const and safe to call
// concurrently; each pullback belongs to the thread that made it.
#pragma once

#include <functional>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "common/status.h"
#include "server/runtime/prefix_cache.h"

namespace seam {

struct ExpertShape {
  int horizon = 0;     // H
  int action_dim = 0;  // D
};

struct VelocityPullback {
  at::Tensor velocity;                                                      // [B, H, D], carries no autograd history
  std::function<Result<at::Tensor>(const at::Tensor& cotangent)> pullback;  // -> J_fᵀ·c [B, H, D]
};

class ActionExpert {
 public:
  virtual ~ActionExpert() = default;

  virtual ExpertShape shape() const = 0;
  virtual c10::Device device() const = 0;
  virtual Result<at::Tensor> Velocity(const at::Tensor& x_t, const at::Tensor& t, const PrefixCache& prefix) const = 0;
  virtual Result<VelocityPullback> VelocityWithPullback(const at::Tensor& x_t, const at::Tensor& t,
                                                        const PrefixCache& prefix) const;
};

// The cache's rows `rows` (int64 indices on the cache's device) as normal tensors that
// autograd may save, made outside inference mode. It copies those rows once:
// 2 · num_layers · |rows| · P · head_dim floats (pi05: 36 MB per row; pi05-small: 6 MB).
PrefixCache PrefixForAutograd(const PrefixCache& cache, const at::Tensor& rows);

}  // namespace seam
