// The cached-prefix denoising-loop benchmark, with the seed paper's timing columns.
//
// Contract
// - Times one N-step chunk per method on the same expert and the same K/V cache, methods
//   interleaved round by round (the order rotates every round) so drift and thermal
//   effects hit every method alike. Warm-up rounds are discarded; figures are medians.
// - Columns (per method): Chunk = median ms per N-step chunk; Step = Chunk / N;
//   Extra = median over rounds of (chunk − baseline chunk of the same round) / N;
//   D-Cost = median over rounds of chunk / baseline chunk of the same round. Pairing
//   within a round cancels the slow drift of a shared machine, which would otherwise
//   swamp a sub-percent difference. Because Extra is still a difference of two noisy
//   timings, the in-loop guidance cost is also measured directly (guidance_us_per_step,
//   clocked around the guidance calls only).
// - Clocks inside the loop give two figures that the shared machine's noise cannot hide:
//   d_cost_in_loop = loop time / (loop time − guidance time), the method's own cost on top
//   of the same loop, and host_overhead_pct = (loop − expert calls − guidance) / expert
//   calls, what the C++ loop adds around the TorchScript calls.
// - A "raw expert" row times N bare expert calls, to show what the C++ host loop adds:
//   host_loop_overhead_pct = median over rounds of (baseline chunk / raw chunk − 1).
// - "baseline" is always measured (it is every ratio's denominator).
// - Methods: "baseline", "seam" (VLS), "rtc" (RTC with the vector-Jacobian product: a
//   backward pass per step, its rows run with autograd), "rtc-nojac" (g = r), "bid"
//   (best-of-n). Their tail comes from a baseline chunk sampled before timing (rows K..H,
//   real dims), so guidance works on realistic values; guidance objects (and BID's
//   selectors) are built inside the timed region, as a request would.
// - BID's chunk time is one sampler call over batch·n rows (the prefix cache expanded to
//   n rows per query, a view) plus scoring and choosing; its candidate noise is made
//   before timing, as every method's is. Its guidance_us is the scoring, and its
//   d_cost_in_loop is (loop + scoring) / loop: the n-row batch itself shows in D-Cost.
// - RTC's guidance_us includes the backward passes (vjp_us_per_step shows them alone);
//   the extra cost of recording the forward pass for autograd lands in expert time, so
//   for "rtc" D-Cost, not d_cost_in_loop, is the whole cost.
// Thread-safety: runs on the calling thread; the expert must not be shared with a
// concurrent user while it runs (that would corrupt the timings, not the results).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/guidance/rtc_guidance.h"
#include "server/guidance/vls_guidance.h"
#include "server/runtime/action_expert.h"

namespace seam {

struct DenoiseBenchmarkOptions {
  std::vector<std::string> methods = {"baseline", "seam"};
  int num_steps = 10;       // N
  int batch = 1;            // rows per chunk query
  int warmup = 2;           // discarded rounds
  int repeats = 10;         // measured rounds
  int execute_steps = 10;   // K: the tail is rows K..H of the previous chunk
  VlsOptions vls;           // λ, M, dims for "seam"
  RtcOptions rtc;           // β, schedule, d, dims for "rtc" and "rtc-nojac" (and BID's W)
  int bid_candidates = 16;  // n for "bid"
  uint64_t seed = 0;
};

struct MethodTiming {
  std::string name;
  double ms_per_chunk = 0;  // median
  double ms_per_step = 0;
  double extra_ms_per_step = 0;
  double d_cost = 0;
  double guidance_us_per_step = 0;  // median, measured inside the loop
  double expert_ms_per_chunk = 0;   // median sum of expert calls inside the loop
  double d_cost_in_loop = 1.0;      // median loop / (loop − guidance)
  double host_overhead_pct = 0;     // median (loop − expert − guidance) / expert, in %
  double vjp_us_per_step = 0;       // median, the backward passes alone (rtc)
  int rows = 0;                     // rows per sampler call: batch, or batch·n for bid
  std::vector<double> chunk_ms;     // every measured round, in order
};

struct DenoiseBenchmarkReport {
  std::vector<MethodTiming> methods;  // in the order requested, baseline first
  double raw_expert_ms_per_chunk = 0;
  double host_loop_overhead_pct = 0;
  DenoiseBenchmarkOptions options;
};

// The method names this build can benchmark.
const std::vector<std::string>& SupportedDenoiseMethods();

using ProgressCallback = std::function<void(int done, int total, const std::string& note)>;

Result<DenoiseBenchmarkReport> RunDenoiseBenchmark(const ActionExpert& expert, const PrefixCache& prefix,
                                                   const ChunkGeometry& geometry,
                                                   const DenoiseBenchmarkOptions& options,
                                                   const ProgressCallback& progress = nullptr);

}  // namespace seam
