#include "server/runtime/device_loop.h"

#include <algorithm>
#include <chrono>
#include <list>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <tuple>
#include <utility>

#include <c10/core/InferenceMode.h>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#ifdef SEAM_WITH_CUDA
#include <ATen/cuda/CUDAEvent.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

#include "server/guidance/vls_guidance.h"
#include "common/micros.h"
#include "server/runtime/torch_error.h"
#include "server/runtime/torchscript_modules.h"

namespace seam {
namespace {

using Clock = SteadyClock;

const VlsGuidance* AsVls(const Guidance* g) { return dynamic_cast<const VlsGuidance*>(g); }

std::vector<at::Tensor> StepTimes(int num_steps, int64_t batch, c10::Device device) {
  std::vector<at::Tensor> times;
  const auto options = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  for (int i = 0; i < num_steps; ++i) {
    times.push_back(torch::full({batch}, 1.0 - static_cast<double>(i) / num_steps, options));
  }
  return times;
}

// The N steps on the current stream, x replaced step by step. Host clocks only measure
// enqueueing on CUDA; the caller reports the loop's wall time, which includes the final copy.
Status RunSteps(const ActionExpert& expert, at::Tensor& x, const PrefixCache& prefix,
                const std::vector<at::Tensor>& times, const std::optional<DeviceVlsTerms>& terms,
                Clock::duration& expert_time, Clock::duration& guidance_time,
                const std::function<Status()>& keep_going = {}) {
  const int num_steps = static_cast<int>(times.size());
  for (int i = 0; i < num_steps; ++i) {
    if (i > 0 && keep_going) SEAM_RETURN_IF_ERROR(keep_going());
    const double t_now = 1.0 - static_cast<double>(i) / num_steps;
    const double t_next = 1.0 - static_cast<double>(i + 1) / num_steps;
    const auto expert_start = Clock::now();
    Result<at::Tensor> v = expert.Velocity(x, times[static_cast<size_t>(i)], prefix);
    if (!v.ok()) return v.status().WithContext("step " + std::to_string(i));
    expert_time += Clock::now() - expert_start;
    x = torch::add(x, *v, t_next - t_now);
    if (terms) {
      const auto guidance_start = Clock::now();
      const double s = 1.0 - t_next;
      x.add_(torch::sub(terms->target * s, terms->weight * x), 2.0 * s);
      guidance_time += Clock::now() - guidance_start;
    }
  }
  return Status::Ok();
}

// (batch, steps, prefix length, guided)
using GraphKey = std::tuple<int64_t, int, int64_t, bool>;

}  // namespace

std::optional<DeviceVlsTerms> BuildDeviceVlsTerms(const std::vector<const Guidance*>& guidance,
                                                  const ExpertShape& shape, c10::Device device) {
  const int64_t batch = static_cast<int64_t>(guidance.size());
  const int64_t horizon = shape.horizon, dims = shape.action_dim;
  at::Tensor weight = torch::zeros({batch, horizon, dims}, torch::kFloat32);
  at::Tensor target = torch::zeros({batch, horizon, dims}, torch::kFloat32);
  bool any = false;
  float* w = weight.data_ptr<float>();
  float* a = target.data_ptr<float>();
  for (int64_t b = 0; b < batch; ++b) {
    const VlsGuidance* vls = AsVls(guidance[static_cast<size_t>(b)]);
    if (vls == nullptr || vls->lambda() == 0.0) continue;    // λ = 0 is the baseline exactly
    const std::vector<float>& prior = vls->aligned_prior();  // [H, real]
    const int64_t real = static_cast<int64_t>(prior.size()) / horizon;
    std::vector<int> guided = vls->dims();
    if (guided.empty()) {
      for (int d = 0; d < real; ++d) guided.push_back(d);
    }
    const float lambda = static_cast<float>(vls->lambda());
    for (int64_t h = 0; h < std::min<int64_t>(vls->effective_window(), horizon); ++h) {
      for (const int d : guided) {
        const int64_t at = (b * horizon + h) * dims + d;
        w[at] = lambda;
        a[at] = lambda * prior[static_cast<size_t>(h * real + d)];
        any = true;
      }
    }
  }
  if (!any) return std::nullopt;
  return DeviceVlsTerms{ToDeviceStaged(weight, device), ToDeviceStaged(target, device)};
}

at::Tensor ToDeviceStaged(const at::Tensor& host, c10::Device device) {
  if (device.is_cpu()) return host;
  // pin_memory() draws from LibTorch's caching host allocator, so after warm-up this is a
  // pinned memcpy plus an asynchronous DMA, not a page-locking system call per request.
  return host.pin_memory().to(device, /*non_blocking=*/true);
}

struct CapturedLoop {
  std::mutex mutex;  // the static buffers belong to one replay at a time
#ifdef SEAM_WITH_CUDA
  at::cuda::CUDAGraph graph;
#endif
  at::Tensor x_in, x_out, keys, values, mask, weight, target;
  std::vector<at::Tensor> times;
};

struct DeviceLoopSampler::GraphCache {
  std::mutex mutex;
  std::list<GraphKey> recency;  // front: most recently used
  std::map<GraphKey, std::shared_ptr<CapturedLoop>> loops;
  std::set<GraphKey> failed;  // shapes that could not be captured: run eagerly
};

DeviceLoopSampler::DeviceLoopSampler(const ActionExpert* expert, DeviceLoopOptions options)
    : expert_(expert), options_(options), graphs_(std::make_unique<GraphCache>()) {}

DeviceLoopSampler::~DeviceLoopSampler() = default;

bool DeviceLoopSampler::Eligible(const std::vector<const Guidance*>& guidance) {
  for (const Guidance* g : guidance) {
    if (g != nullptr && AsVls(g) == nullptr) return false;
  }
  return true;
}

bool DeviceLoopSampler::CudaGraphsCompiledIn() {
#ifdef SEAM_WITH_CUDA
  return true;
#else
  return false;
#endif
}

size_t DeviceLoopSampler::captured_graphs() const {
  std::lock_guard<std::mutex> lock(graphs_->mutex);
  return graphs_->loops.size();
}

#ifdef SEAM_WITH_CUDA
namespace {

// Warm-up (cuBLAS handles, the JIT's profiling runs, allocator growth) and capture on a
// side stream, as CUDA graphs require; the inputs are cloned into the graph's static
// buffers first. Throws on CUDA errors; the caller guards.
Status CaptureLoop(const ActionExpert& expert, const PrefixCache& prefix, const at::Tensor& x0,
                   const std::optional<DeviceVlsTerms>& terms, int num_steps, CapturedLoop& loop) {
  const c10::cuda::CUDAStream current = c10::cuda::getCurrentCUDAStream();
  c10::cuda::CUDAStream side = c10::cuda::getStreamFromPool();
  at::cuda::CUDAEvent inputs_ready;
  inputs_ready.record(current);
  inputs_ready.block(side);
  c10::cuda::CUDAStreamGuard on_side(side);
  loop.x_in = x0.clone();
  loop.keys = prefix.keys.clone();
  loop.values = prefix.values.clone();
  loop.mask = prefix.mask.clone();
  std::optional<DeviceVlsTerms> static_terms;
  if (terms) {
    loop.weight = terms->weight.clone();
    loop.target = terms->target.clone();
    static_terms = DeviceVlsTerms{loop.weight, loop.target};
  }
  loop.times = StepTimes(num_steps, x0.size(0), x0.device());
  const PrefixCache static_prefix{loop.keys, loop.values, loop.mask};
  Clock::duration ignored_expert{}, ignored_guidance{};
  for (int warm = 0; warm < 2; ++warm) {
    at::Tensor x = loop.x_in.clone();
    SEAM_RETURN_IF_ERROR(
        RunSteps(expert, x, static_prefix, loop.times, static_terms, ignored_expert, ignored_guidance));
  }
  side.synchronize();
  loop.graph.capture_begin();
  at::Tensor x = loop.x_in.clone();
  Status body = RunSteps(expert, x, static_prefix, loop.times, static_terms, ignored_expert, ignored_guidance);
  loop.graph.capture_end();
  SEAM_RETURN_IF_ERROR(body);
  loop.x_out = x;  // lives in the graph's private memory pool, rewritten by every replay
  side.synchronize();
  return Status::Ok();
}

}  // namespace
#endif

Result<at::Tensor> DeviceLoopSampler::Sample(const PrefixCache& prefix, const at::Tensor& noise,
                                             const std::vector<const Guidance*>& guidance, int num_steps,
                                             SamplerStats* stats, const std::function<Status()>& keep_going) const {
  const ExpertShape shape = expert_->shape();
  if (!Eligible(guidance)) return InvalidArgumentError("the device loop runs only baseline and SEAM rows");
  if (!noise.defined() || noise.dim() != 3 || noise.size(1) != shape.horizon || noise.size(2) != shape.action_dim ||
      noise.scalar_type() != at::kFloat) {
    return InvalidArgumentError("noise has shape " + ShapeString(noise) + "; expected float32 [B, " +
                                std::to_string(shape.horizon) + ", " + std::to_string(shape.action_dim) + "]");
  }
  const int64_t batch = noise.size(0);
  if (batch < 1 || static_cast<size_t>(batch) != guidance.size() || prefix.batch() != batch) {
    return InvalidArgumentError("noise, prefix cache and guidance disagree on the batch size");
  }
  if (num_steps < 1 || num_steps > EulerSampler::kMaxSteps) {
    return InvalidArgumentError("num_steps must be in [1, " + std::to_string(EulerSampler::kMaxSteps) + "], got " +
                                std::to_string(num_steps));
  }
  const auto loop_start = Clock::now();
  Clock::duration expert_time{}, guidance_time{};
  bool replayed = false;
  Result<at::Tensor> result = GuardTorch("device denoising loop", [&]() -> Result<at::Tensor> {
    c10::InferenceMode inference_mode;
    const c10::Device device = expert_->device();
    const std::optional<DeviceVlsTerms> terms = BuildDeviceVlsTerms(guidance, shape, device);
    at::Tensor x = ToDeviceStaged(noise.contiguous(), device);
#ifdef SEAM_WITH_CUDA
    if (device.is_cuda() && options_.use_cuda_graphs) {
      const GraphKey key{batch, num_steps, prefix.keys.size(2), terms.has_value()};
      std::shared_ptr<CapturedLoop> loop;
      bool capture = false;
      {
        std::lock_guard<std::mutex> lock(graphs_->mutex);
        if (auto found = graphs_->loops.find(key); found != graphs_->loops.end()) {
          loop = found->second;
          graphs_->recency.remove(key);
          graphs_->recency.push_front(key);
        } else if (!graphs_->failed.count(key)) {
          capture = true;
        }
      }
      if (capture) {
        auto fresh = std::make_shared<CapturedLoop>();
        // CaptureLoop's own error, or GuardTorch's for an exception.
        const Status captured = GuardTorch("CUDA graph capture",
                                           [&] { return CaptureLoop(*expert_, prefix, x, terms, num_steps, *fresh); });
        std::lock_guard<std::mutex> lock(graphs_->mutex);
        if (captured.ok()) {
          graphs_->loops[key] = fresh;
          graphs_->recency.push_front(key);
          while (graphs_->loops.size() > options_.max_graphs) {
            graphs_->loops.erase(graphs_->recency.back());
            graphs_->recency.pop_back();
          }
          loop = fresh;
        } else {
          graphs_->failed.insert(key);
          spdlog::warn("CUDA graph capture failed for batch {} N {}: {}; this shape runs eagerly", batch, num_steps,
                       captured.message());
        }
      }
      if (loop) {
        if (keep_going) SEAM_RETURN_IF_ERROR(keep_going());
        std::lock_guard<std::mutex> lock(loop->mutex);
        loop->x_in.copy_(x, /*non_blocking=*/true);
        loop->keys.copy_(prefix.keys, true);
        loop->values.copy_(prefix.values, true);
        loop->mask.copy_(prefix.mask, true);
        if (terms) {
          loop->weight.copy_(terms->weight, true);
          loop->target.copy_(terms->target, true);
        }
        loop->graph.replay();
        at::Tensor replay_result = loop->x_out.to(torch::kCPU);  // synchronizes: the buffers are free again
        replayed = true;
        return replay_result;
      }
    }
#endif
    SEAM_RETURN_IF_ERROR(RunSteps(*expert_, x, prefix, StepTimes(num_steps, batch, device), terms, expert_time,
                                  guidance_time, keep_going));
    return x.to(torch::kCPU);
  });
  if (stats != nullptr) {
    SamplerStats local;
    local.loop_us = Micros(Clock::now() - loop_start);
    // A replayed graph cannot be split into expert and guidance time: it is one launch.
    local.expert_us = replayed ? local.loop_us : Micros(expert_time);
    local.guidance_us = replayed ? 0 : Micros(guidance_time);
    local.steps = result.ok() ? num_steps : 0;
    *stats = local;
  }
  return result;
}

}  // namespace seam
