// seam-demo: samples action chunks in-process and compares the baseline with SEAM.
//
// Each episode encodes one observation, then rolls out a chain of chunks, executing K
// actions of each. The baseline samples every chunk independently; SEAM guides each
// chunk toward the previous chunk's unexecuted tail. Both use the same seeds, so they
// differ only by the method. It prints the seed paper's smoothness metrics on the
// executed actions and the denoising cost of each method.
#include <cstdio>
#include <memory>

#include <ATen/CPUGeneratorImpl.h>
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include "tools/metrics/smoothness_metrics.h"
#include "tools/common/progress.h"
#include "server/guidance/vls_guidance.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/model_bundle.h"
#include "server/runtime/row_noise.h"
#include "server/runtime/thread_config.h"
#include "tools/common/tool_model.h"

namespace seam {
namespace {

struct DemoFlags {
  std::string model;
  std::string device = "cpu";
  int episodes = 6;
  int chunks = 6;
  uint64_t seed = 0;
  std::string dims = "all";
  VlsOptions vls;
  ThreadSettings threads;
};

ObservationBatch RandomObservation(const ModelBundle& bundle, uint64_t seed) {
  const BundleManifest& m = bundle.manifest();
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(seed);
  const int64_t cameras = static_cast<int64_t>(m.cameras.size());
  ObservationBatch obs = bundle.ZeroObservation(1);
  obs.images = (torch::rand({1, cameras, 3, m.image_size, m.image_size}, g) * 2 - 1).to(bundle.device());
  obs.tokens = torch::randint(0, 256, {1, m.max_tokens}, g, torch::kInt64).to(bundle.device());
  return obs;
}

struct MethodRun {
  const char* name;
  bool guided;
  SmoothnessAccumulator smoothness;
  double denoise_ms = 0;
  int chunks = 0;
};

int Run(const DemoFlags& flags) {
  spdlog::info("threads: {}", ApplyThreadSettings(flags.threads).ToString());
  BundleLoadOptions load;
  load.device = flags.device;
  Result<ToolModel> model = LoadToolModel(flags.model, load, flags.dims);
  if (!model.ok()) {
    spdlog::error("{}", model.status().ToString());
    return 2;
  }
  std::unique_ptr<ModelBundle>& bundle = model->bundle;
  const BundleManifest& m = bundle->manifest();
  VlsOptions vls = flags.vls;
  vls.dims = model->guided_dims;
  const int horizon = m.horizon, k = m.default_execute_steps, real = m.real_action_dim;
  spdlog::info("model {} ({}): H={} D={} real dims={} N={} K={}; SEAM lambda={} M={} dims={}", m.name, m.config,
               horizon, m.action_dim, real, m.default_num_steps, k, flags.vls.lambda, flags.vls.window, flags.dims);
  EulerSampler sampler(&bundle->expert());
  MethodRun runs[] = {{"baseline", false, SmoothnessAccumulator(k)}, {"seam", true, SmoothnessAccumulator(k)}};
  double prefix_ms = 0;
  ProgressLine progress("demo", flags.episodes);

  for (int e = 0; e < flags.episodes; ++e) {
    const auto prefix_start = std::chrono::steady_clock::now();
    auto cache = bundle->prefix_encoder()->Encode(RandomObservation(*bundle, flags.seed + static_cast<uint64_t>(e)));
    prefix_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - prefix_start).count();
    if (!cache.ok()) {
      spdlog::error("{}", cache.status().ToString());
      return 1;
    }
    for (MethodRun& run : runs) {
      ActionTrajectory executed(static_cast<Eigen::Index>(flags.chunks) * k, real);
      at::Tensor previous;
      for (int c = 0; c < flags.chunks; ++c) {
        std::unique_ptr<VlsGuidance> guidance;
        if (run.guided && previous.defined()) {
          at::Tensor tail = previous.slice(0, k, horizon).slice(1, 0, real).contiguous();
          auto created = VlsGuidance::Create(
              vls, m.geometry(), std::vector<float>(tail.data_ptr<float>(), tail.data_ptr<float>() + tail.numel()),
              horizon - k);
          if (!created.ok()) {
            spdlog::error("{}", created.status().ToString());
            return 2;
          }
          guidance = std::move(created).value();
        }
        const uint64_t seed = flags.seed * 1000003 + static_cast<uint64_t>(e) * 1000 + static_cast<uint64_t>(c);
        SamplerStats stats;
        auto chunk = sampler.Sample(*cache, BatchNoise({seed}, horizon, m.action_dim), {guidance.get()},
                                    m.default_num_steps, &stats);
        if (!chunk.ok()) {
          spdlog::error("{}", chunk.status().ToString());
          return 1;
        }
        run.denoise_ms += static_cast<double>(stats.loop_us) / 1000.0;
        ++run.chunks;
        previous = (*chunk)[0];
        at::Tensor head = previous.slice(0, 0, k).slice(1, 0, real).to(torch::kFloat64).contiguous();
        executed.block(static_cast<Eigen::Index>(c) * k, 0, k, real) =
            Eigen::Map<const ActionTrajectory>(head.data_ptr<double>(), k, real);
      }
      run.smoothness.AddEpisode(executed);
    }
    progress.Update(e + 1);
  }
  progress.Finish();

