#include "server/runtime/torchscript_modules.h"

#include <cstring>
#include <filesystem>
#include <optional>
#include <sstream>

#include "server/runtime/torch_error.h"

namespace seam {
namespace {

bool HasShape(const at::Tensor& t, std::initializer_list<int64_t> expected) {
  if (t.dim() != static_cast<int64_t>(expected.size())) return false;
  int64_t i = 0;
  for (int64_t e : expected) {
    if (t.size(i++) != e) return false;
  }
  return true;
}

std::string Dims(std::initializer_list<int64_t> dims) {
  std::ostringstream out;
  out << "[";
  const char* sep = "";
  for (int64_t d : dims) {
    out << sep << d;
    sep = ", ";
  }
  out << "]";
  return out.str();
}

uint32_t FloatBits(float value) {
  uint32_t bits = 0;
  std::memcpy(&bits, &value, sizeof bits);
  return bits;
}

}  // namespace

std::string ShapeString(const at::Tensor& tensor) {
  if (!tensor.defined()) return "<undefined>";
  std::ostringstream out;
  out << tensor.sizes();
  return out.str();
}

TorchScriptModule::TorchScriptModule(torch::jit::Module module, std::string path, c10::Device device)
    : module_(std::move(module)),
      path_(std::move(path)),
      file_name_(std::filesystem::path(path_).filename().string()),
      device_(device) {}

Result<TorchScriptModule> TorchScriptModule::Load(const std::string& path, c10::Device device) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return NotFoundError("model file '" + path + "' does not exist");
  }
  torch::jit::Module module;
  Status loaded = GuardTorch(
      "cannot load TorchScript module '" + path + "'",
      [&] {
        module = torch::jit::load(path, device);
        module.eval();
        // Frozen whatever the file says: a backward pass (RTC) then forms only the input
        // gradient and never records parameter paths.
        for (at::Tensor parameter : module.parameters()) parameter.requires_grad_(false);
      },
      StatusCode::kDataLoss);
  if (!loaded.ok()) return loaded;
  return TorchScriptModule(std::move(module), path, device);
}

Result<int> TorchScriptModule::CastParameters(at::ScalarType dtype,
                                              const std::function<bool(const std::string&)>& keep) {
  int cast = 0;
  Status status = GuardTorch(file_name_ + ": casting parameters to " + std::string(c10::toString(dtype)), [&] {
    for (const auto& named : module_.named_parameters(/*recurse=*/true)) {
      at::Tensor parameter = named.value;
      if (!parameter.is_floating_point() || parameter.scalar_type() == dtype || keep(named.name)) continue;
      // set_data swaps the storage under the module's own tensor, as `param.data = ...` does
      // in Python, so every method of the module sees the cast weights.
      parameter.set_data(parameter.to(dtype));
      ++cast;
    }
  });
  if (!status.ok()) return status;
  return cast;
}

Result<int64_t> TorchScriptModule::IntAttribute(const std::string& name) const {
  if (!module_.hasattr(name)) {
    return InvalidArgumentError(file_name_ + " has no attribute '" + name + "'");
  }
  c10::IValue value = module_.attr(name);
  if (!value.isInt()) {
    return InvalidArgumentError(file_name_ + " attribute '" + name + "' is not an int");
  }
  return value.toInt();
}

Result<c10::IValue> TorchScriptModule::Forward(std::vector<c10::IValue> inputs) const {
  c10::IValue output;
  Status status = GuardTorch(file_name_ + " forward", [&] { output = module_.forward(std::move(inputs)); });
  if (!status.ok()) return status;
  return output;
}

bool TorchScriptModule::HasMethod(const std::string& name) const { return module_.find_method(name).has_value(); }

Result<c10::IValue> TorchScriptModule::Call(const std::string& method, std::vector<c10::IValue> inputs) const {
  c10::IValue output;
  Status status =
      GuardTorch(file_name_ + " " + method, [&] { output = module_.get_method(method)(std::move(inputs)); });
  if (!status.ok()) return status;
  return output;
}

TorchScriptActionExpert::TorchScriptActionExpert(TorchScriptModule module, ExpertShape shape)
    : module_(std::move(module)), shape_(shape) {
  if (module_.HasMethod("conditioning") && module_.HasMethod("velocity_conditioned")) {
    conditioning_ = std::make_unique<ConditioningCache>();
  }
}

size_t TorchScriptActionExpert::cached_times() const {
  if (!conditioning_) return 0;
  std::lock_guard lock(conditioning_->mu);
  return conditioning_->by_time.size();
}

