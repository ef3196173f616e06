// PrefixCache: the vision-language prefix computed once per observation, reused by every
// Euler step of the action expert.
//
// Shapes (model_export/BUNDLE_FORMAT.md): keys, values [num_layers, B, P, head_dim]
// float32 (keys after RoPE, one KV head squeezed); mask [B, P] bool. All on the bundle's
// device. The expert never writes to them, so one cache may be read by concurrent loops.
#pragma once

#include <ATen/core/Tensor.h>

namespace seam {

struct PrefixCache {
  at::Tensor keys;
  at::Tensor values;
  at::Tensor mask;

  int64_t batch() const { return mask.defined() ? mask.size(0) : 0; }
};

}  // namespace seam
