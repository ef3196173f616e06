#include "server/runtime/thread_config.h"

#include <dlfcn.h>

#include <algorithm>
#include <thread>

#include <ATen/Parallel.h>

namespace seam {

std::string AppliedThreadSettings::ToString() const {
  std::string out = "intra-op threads " + std::to_string(intra_op_threads) + ", OpenBLAS threads ";
  out += blas_threads < 0 ? std::string("n/a (OpenBLAS not loaded)") : std::to_string(blas_threads);
  if (!blas_config.empty()) out += " (" + blas_config + ")";
  return out;
}

AppliedThreadSettings ApplyThreadSettings(const ThreadSettings& settings) {
  AppliedThreadSettings applied;
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  applied.intra_op_threads = std::max(1, settings.intra_op_threads);
  at::set_num_threads(applied.intra_op_threads);
  try {
    at::set_num_interop_threads(1);  // throws if inter-op work already started; harmless
  } catch (...) {
  }

  using SetThreads = void (*)(int);
  using GetConfig = char* (*)();
  auto set_blas = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  auto get_config = reinterpret_cast<GetConfig>(dlsym(RTLD_DEFAULT, "openblas_get_config"));
  if (set_blas) {
    applied.blas_threads = settings.blas_threads > 0 ? settings.blas_threads : cores;
    set_blas(applied.blas_threads);
  } else {
    applied.blas_threads = -1;
  }
  if (get_config) applied.blas_config = get_config();
  return applied;
}

}  // namespace seam
