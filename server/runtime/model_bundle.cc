#include "server/runtime/model_bundle.h"

#include <optional>

#include <ATen/CPUGeneratorImpl.h>
#include <spdlog/spdlog.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include "server/runtime/cpu_settings.h"
#include "server/runtime/file_checksum.h"
#include "server/runtime/torch_error.h"

namespace seam {
namespace {

Status VerifyChecksum(const std::string& dir, const ModuleFile& file, const char* field) {
  SEAM_ASSIGN_OR_RETURN(std::string actual, Sha256OfFile(dir + "/" + file.path));
  if (actual != file.sha256) {
    return DataLossError(file.path + " does not match manifest field 'files." + std::string(field) +
                         ".sha256' (manifest " + file.sha256.substr(0, 12) + "…, file " + actual.substr(0, 12) +
                         "…): the bundle is corrupt or was edited");
  }
  return Status::Ok();
}

// The manifest and the module must agree on every shape the runtime relies on.
Status CheckAttribute(const TorchScriptModule& module, const char* name, int64_t manifest_value) {
  SEAM_ASSIGN_OR_RETURN(int64_t module_value, module.IntAttribute(name));
  if (module_value != manifest_value) {
    return InvalidArgumentError("manifest field '" + std::string(name) + "' is " + std::to_string(manifest_value) +
                                " but " + module.file_name() + " says " + name + " = " + std::to_string(module_value));
  }
  return Status::Ok();
}

Status CheckExpertAttributes(const TorchScriptModule& m, const BundleManifest& manifest) {
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "horizon", manifest.horizon));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "action_dim", manifest.action_dim));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "num_layers", manifest.num_layers));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "head_dim", manifest.head_dim));
  return CheckAttribute(m, "prefix_len", manifest.prefix_len);
}

Status CheckPrefixAttributes(const TorchScriptModule& m, const BundleManifest& manifest) {
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "num_layers", manifest.num_layers));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "head_dim", manifest.head_dim));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "prefix_len", manifest.prefix_len));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "image_size", manifest.image_size));
  SEAM_RETURN_IF_ERROR(CheckAttribute(m, "num_cameras", static_cast<int64_t>(manifest.cameras.size())));
  return CheckAttribute(m, "max_tokens", manifest.max_tokens);
}

}  // namespace

Result<c10::Device> ParseDevice(const std::string& name) {
  c10::Device device(c10::kCPU);
  Status parsed = GuardTorch(
      "device '" + name + "' is not 'cpu', 'cuda' or 'cuda:N'", [&] { device = c10::Device(name); },
      StatusCode::kInvalidArgument);
  if (!parsed.ok()) return parsed;
  if (device.is_cpu()) return device;
  if (!device.is_cuda()) return InvalidArgumentError("device '" + name + "' is not supported; use cpu or cuda");
  if (!torch::cuda::is_available()) {
    return FailedPreconditionError("device '" + name +
                                   "' requested, but this LibTorch build has no CUDA or no GPU is visible");
  }
  if (device.has_index() && device.index() >= static_cast<int>(torch::cuda::device_count())) {
    return FailedPreconditionError("device '" + name + "' requested, but only " +
                                   std::to_string(torch::cuda::device_count()) + " GPU(s) are visible");
  }
  return device;
}

bool KeepsFloat32(const std::string& name) {
  for (const char* top : {"action_in_proj.", "action_out_proj.", "time_mlp_in.", "time_mlp_out."}) {
    if (name.rfind(top, 0) == 0) return true;
  }
  for (const char* fragment : {"norm", "patch_embedding", "position_embedding"}) {
    if (name.find(fragment) != std::string::npos) return true;
  }
  return false;
}

namespace {

// The dtype to cast the weights to, or none (serve as stored).
Result<std::optional<at::ScalarType>> ResolveComputeDtype(const BundleManifest& m, const BundleLoadOptions& options,
                                                          const c10::Device& device) {
  const std::string& wanted = options.compute_dtype;
  if (wanted.empty() || wanted == m.dtype) return std::optional<at::ScalarType>();
  if (wanted == "float32") {
    return InvalidArgumentError("--compute-dtype float32: the bundle's weights are stored in " + m.dtype +
                                " and cannot be widened back; export it in float32");
  }
  if (wanted != "bfloat16") {
    return InvalidArgumentError("--compute-dtype must be float32 or bfloat16, got '" + wanted + "'");
  }
  if (device.is_cpu()) {
    const CpuFeatures features = DetectCpuFeatures();
    if (!SupportsBf16(features)) {
      return FailedPreconditionError(
          "--compute-dtype bfloat16: this CPU has no BF16 instructions (AVX512_BF16 or AMX_BF16; it has " +
          features.ToString() + "), so oneDNN would emulate bf16, slower than float32");
    }
  }
  return std::optional<at::ScalarType>(at::kBFloat16);
}

}  // namespace

