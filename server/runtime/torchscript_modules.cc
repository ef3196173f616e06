#include "server/runtime/torchscript_modules.h"

#include <filesystem>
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

}  // namespace

std::string ShapeString(const at::Tensor& tensor) {
  if (!tensor.defined()) return "<undefined>";
  std::ostringstream out;
  out << tensor.sizes();
  return out.str();
}

TorchScriptModule::TorchScriptModule(torch::jit::Module module, std::string path,
                                     c10::Device device)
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

Result<at::Tensor> TorchScriptActionExpert::Velocity(const at::Tensor& x_t, const at::Tensor& t,
                                                     const PrefixCache& prefix) const {
  SEAM_ASSIGN_OR_RETURN(c10::IValue output,
                        module_.Forward({x_t, t, prefix.keys, prefix.values, prefix.mask}));
  if (!output.isTensor()) {
    return InternalError(module_.file_name() + " returned " + output.tagKind() + ", not a tensor");
  }
  at::Tensor v = output.toTensor();
  const int64_t batch = x_t.size(0);
  if (!HasShape(v, {batch, shape_.horizon, shape_.action_dim}) || v.scalar_type() != at::kFloat) {
    return InternalError(module_.file_name() + " returned velocity of shape " + ShapeString(v) +
                         " and dtype " + std::string(c10::toString(v.scalar_type())) +
                         "; expected float32 " + Dims({batch, shape_.horizon, shape_.action_dim}));
  }
  return v;
}

Result<PrefixCache> TorchScriptPrefixEncoder::Encode(const ObservationBatch& observation) const {
  SEAM_ASSIGN_OR_RETURN(c10::IValue output,
                        module_.Forward({observation.images, observation.image_mask,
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
  const auto kv = {static_cast<int64_t>(shape_.num_layers), batch,
                   static_cast<int64_t>(shape_.prefix_len), static_cast<int64_t>(shape_.head_dim)};
  if (!HasShape(cache.keys, kv) || !HasShape(cache.values, kv)) {
    return InternalError(module_.file_name() + " returned K " + ShapeString(cache.keys) + " and V " +
                         ShapeString(cache.values) + "; expected " + Dims(kv));
  }
  if (!HasShape(cache.mask, {batch, shape_.prefix_len}) || cache.mask.scalar_type() != at::kBool) {
    return InternalError(module_.file_name() + " returned prefix_mask " + ShapeString(cache.mask) +
                         "; expected bool " + Dims({batch, shape_.prefix_len}));
  }
  return cache;
}

}  // namespace seam
