// BundleLoadOptions: how ModelBundle::Load (model_bundle.h) reads a bundle. Plain values,
// torch-free, so that the service's ServerOptions can hold them (the one place seam-server's
// flags are bound) without seeing LibTorch.
// Thread-safety: a value type.
#pragma once

#include <string>

namespace seam {

struct BundleLoadOptions {
  std::string device = "cpu";  // cpu, cuda or cuda:N
  bool verify_checksums = true;
  bool require_prefix = true;  // false loads expert-only bundles (the full-size denoise benchmark)
  int warmup_passes = 2;       // TorchScript's profiling executor specialises on the first calls
  // The dtype the large matmuls run in: "" = as stored (the manifest's dtype), "float32" or
  // "bfloat16". A float32 bundle served in bfloat16 has its weights cast at load, except
  // what openpi keeps in float32 (KeepsFloat32 in model_bundle.h); a bfloat16 bundle cannot
  // be served in float32 (its weights are already rounded).
  std::string compute_dtype;
};

}  // namespace seam