Result<at::Tensor> TorchScriptActionExpert::Conditioning(float t) const {
  const uint32_t key = FloatBits(t);
  {
    std::lock_guard lock(conditioning_->mu);
    const auto it = conditioning_->by_time.find(key);
    if (it != conditioning_->by_time.end()) return it->second;
  }
  // Computed outside the lock: two workers may both compute a new time once; both results
  // are the same tensor values, and the first stored wins.
  // A normal tensor without grad, not an inference tensor: the RTC pullback runs the expert
  // under autograd, which cannot save inference tensors, and the cache serves both.
  c10::InferenceMode not_inference(false);
  at::NoGradGuard no_grad;
  at::Tensor time;
  Status made = GuardTorch(module_.file_name() + " conditioning time", [&] {
    time = at::full({1}, t, at::TensorOptions().dtype(at::kFloat).device(module_.device()));
  });
  if (!made.ok()) return made;
  SEAM_ASSIGN_OR_RETURN(c10::IValue output, module_.Call("conditioning", {time}));
  if (!output.isTensor() || output.toTensor().dim() != 3 || output.toTensor().size(1) != 1) {
    return InternalError(module_.file_name() + " conditioning returned " +
                         (output.isTensor() ? ShapeString(output.toTensor()) : output.tagKind()) +
                         "; expected [2*num_layers+1, 1, 3*width]");
  }
  at::Tensor modulations = output.toTensor();
  std::lock_guard lock(conditioning_->mu);
  if (conditioning_->by_time.size() < kMaxCachedTimes) conditioning_->by_time.emplace(key, modulations);
  return modulations;
}

Result<at::Tensor> TorchScriptActionExpert::Velocity(const at::Tensor& x_t, const at::Tensor& t,
                                                     const PrefixCache& prefix) const {
  // One shared time on the CPU: the cached conditioning (see the header).
  std::optional<float> shared_time;
  if (conditioning_ && t.device().is_cpu() && t.scalar_type() == at::kFloat && t.dim() == 1 && t.numel() > 0 &&
      t.is_contiguous()) {
    // Compared by bit pattern, the cache's key: the same time, not merely an equal one.
    const float* times = t.data_ptr<float>();
    const uint32_t first = FloatBits(times[0]);
    shared_time = times[0];
    for (int64_t i = 1; i < t.numel(); ++i) {
      if (FloatBits(times[i]) != first) {
        shared_time.reset();
        break;
      }
    }
  }
  c10::IValue output;
  if (shared_time) {
    SEAM_ASSIGN_OR_RETURN(at::Tensor modulations, Conditioning(*shared_time));
    SEAM_ASSIGN_OR_RETURN(
        output, module_.Call("velocity_conditioned", {x_t, t, modulations, prefix.keys, prefix.values, prefix.mask}));
  } else {
    SEAM_ASSIGN_OR_RETURN(output, module_.Forward({x_t, t, prefix.keys, prefix.values, prefix.mask}));
  }
  if (!output.isTensor()) {
    return InternalError(module_.file_name() + " returned " + output.tagKind() + ", not a tensor");
  }
  at::Tensor v = output.toTensor();
  const int64_t batch = x_t.size(0);
  if (!HasShape(v, {batch, shape_.horizon, shape_.action_dim}) || v.scalar_type() != at::kFloat) {
    return InternalError(module_.file_name() + " returned velocity of shape " + ShapeString(v) + " and dtype " +
                         std::string(c10::toString(v.scalar_type())) + "; expected float32 " +
                         Dims({batch, shape_.horizon, shape_.action_dim}));
  }
  return v;
}

Result<PrefixCache> TorchScriptPrefixEncoder::Encode(const ObservationBatch& observation) const {
  SEAM_ASSIGN_OR_RETURN(c10::IValue output, module_.Forward({observation.images, observation.image_mask,
                                                             observation.tokens, observation.token_mask}));
  if (!output.isTuple() || output.toTupleRef().elements().size() != 3) {
    return InternalError(module_.file_name() + " must return a (K, V, prefix_mask) tuple");
  }
  const auto& elements = output.toTupleRef().elements();
  for (const auto& e : elements) {
    if (!e.isTensor()) return InternalError(module_.file_name() + " returned a non-tensor element");
  }
  PrefixCache cache{elements[0].toTensor(), elements[1].toTensor(), elements[2].toTensor()};
  const int64_t batch = observation.tokens.size(0);
  const auto kv = {static_cast<int64_t>(shape_.num_layers), batch, static_cast<int64_t>(shape_.prefix_len),
                   static_cast<int64_t>(shape_.head_dim)};
  if (!HasShape(cache.keys, kv) || !HasShape(cache.values, kv)) {
    return InternalError(module_.file_name() + " returned K " + ShapeString(cache.keys) + " and V " +
                         ShapeString(cache.values) + "; expected " + Dims(kv));
  }
  if (!HasShape(cache.mask, {batch, shape_.prefix_len}) || cache.mask.scalar_type() != at::kBool) {
    return InternalError(module_.file_name() + " returned prefix_mask " + ShapeString(cache.mask) + "; expected bool " +
                         Dims({batch, shape_.prefix_len}));
  }
  return cache;
}

}  // namespace seam
