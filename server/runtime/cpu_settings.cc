#include "server/runtime/cpu_settings.h"

#include <malloc.h>

#include <cstdlib>

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

namespace seam {
namespace {

constexpr int kRetainBytes = 1 << 30;

}  // namespace

std::string CpuFeatures::ToString() const {
  std::string out;
  auto add = [&out](bool has, const char* name) {
    if (!has) return;
    if (!out.empty()) out += ' ';
    out += name;
  };
  add(avx2, "avx2");
  add(avx512f, "avx512f");
  add(avx512bw, "avx512bw");
  add(avx512vl, "avx512vl");
  add(avx512dq, "avx512dq");
  add(avx512_vnni, "avx512_vnni");
  add(avx512_bf16, "avx512_bf16");
  add(amx_bf16, "amx_bf16");
  return out.empty() ? "none of avx2/avx512/bf16" : out;
}

CpuFeatures DetectCpuFeatures() {
  CpuFeatures f;
#if defined(__x86_64__) || defined(__i386__)
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx)) {
    f.avx2 = (ebx >> 5) & 1u;
    f.avx512f = (ebx >> 16) & 1u;
    f.avx512dq = (ebx >> 17) & 1u;
    f.avx512bw = (ebx >> 30) & 1u;
    f.avx512vl = (ebx >> 31) & 1u;
    f.avx512_vnni = (ecx >> 11) & 1u;
    f.amx_bf16 = (edx >> 22) & 1u;
    if (eax >= 1 && __get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx)) f.avx512_bf16 = (eax >> 5) & 1u;
  }
#endif
  return f;
}

bool SupportsBf16(const CpuFeatures& features) { return features.avx512_bf16 || features.amx_bf16; }

CpuCapabilityChoice ChooseAtenCapability(const CpuFeatures& features, const char* env_value) {
  if (env_value != nullptr && *env_value != '\0') {
    return {env_value, std::string("$ATEN_CPU_CAPABILITY=") + env_value + " (set by the user)"};
  }
  if (features.avx512f && features.avx512bw && features.avx512vl && features.avx512dq) {
    return {"avx512", "avx512 (the CPU has AVX-512 F/BW/VL/DQ)"};
  }
  return {"", std::string("ATen's default (no AVX-512 F/BW/VL/DQ") + (features.avx2 ? "; AVX2 available)" : ")")};
}

CpuCapabilityChoice ApplyCpuCapability() {
  const char* env = std::getenv("ATEN_CPU_CAPABILITY");
  CpuCapabilityChoice choice = ChooseAtenCapability(DetectCpuFeatures(), env);
  if ((env == nullptr || *env == '\0') && !choice.capability.empty()) {
    setenv("ATEN_CPU_CAPABILITY", choice.capability.c_str(), /*overwrite=*/0);
  }
  return choice;
}

std::string ApplyAllocatorSettings(bool retain) {
  if (!retain) return "glibc malloc defaults (freed activations go back to the kernel)";
  const bool ok = mallopt(M_MMAP_THRESHOLD, kRetainBytes) == 1 && mallopt(M_TRIM_THRESHOLD, kRetainBytes) == 1;
  return ok ? "freed blocks up to 1 GiB stay in the heap (mmap and trim thresholds raised)"
            : "mallopt refused the thresholds; glibc defaults kept";
}

ThreadSettings DefaultThreadsFor(std::string_view dtype, int cores) {
  ThreadSettings s;
  const int n = cores > 0 ? cores : 1;
  if (dtype == "bfloat16") {
    s.intra_op_threads = n;
    s.blas_threads = 1;
  } else {
    s.intra_op_threads = 1;
    s.blas_threads = n;
  }
  return s;
}

}  // namespace seam
