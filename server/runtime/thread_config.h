// Thread settings for LibTorch and OpenBLAS, chosen on purpose.
//
// Why: Debian's LibTorch runs GEMMs through OpenBLAS (pthread build) and elementwise ops
// through OpenMP. Both pools spin while waiting, so on a small machine running both at
// full width makes them fight (docs/performance.md, "Thread settings"): OpenBLAS at one
// thread per core speeds GEMMs up, while more OpenMP threads add nothing to GEMMs and slow
// elementwise ops when OpenBLAS is also wide. Default: OpenBLAS = all cores, OpenMP
// intra-op = 1, inter-op = 1.
//
// Contract: ApplyThreadSettings is called once at process start, before any model runs.
// It reports what it actually applied (OpenBLAS is controlled only if its
// openblas_set_num_threads symbol is present in the process).
// Thread-safety: call from one thread, before worker threads start.
#pragma once

#include <string>

namespace seam {

struct ThreadSettings {
  int intra_op_threads = 1;  // LibTorch / OpenMP intra-op pool
  int blas_threads = 0;      // OpenBLAS; 0 = one per hardware thread
};

struct AppliedThreadSettings {
  int intra_op_threads = 0;
  int blas_threads = 0;     // -1 if OpenBLAS was not found in the process
  std::string blas_config;  // openblas_get_config() when available
  std::string ToString() const;
};

AppliedThreadSettings ApplyThreadSettings(const ThreadSettings& settings);

}  // namespace seam
