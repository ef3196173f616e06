// EulerSampler: the denoising loop, driven from C++ between calls to the action expert.
//
// Contract
// - Sample() integrates x from t = 1 (the given noise) to t = 0 in N Euler steps with
//   t_i = 1 − i/N (computed in double, passed to the expert as float32):
//       x̃_{i+1} = x_i + (t_{i+1} − t_i)·v(x_i, t_i)
//   then lets each row's Guidance (null = baseline) correct its own x̃_{i+1} through the
//   hooks it declares (guidance.h): first the velocity hook (RTC: residual, optional
//   vector-Jacobian product, corrected step), then AfterEulerStep (SEAM).
// - Batched: noise [B, H, D] float32 (any device; moved to the expert's device), a
//   PrefixCache of batch B, and B guidance pointers (not owned; must outlive the call).
//   All rows share N. Returns the chunk [B, H, D] float32 on CPU, normalized units.
// - Rows are independent: each row's result does not depend on the other rows' methods,
//   so a mixed batch gives every row what that row run alone would (bit-for-bit for
//   elementwise experts; within float rounding for a real model, whose BLAS kernels may
//   differ with the sub-batch size). A row with null guidance, or guidance that writes
//   nothing, is bit-identical to the same row sampled with no guidance at all in the same
//   batch.
// - Inference mode and autograd: the loop runs under c10::InferenceMode, except for rows
//   whose guidance needs the vector-Jacobian product (RTC with the Jacobian). Those rows,
//   and only those, run as their own sub-batch through ActionExpert::VelocityWithPullback
//   with autograd on; the others stay one inference-mode sub-batch (and the whole batch
//   is a single expert call per step when no row needs gradients, the VLS and baseline
//   path, unchanged). The prefix cache comes from an inference-mode pass, and inference
//   tensors cannot be saved for backward, so before the loop the sampler copies the
//   gradient rows of the cache outside inference mode (PrefixForAutograd): once per call,
//   2·layers·rows·P·head_dim floats (pi05: 36 MB per row), against a
//   backward pass per step (about one more forward). The prefix cache is never modified.
// - Errors (bad shapes, expert failures) come back as a Status naming the tensor or step.
// Cost: besides the expert calls, one tensor add per step; guidance works in place on the
// CPU state, so on CPU it costs no copies. On CUDA, guided steps stage the state through
// host memory (three [B, H, D] copies per step, plus the residual and its product for RTC).
// Thread-safety: Sample is const; concurrent calls are safe if the expert's are.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include <ATen/core/Tensor.h>

#include "common/status.h"
#include "server/guidance/guidance.h"
#include "server/runtime/action_expert.h"

namespace seam {

// Where the loop's time went, for the response's timing breakdown and the benchmark.
struct SamplerStats {
  int64_t loop_us = 0;      // the whole loop, wall clock (incl. preparing gradient rows)
  int64_t expert_us = 0;    // sum of expert forward calls (incl. autograd-recording ones)
  int64_t guidance_us = 0;  // sum of guidance corrections: residuals, backward passes,
                            // corrected steps, VLS, and any host staging
  int64_t vjp_us = 0;       // the backward passes alone (a part of guidance_us)
  int steps = 0;
};

class EulerSampler {
 public:
  static constexpr int kMaxSteps = 1000;

  explicit EulerSampler(const ActionExpert* expert) : expert_(expert) {}

  // `keep_going` (optional) is asked before every step after the first; a non-OK answer
  // (the request's deadline passed, its caller went away) ends the loop there and is
  // returned, so abandoned work frees the worker within one step.
  Result<at::Tensor> Sample(const PrefixCache& prefix, const at::Tensor& noise,
                            const std::vector<const Guidance*>& guidance, int num_steps, SamplerStats* stats = nullptr,
                            const std::function<Status()>& keep_going = {}) const;

 private:
  class Loop;  // one call's state and steps (euler_sampler.cc)

  const ActionExpert* expert_;  // not owned
};

}  // namespace seam
