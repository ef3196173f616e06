// ModelBundle: a loaded, verified model bundle (manifest + prefix.pt + expert.pt).
//
// Contract
// - Load() reads the manifest, verifies each file's SHA-256, loads the TorchScript
//   modules onto the requested device, checks the modules' int attributes against the
//   manifest, and runs a dry forward pass (which doubles as warm-up) that checks output
//   shapes. Any disagreement is refused with a message naming the bundle, the file and
//   the field: "manifest field 'horizon' is 50 but expert.pt says horizon = 10".
// - Devices: "cpu", "cuda" or "cuda:N". CUDA is refused with FAILED_PRECONDITION when
//   this LibTorch build has no CUDA or no GPU is visible.
// - compute_dtype "bfloat16" on a float32 bundle casts both modules' weights at load
//   (KeepsFloat32 keeps openpi's float32 set), before the dry run. Refused with
//   FAILED_PRECONDITION on a CPU without BF16 instructions (oneDNN would emulate them,
//   slower than float32), and INVALID_ARGUMENT for "float32" on a bfloat16 bundle or a
//   module that does not run with bfloat16 weights (its dry run fails).
// - Expert-only bundles (no prefix.pt; for the full-size denoise benchmark) load only
//   with `require_prefix = false`; prefix_encoder() is then null.
// Thread-safety: immutable after Load; accessors and the models are safe to share.
#pragma once

#include <memory>
#include <string>

#include <c10/core/Device.h>

#include "common/status.h"
#include "server/runtime/bundle_load_options.h"
#include "server/runtime/bundle_manifest.h"
#include "server/runtime/torchscript_modules.h"

namespace seam {

// The parameters openpi keeps in float32 when the rest runs in bfloat16, by name: every norm
// (names containing "norm"), the patch and position embeddings, and the expert's top-level
// projections (action_in_proj, action_out_proj, time_mlp_in, time_mlp_out). The same rule
// as model_export's mixed_precision.keeps_fp32, so a float32 bundle cast at load computes
// what its bfloat16 export computes.
bool KeepsFloat32(const std::string& parameter_name);

class ModelBundle {
 public:
  static Result<std::unique_ptr<ModelBundle>> Load(const std::string& bundle_dir,
                                                   const BundleLoadOptions& options = {});

  const std::string& directory() const { return directory_; }
  // What the matmuls run in: the manifest's dtype, or BundleLoadOptions::compute_dtype.
  const std::string& compute_dtype() const { return compute_dtype_; }
  const BundleManifest& manifest() const { return manifest_; }
  c10::Device device() const { return device_; }
  const ActionExpert& expert() const { return *expert_; }
  const PrefixEncoder* prefix_encoder() const { return prefix_.get(); }  // null: expert-only

  // An all-valid observation of zeros with the manifest's shapes, on the bundle's device.
  ObservationBatch ZeroObservation(int batch) const;
  // A K/V cache of the manifest's shapes filled with N(0, 1) from `seed`, all positions
  // valid: what the denoise benchmark feeds the expert when it skips the prefix pass.
  PrefixCache SyntheticPrefixCache(int batch, uint64_t seed) const;

 private:
  ModelBundle() : device_(c10::kCPU) {}

  std::string directory_;
  std::string compute_dtype_;
  BundleManifest manifest_;
  c10::Device device_;
  std::unique_ptr<TorchScriptPrefixEncoder> prefix_;
  std::unique_ptr<TorchScriptActionExpert> expert_;
};

// Parses "cpu", "cuda", "cuda:N" and checks that the device is usable.
Result<c10::Device> ParseDevice(const std::string& name);

}  // namespace seam
