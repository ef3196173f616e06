// CPU settings that must be chosen before the first LibTorch kernel runs: which of ATen's
// kernel sets to use, how glibc's allocator treats freed activations, and the thread
// defaults for a compute dtype (docs/performance.md, "CPU settings").
//
// Contract
// - DetectCpuFeatures reads CPUID (x86-64; all false elsewhere).
// - ChooseAtenCapability is pure: the user's $ATEN_CPU_CAPABILITY wins; else "avx512" when
//   the CPU has AVX-512 F, BW, VL and DQ (what ATen's AVX-512 kernels need); else nothing is
//   set and ATen picks (AVX2 or its default). Why: Debian's LibTorch 1.13 picks AVX2 even on
//   AVX-512 machines, and its elementwise kernels (softmax, GELU, casts) run faster with
//   AVX-512 (docs/performance.md, "CPU settings").
// - ApplyCpuCapability sets $ATEN_CPU_CAPABILITY accordingly. ATen reads it once, at its
//   first dispatch, so call it before any tensor op.
// - ApplyAllocatorSettings(retain): glibc returns freed blocks above its mmap threshold to
//   the kernel at once, so every request faults its large activations in again (pi05-small's
//   prefix allocates many blocks of several MB). With `retain`, the mmap and trim thresholds
//   are raised to 1 GiB: freed activations stay in the heap for the next request (RSS keeps
//   the peak activation footprint) and the prefix runs faster (measured in
//   tools/results/bench/cpu/cpu.md).
// - BF16 support: SupportsBf16 is true when the CPU has AVX512_BF16 or AMX_BF16, the
//   instructions oneDNN uses for bf16 matmuls; without them it emulates bf16, slower than
//   float32.
// - DefaultThreadsFor(dtype, cores): float32 runs its GEMMs on OpenBLAS and wants its threads
//   there (OpenMP 1, OpenBLAS all cores); bfloat16 runs them in oneDNN on OpenMP threads
//   (OpenMP all cores, OpenBLAS 1). Both pools spin while idle, so only one is wide.
// Thread-safety: call the Apply functions from one thread at process start.
#pragma once

#include <string>
#include <string_view>

#include "server/runtime/thread_config.h"

namespace seam {

struct CpuFeatures {
  bool avx2 = false;
  bool avx512f = false;
  bool avx512bw = false;
  bool avx512vl = false;
  bool avx512dq = false;
  bool avx512_vnni = false;
  bool avx512_bf16 = false;
  bool amx_bf16 = false;
  std::string ToString() const;  // "avx2 avx512f ... avx512_bf16"
};

CpuFeatures DetectCpuFeatures();
bool SupportsBf16(const CpuFeatures& features);

struct CpuCapabilityChoice {
  std::string capability;  // what ATen will use: "avx512", or "" (ATen's own choice)
  std::string reason;      // for the startup log
};

// `env_value`: $ATEN_CPU_CAPABILITY, or null when unset.
CpuCapabilityChoice ChooseAtenCapability(const CpuFeatures& features, const char* env_value);
CpuCapabilityChoice ApplyCpuCapability();

// Returns what it did, for the startup log.
std::string ApplyAllocatorSettings(bool retain);

// `dtype`: "float32" or "bfloat16"; anything else is treated as float32.
ThreadSettings DefaultThreadsFor(std::string_view dtype, int cores);

}  // namespace seam
