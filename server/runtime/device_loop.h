// DeviceLoopSampler: the baseline/SEAM denoising loop kept entirely on the expert's device,
// and on CUDA captured once per shape as a CUDA graph.
//
// Contract
// - Same integration as EulerSampler (t_i = 1 − i/N, x ← x + (t_{i+1} − t_i)·v(x, t_i)) and
//   the same SEAM rule, but VLS runs as tensor ops on the device: for every row at once,
//       x ← x + 2s·(s·target − weight ⊙ x),   s = 1 − t_{i+1},
//   with weight = λ_b on row b's guided entries (rows h < M_eff, guided dims) and 0
//   elsewhere, target = weight ⊙ a_al (the aligned prior). Algebraically this is VLS's
//   x̃ + λ·s·(−2)(x̃ − s·a_al); entries with weight 0 keep their Euler value exactly. So a
//   SEAM row costs three elementwise kernels per step and no host round trip, where
//   EulerSampler stages the state through host memory on CUDA.
// - Eligible(guidance): every row is baseline (null) or VlsGuidance. RTC (velocity hook,
//   autograd) and BID stay with EulerSampler.
// - Inputs and output as EulerSampler: noise [B, H, D] float32 on any device (copied to the
//   expert's device, through pinned memory on CUDA), a PrefixCache of batch B on the
//   device; returns [B, H, D] float32 on CPU, normalized units. Results agree with
//   EulerSampler to float rounding (not bit for bit: the VLS arithmetic is regrouped).
// - CUDA graphs (builds with a CUDA LibTorch, SEAM_WITH_CUDA; `use_cuda_graphs`): the first
//   call for a (B, N, P, guided) shape warms up twice on a side stream, then captures the N
//   steps, VLS included, into one graph with static input buffers; later calls copy the
//   noise, cache and VLS terms into those buffers and replay it: one launch per chunk
//   instead of ~N·(layers·k) kernel launches, whether or not SEAM is on. At most
//   `max_graphs` shapes are kept (least recently used dropped). A capture failure is
//   logged once per shape and that shape runs eagerly from then on.
// - Errors come back as a Status naming the step; LibTorch exceptions are caught here.
// Thread-safety: Sample is safe to call concurrently; each captured graph is replayed under
// its own mutex (its static buffers are shared), the graph cache under another.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include <ATen/core/Tensor.h>

#include "common/status.h"
#include "server/guidance/guidance.h"
#include "server/runtime/action_expert.h"
#include "server/runtime/euler_sampler.h"

namespace seam {

// SEAM's per-batch correction terms, [B, H, D] float32 each, on the loop's device.
struct DeviceVlsTerms {
  at::Tensor weight;
  at::Tensor target;
};

// The terms for a batch whose rows are null or VlsGuidance (nullopt when no row guides).
// Each VLS row's real dims are its aligned prior's width (the prior is [H, real dims]).
std::optional<DeviceVlsTerms> BuildDeviceVlsTerms(const std::vector<const Guidance*>& guidance,
                                                  const ExpertShape& shape, c10::Device device);

struct DeviceLoopOptions {
  bool use_cuda_graphs = true;  // ignored off CUDA, and in builds without CUDA
  size_t max_graphs = 16;
};

class DeviceLoopSampler {
 public:
  DeviceLoopSampler(const ActionExpert* expert, DeviceLoopOptions options);
  ~DeviceLoopSampler();

  static bool Eligible(const std::vector<const Guidance*>& guidance);
  // Whether this build can capture CUDA graphs at all.
  static bool CudaGraphsCompiledIn();

  // `keep_going` as in EulerSampler::Sample: asked between eager steps, and once before a
  // graph replay (a replay runs all N steps).
  Result<at::Tensor> Sample(const PrefixCache& prefix, const at::Tensor& noise,
                            const std::vector<const Guidance*>& guidance, int num_steps, SamplerStats* stats = nullptr,
                            const std::function<Status()>& keep_going = {}) const;

  size_t captured_graphs() const;

 private:
  struct GraphCache;
  const ActionExpert* expert_;  // not owned
  DeviceLoopOptions options_;
  std::unique_ptr<GraphCache> graphs_;
};

// Host -> device for loop inputs: a no-op on CPU; on CUDA through pinned (page-locked)
// memory, so the copy is a DMA that does not stall on pageable staging.
at::Tensor ToDeviceStaged(const at::Tensor& host, c10::Device device);

}  // namespace seam
