// ActionExpert: the velocity field v(x_t, t | prefix) of a flow-matching policy.
//
// Contract
// - Velocity takes x_t [B, H, D] float32, t [B] float32 in [0, 1] and a PrefixCache of
//   batch B, all on device(), and returns v [B, H, D] float32 on device(). Rows are
//   independent. It never modifies its inputs.
// - Errors (including LibTorch exceptions) come back as a Status; nothing throws.
// - Implementations: TorchScriptActionExpert (expert.pt) and, in tests, analytic fields.
// Thread-safety: Velocity is const and safe to call concurrently.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "server/common/status.h"
#include "server/runtime/prefix_cache.h"

namespace seam {

struct ExpertShape {
  int horizon = 0;     // H
  int action_dim = 0;  // D
};

class ActionExpert {
 public:
  virtual ~ActionExpert() = default;

  virtual ExpertShape shape() const = 0;
  virtual c10::Device device() const = 0;
  virtual Result<at::Tensor> Velocity(const at::Tensor& x_t, const at::Tensor& t,
                                      const PrefixCache& prefix) const = 0;
};

}  // namespace seam
