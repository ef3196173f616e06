// EulerSampler: the denoising loop, driven from C++ between calls to the action expert.
//
// Contract
// - Sample() integrates x from t = 1 (the given noise) to t = 0 in N Euler steps with
//   t_i = 1 − i/N (computed in double, passed to the expert as float32):
//       x̃_{i+1} = x_i + (t_{i+1} − t_i)·v(x_i, t_i)
//   then lets each row's Guidance correct its own x̃_{i+1} (null = baseline).
// - Batched: noise [B, H, D] float32 (any device; moved to the expert's device), a
//   PrefixCache of batch B, and B guidance pointers (not owned; must outlive the call).
//   All rows share N. Returns the chunk [B, H, D] float32 on CPU, normalized units.
// - A row with null guidance, or guidance that writes nothing, is bit-identical to the
//   same row sampled with no guidance at all in the same batch.
// - Runs under c10::InferenceMode; the prefix cache is never modified.
// - Errors (bad shapes, expert failures) come back as a Status naming the tensor or step.
// Cost: besides the expert call, one tensor add per step; guidance works in place on the
// CPU state, so on CPU it costs no copies. On CUDA, guided steps stage the state through
// host memory (three [B, H, D] copies per step).
// Thread-safety: Sample is const; concurrent calls are safe if the expert's are.
#pragma once

#include <cstdint>
#include <vector>

#include <ATen/core/Tensor.h>

#include "server/common/status.h"
#include "server/guidance/guidance.h"
#include "server/runtime/action_expert.h"

namespace seam {

// Where the loop's time went, for the response's timing breakdown and the benchmark.
struct SamplerStats {
  int64_t loop_us = 0;      // the whole loop, wall clock
  int64_t expert_us = 0;    // sum of expert calls
  int64_t guidance_us = 0;  // sum of guidance corrections (incl. any host staging)
  int steps = 0;
};

class EulerSampler {
 public:
  static constexpr int kMaxSteps = 1000;

  explicit EulerSampler(const ActionExpert* expert) : expert_(expert) {}

  Result<at::Tensor> Sample(const PrefixCache& prefix, const at::Tensor& noise,
                            const std::vector<const Guidance*>& guidance, int num_steps,
                            SamplerStats* stats = nullptr) const;

 private:
  const ActionExpert* expert_;  // not owned
};

}  // namespace seam
