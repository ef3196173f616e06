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
};

}  // namespace seam
