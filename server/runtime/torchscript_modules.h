// TorchScript implementations of the runtime's model interfaces: prefix.pt and expert.pt.
//
// Contract
// - Load() reads a TorchScript file onto a device, in eval mode, with every parameter
//   frozen (requires_grad false). A file that is missing, corrupt or not TorchScript gives
//   NOT_FOUND / DATA_LOSS naming the file.
// - IntAttribute() reads the int attributes the exporter stamps on each module
//   (num_layers, head_dim, ...), so the bundle loader can check them against the manifest.
// - Every forward call is wrapped by GuardTorch: a module that throws returns INTERNAL
//   with the module's own message, and its output is checked for type, dtype and shape.
// - TorchScriptActionExpert caches the expert's time conditioning: when expert.pt exports
//   conditioning(t) and velocity_conditioned(...) (seam_export.expert, BUNDLE_FORMAT.md) and
//   every row of a CPU call shares one t, the adaRMS modulations for that t are computed
//   once and reused by every later step at that t (every request's loop visits the same
//   times). They depend on t alone, so the velocity is the one forward() gives. For pi05
//   they are 37 float32 matrix-vector products reading ~0.47 GB of weights per step
//   (docs/performance.md, "CPU settings").
//   Other calls (per-row times, CUDA tensors, where a host read would break graph capture,
//   bundles without the methods) take forward(). At most kMaxCachedTimes times are kept.
// Thread-safety: after Load, Velocity / Encode are safe to call concurrently (TorchScript
// modules support concurrent inference; the conditioning cache has its own mutex).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include <torch/script.h>

#include "server/runtime/action_expert.h"
#include "server/runtime/prefix_encoder.h"

namespace seam {

// Shared loading and attribute access for one TorchScript file.
class TorchScriptModule {
 public:
  static Result<TorchScriptModule> Load(const std::string& path, c10::Device device);

  // INVALID_ARGUMENT naming the file if the attribute is absent or not an int.
  Result<int64_t> IntAttribute(const std::string& name) const;

  const std::string& path() const { return path_; }
  const std::string& file_name() const { return file_name_; }
  c10::Device device() const { return device_; }
  Result<c10::IValue> Forward(std::vector<c10::IValue> inputs) const;
  bool HasMethod(const std::string& name) const;
  Result<c10::IValue> Call(const std::string& method, std::vector<c10::IValue> inputs) const;

  // Casts, in place, every floating-point parameter that `keep` does not claim to `dtype`
  // (the serve-time compute dtype: BundleLoadOptions::compute_dtype). Returns how many were
  // cast. Call before the first forward, whose specialisation would otherwise be redone.
  Result<int> CastParameters(at::ScalarType dtype, const std::function<bool(const std::string&)>& keep);

 private:
  TorchScriptModule(torch::jit::Module module, std::string path, c10::Device device);

  // forward() is logically const; TorchScript's API is not const-qualified.
  mutable torch::jit::Module module_;
  std::string path_;
  std::string file_name_;
  c10::Device device_;
};

class TorchScriptActionExpert final : public ActionExpert {
 public:
  static constexpr size_t kMaxCachedTimes = 256;

  TorchScriptActionExpert(TorchScriptModule module, ExpertShape shape);

  ExpertShape shape() const override { return shape_; }
  c10::Device device() const override { return module_.device(); }
  Result<at::Tensor> Velocity(const at::Tensor& x_t, const at::Tensor& t, const PrefixCache& prefix) const override;

  const TorchScriptModule& module() const { return module_; }
  bool caches_conditioning() const { return conditioning_ != nullptr; }
  size_t cached_times() const;

 private:
  struct ConditioningCache {
    std::mutex mu;
    std::unordered_map<uint32_t, at::Tensor> by_time;  // float bits of t -> [2L+1, 1, 3W]
  };
  // The modulations for time `t` (one row), from the cache or computed and stored.
  Result<at::Tensor> Conditioning(float t) const;

  TorchScriptModule module_;
  ExpertShape shape_;
  std::unique_ptr<ConditioningCache> conditioning_;  // null: the module lacks the methods
};

struct PrefixShape {
  int num_layers = 0;
  int prefix_len = 0;
  int head_dim = 0;
};

class TorchScriptPrefixEncoder final : public PrefixEncoder {
 public:
  TorchScriptPrefixEncoder(TorchScriptModule module, PrefixShape shape) : module_(std::move(module)), shape_(shape) {}

  c10::Device device() const override { return module_.device(); }
  Result<PrefixCache> Encode(const ObservationBatch& observation) const override;

  const TorchScriptModule& module() const { return module_; }

 private:
  TorchScriptModule module_;
  PrefixShape shape_;
};

// "[1, 50, 32]" for messages.
std::string ShapeString(const at::Tensor& tensor);

}  // namespace seam
