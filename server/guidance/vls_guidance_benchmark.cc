// Microbenchmark of one VLS correction (Google Benchmark): the per-step cost SEAM adds to
// the denoising loop, independent of any model. Run:
//   build/server/guidance/vls_guidance_benchmark [--benchmark_format=json]
// The target is <= 10 µs per step at M = 20 over D = 32 guided dims.
#include <benchmark/benchmark.h>

#include <random>

#include "server/guidance/vls_guidance.h"

namespace seam {
namespace {

void BM_VlsAfterEulerStep(benchmark::State& state) {
  const int window = static_cast<int>(state.range(0));
  const int dims = static_cast<int>(state.range(1));
  const ChunkGeometry geometry{50, 32, dims};
  std::mt19937 rng(0);
  std::normal_distribution<float> normal;
  std::vector<float> tail(static_cast<size_t>(40 * dims));
  for (float& v : tail) v = normal(rng);
  auto vls = VlsGuidance::Create({0.1, window, {}}, geometry, tail, 40);
  if (!vls.ok()) {
    state.SkipWithError(vls.status().ToString().c_str());
    return;
  }
  std::vector<float> candidate(50 * 32);
  for (float& v : candidate) v = normal(rng);
  RowStep row{candidate.data(), candidate.data(), candidate.data(), 50, 32};
  int step = 0;
  for (auto _ : state) {
    const StepContext ctx{step, 10, 1.0 - step / 10.0, 1.0 - (step + 1) / 10.0};
    (*vls)->AfterEulerStep(ctx, row);
    benchmark::DoNotOptimize(candidate.data());
    benchmark::ClobberMemory();
    step = (step + 1) % 10;
  }
  state.SetItemsProcessed(state.iterations() * window * dims);
}
BENCHMARK(BM_VlsAfterEulerStep)->Args({20, 32})->Args({20, 7})->Args({40, 32})->Args({2, 3});

void BM_VlsCreate(benchmark::State& state) {
  const ChunkGeometry geometry{50, 32, 32};
  std::vector<float> tail(40 * 32, 0.5f);
  for (auto _ : state) {
    auto vls = VlsGuidance::Create({0.1, 20, {}}, geometry, tail, 40);
    benchmark::DoNotOptimize(vls);
  }
}
BENCHMARK(BM_VlsCreate);

}  // namespace
}  // namespace seam

BENCHMARK_MAIN();