Result<std::unique_ptr<ModelBundle>> ModelBundle::Load(const std::string& bundle_dir,
                                                       const BundleLoadOptions& options) {
  const std::string context = "bundle '" + bundle_dir + "'";
  auto fail = [&](const Status& s) { return s.WithContext(context); };

  std::unique_ptr<ModelBundle> bundle(new ModelBundle());
  bundle->directory_ = bundle_dir;
  Result<BundleManifest> manifest = ReadBundleManifest(bundle_dir);
  if (!manifest.ok()) return fail(manifest.status());
  bundle->manifest_ = std::move(manifest).value();
  const BundleManifest& m = bundle->manifest_;

  Result<c10::Device> device = ParseDevice(options.device);
  if (!device.ok()) return fail(device.status());
  bundle->device_ = *device;

  if (!m.prefix_file && options.require_prefix) {
    return fail(FailedPreconditionError(
        "manifest field 'files.prefix' is null (an expert-only bundle); this use needs prefix.pt"));
  }
  if (options.verify_checksums) {
    if (Status s = VerifyChecksum(bundle_dir, m.expert_file, "expert"); !s.ok()) return fail(s);
    if (m.prefix_file) {
      if (Status s = VerifyChecksum(bundle_dir, *m.prefix_file, "prefix"); !s.ok()) return fail(s);
    }
  }

  Result<std::optional<at::ScalarType>> resolved = ResolveComputeDtype(m, options, *device);
  if (!resolved.ok()) return fail(resolved.status());
  const std::optional<at::ScalarType> cast = *resolved;
  bundle->compute_dtype_ = options.compute_dtype.empty() ? m.dtype : options.compute_dtype;
  auto cast_module = [&](TorchScriptModule& module) -> Status {
    if (!cast) return Status::Ok();
    SEAM_ASSIGN_OR_RETURN(const int count, module.CastParameters(*cast, KeepsFloat32));
    spdlog::info("{}: {} parameter tensors cast to {} for compute", module.file_name(), count, bundle->compute_dtype_);
    return Status::Ok();
  };

  Result<TorchScriptModule> expert_module = TorchScriptModule::Load(bundle_dir + "/" + m.expert_file.path, *device);
  if (!expert_module.ok()) return fail(expert_module.status());
  if (Status s = cast_module(*expert_module); !s.ok()) return fail(s);
  if (Status s = CheckExpertAttributes(*expert_module, m); !s.ok()) return fail(s);
  bundle->expert_ =
      std::make_unique<TorchScriptActionExpert>(std::move(expert_module).value(), ExpertShape{m.horizon, m.action_dim});
  if (m.prefix_file) {
    Result<TorchScriptModule> prefix_module = TorchScriptModule::Load(bundle_dir + "/" + m.prefix_file->path, *device);
    if (!prefix_module.ok()) return fail(prefix_module.status());
    if (Status s = cast_module(*prefix_module); !s.ok()) return fail(s);
    if (Status s = CheckPrefixAttributes(*prefix_module, m); !s.ok()) return fail(s);
    bundle->prefix_ = std::make_unique<TorchScriptPrefixEncoder>(std::move(prefix_module).value(),
                                                                 PrefixShape{m.num_layers, m.prefix_len, m.head_dim});
  }

  // Dry run: proves the modules run and return what the manifest promises, and warms
  // up TorchScript's profiling executor so the first real request is not the slow one.
  const int passes = std::max(1, options.warmup_passes);
  for (int pass = 0; pass < passes; ++pass) {
    c10::InferenceMode inference_mode;
    PrefixCache cache = bundle->SyntheticPrefixCache(1, 0);
    if (bundle->prefix_) {
      Result<PrefixCache> encoded = bundle->prefix_->Encode(bundle->ZeroObservation(1));
      if (!encoded.ok()) return fail(encoded.status().WithContext("dry run"));
      cache = std::move(encoded).value();
    }
    at::Tensor x = torch::zeros({1, m.horizon, m.action_dim}, torch::dtype(torch::kFloat32).device(*device));
    at::Tensor t = torch::ones({1}, torch::dtype(torch::kFloat32).device(*device));
    Result<at::Tensor> v = bundle->expert_->Velocity(x, t, cache);
    if (!v.ok() && cast) {
      return fail(
          InvalidArgumentError("--compute-dtype " + bundle->compute_dtype_ +
                               ": the modules do not run with cast weights (" + v.status().message() +
                               "); export the bundle in that dtype, or write it again with today's code (python3 -m "
                               "seam_export.reexport, docs/performance.md)"));
    }
    if (!v.ok()) return fail(v.status().WithContext("dry run"));
    bool finite = true;
    Status checked = GuardTorch("dry run", [&] { finite = torch::isfinite(*v).all().item<bool>(); });
    if (!checked.ok()) return fail(checked);
    if (!finite) return fail(InternalError("dry run: expert.pt returned non-finite velocities"));
  }
  return bundle;
}

ObservationBatch ModelBundle::ZeroObservation(int batch) const {
  const auto on = torch::TensorOptions().device(device_);
  const int64_t cameras = static_cast<int64_t>(manifest_.cameras.size());
  const int64_t size = manifest_.image_size;
  return ObservationBatch{
      torch::zeros({batch, cameras, 3, size, size}, on.dtype(torch::kFloat32)),
      torch::ones({batch, cameras}, on.dtype(torch::kBool)),
      torch::zeros({batch, manifest_.max_tokens}, on.dtype(torch::kInt64)),
      torch::ones({batch, manifest_.max_tokens}, on.dtype(torch::kBool)),
  };
}

PrefixCache ModelBundle::SyntheticPrefixCache(int batch, uint64_t seed) const {
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  const std::vector<int64_t> kv{manifest_.num_layers, batch, manifest_.prefix_len, manifest_.head_dim};
  const auto cpu_float = torch::dtype(torch::kFloat32);
  return PrefixCache{
      torch::randn(kv, generator, cpu_float).to(device_),
      torch::randn(kv, generator, cpu_float).to(device_),
      torch::ones({batch, manifest_.prefix_len}, torch::dtype(torch::kBool).device(device_)),
  };
}

}  // namespace seam