  const SmoothnessMetrics base = runs[0].smoothness.Summary();
  std::printf("\n%d episodes x %d chunks, executed actions in normalized units (%s)\n", flags.episodes, flags.chunks,
              m.name.c_str());
  std::printf("%-9s %9s %9s %9s %9s %13s\n", "method", "BJ", "IJ", "CD", "AV_b", "denoise ms");
  for (const MethodRun& run : runs) {
    const SmoothnessMetrics s = run.smoothness.Summary();
    std::printf("%-9s %9.4f %9.4f %9.4f %9.4f %13.2f\n", run.name, s.boundary_jerk, s.interior_jerk,
                s.chunk_discontinuity, s.boundary_accel_variance, run.denoise_ms / run.chunks);
  }
  const SmoothnessMetrics seam = runs[1].smoothness.Summary();
  auto change = [](double after, double before) { return before > 0 ? 100.0 * (after / before - 1.0) : 0.0; };
  std::printf("SEAM vs baseline: BJ %+.1f%%, CD %+.1f%%, AV_b %+.1f%%, denoise cost %.3fx; prefix pass %.1f ms\n",
              change(seam.boundary_jerk, base.boundary_jerk),
              change(seam.chunk_discontinuity, base.chunk_discontinuity),
              change(seam.boundary_accel_variance, base.boundary_accel_variance),
              runs[1].denoise_ms / runs[0].denoise_ms, prefix_ms / flags.episodes);
  return 0;
}

}  // namespace
}  // namespace seam

int main(int argc, char** argv) {
  CLI::App app{"seam-demo: in-process chunk sampling, baseline vs SEAM"};
  seam::DemoFlags flags;
  app.add_option("--model", flags.model, "Model bundle directory")->required()->check(CLI::ExistingDirectory);
  app.add_option("--device", flags.device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--episodes", flags.episodes, "Episodes (observations)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--chunks", flags.chunks, "Chunks per episode")->capture_default_str()->check(CLI::Range(2, 1000));
  app.add_option("--seed", flags.seed, "Base seed")->capture_default_str();
  app.add_option("--lambda", flags.vls.lambda, "SEAM lambda")->capture_default_str();
  app.add_option("--window", flags.vls.window, "SEAM window M")->capture_default_str();
  app.add_option("--dims", flags.dims, "Guided dims: all, a manifest dim group, or indices 0,1,2")
      ->capture_default_str();
  app.add_option("--intra-op-threads", flags.threads.intra_op_threads, "LibTorch intra-op threads")
      ->capture_default_str();
  app.add_option("--blas-threads", flags.threads.blas_threads, "OpenBLAS threads (0 = all cores)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return seam::Run(flags);
}
