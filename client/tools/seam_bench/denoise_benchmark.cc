#include "client/tools/seam_bench/denoise_benchmark.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>

#include <c10/core/InferenceMode.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include "server/runtime/euler_sampler.h"
#include "server/runtime/row_noise.h"

namespace seam {
namespace {

using Clock = std::chrono::steady_clock;
constexpr const char* kRawExpert = "raw-expert";

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Per-row guidance for one method; empty unique_ptrs mean baseline rows.
Result<std::vector<std::unique_ptr<Guidance>>> MakeGuidance(const std::string& method,
                                                            const DenoiseBenchmarkOptions& options,
                                                            const ChunkGeometry& geometry,
                                                            const std::vector<std::vector<float>>& tails,
                                                            int tail_rows) {
  std::vector<std::unique_ptr<Guidance>> rows(static_cast<size_t>(options.batch));
  if (method == "baseline") return rows;
  if (method == VlsGuidance::kName) {
    for (size_t b = 0; b < rows.size(); ++b) {
      SEAM_ASSIGN_OR_RETURN(rows[b], VlsGuidance::Create(options.vls, geometry, tails[b], tail_rows));
    }
    return rows;
  }
  return InvalidArgumentError("unknown method '" + method + "'");
}

std::vector<const Guidance*> Pointers(const std::vector<std::unique_ptr<Guidance>>& rows) {
  std::vector<const Guidance*> out;
  out.reserve(rows.size());
  for (const auto& r : rows) out.push_back(r.get());
  return out;
}

}  // namespace

const std::vector<std::string>& SupportedDenoiseMethods() {
  static const std::vector<std::string> methods = {"baseline", std::string(VlsGuidance::kName)};
  return methods;
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const size_t mid = values.size() / 2;
  return values.size() % 2 ? values[mid] : 0.5 * (values[mid - 1] + values[mid]);
}

Result<DenoiseBenchmarkReport> RunDenoiseBenchmark(const ActionExpert& expert,
                                                   const PrefixCache& prefix,
                                                   const ChunkGeometry& geometry,
                                                   const DenoiseBenchmarkOptions& options,
                                                   const ProgressCallback& progress) {
  if (options.batch < 1 || options.repeats < 1 || options.warmup < 0) {
    return InvalidArgumentError("batch and repeats must be >= 1 and warmup >= 0");
  }
  if (options.execute_steps < 1 || options.execute_steps >= geometry.horizon) {
    return InvalidArgumentError("execute_steps (K) must be in [1, horizon)");
  }
  const auto& supported = SupportedDenoiseMethods();
  std::vector<std::string> methods = {"baseline"};
  for (const auto& m : options.methods) {
    if (std::find(supported.begin(), supported.end(), m) == supported.end()) {
      std::string list;
      for (const auto& s : supported) list += (list.empty() ? "" : ", ") + s;
      return InvalidArgumentError("unknown method '" + m + "' (supported: " + list + ")");
    }
    if (std::find(methods.begin(), methods.end(), m) == methods.end()) methods.push_back(m);
  }

  EulerSampler sampler(&expert);
  const int horizon = geometry.horizon;
  const int action_dim = geometry.action_dim;
  std::vector<uint64_t> seeds;
  for (int b = 0; b < options.batch; ++b) seeds.push_back(options.seed + static_cast<uint64_t>(b));
  const at::Tensor noise = BatchNoise(seeds, horizon, action_dim);

  // The previous chunk's tail, from an untimed baseline sample with other seeds.
  std::vector<uint64_t> previous_seeds;
  for (uint64_t s : seeds) previous_seeds.push_back(s + 1000003);
  std::vector<const Guidance*> no_guidance(static_cast<size_t>(options.batch), nullptr);
  Result<at::Tensor> previous = sampler.Sample(prefix, BatchNoise(previous_seeds, horizon, action_dim),
                                               no_guidance, options.num_steps);
  if (!previous.ok()) return previous.status();
  const int tail_rows = horizon - options.execute_steps;
  std::vector<std::vector<float>> tails;
  for (int b = 0; b < options.batch; ++b) {
    at::Tensor tail = (*previous)[b].slice(0, options.execute_steps, horizon)
                          .slice(1, 0, geometry.real_action_dim).contiguous();
    tails.emplace_back(tail.data_ptr<float>(), tail.data_ptr<float>() + tail.numel());
  }

  std::vector<std::string> rotation = methods;
  rotation.push_back(kRawExpert);
  struct Samples {
    std::vector<double> chunk_ms, guidance_us_per_step, expert_ms;
    std::vector<double> guidance_cost_ratio;  // loop / (loop − guidance), per round
    std::vector<double> host_overhead_pct;    // (loop − expert − guidance) / expert, per round
  };
  std::vector<Samples> samples(rotation.size());
  const int rounds = options.warmup + options.repeats;
  const auto float_options = torch::dtype(torch::kFloat32).device(expert.device());
  const at::Tensor device_noise = noise.to(expert.device());

  for (int round = 0; round < rounds; ++round) {
    for (size_t k = 0; k < rotation.size(); ++k) {
      const size_t index = (k + static_cast<size_t>(round)) % rotation.size();
      const std::string& method = rotation[index];
      double chunk_ms = 0;
      SamplerStats stats;
      if (method == kRawExpert) {
        c10::InferenceMode inference_mode;
        const auto start = Clock::now();
        for (int i = 0; i < options.num_steps; ++i) {
          at::Tensor t = torch::full({options.batch}, 1.0 - static_cast<double>(i) / options.num_steps, float_options);
          Result<at::Tensor> v = expert.Velocity(device_noise, t, prefix);
          if (!v.ok()) return v.status();
        }
        if (expert.device().is_cuda()) torch::cuda::synchronize();
        chunk_ms = MsSince(start);
        stats.expert_us = static_cast<int64_t>(chunk_ms * 1000);
      } else {
        const auto start = Clock::now();
        SEAM_ASSIGN_OR_RETURN(auto guidance, MakeGuidance(method, options, geometry, tails, tail_rows));
        Result<at::Tensor> chunk = sampler.Sample(prefix, noise, Pointers(guidance), options.num_steps, &stats);
        if (!chunk.ok()) return chunk.status();
        chunk_ms = MsSince(start);
      }
      if (round >= options.warmup) {
        samples[index].chunk_ms.push_back(chunk_ms);
        samples[index].guidance_us_per_step.push_back(static_cast<double>(stats.guidance_us) / options.num_steps);
        samples[index].expert_ms.push_back(static_cast<double>(stats.expert_us) / 1000.0);
        if (method != kRawExpert && stats.expert_us > 0) {
          const double loop = static_cast<double>(stats.loop_us);
          const double guidance_us = static_cast<double>(stats.guidance_us);
          const double expert_us = static_cast<double>(stats.expert_us);
          samples[index].guidance_cost_ratio.push_back(loop / std::max(1.0, loop - guidance_us));
          samples[index].host_overhead_pct.push_back(100.0 * (loop - expert_us - guidance_us) / expert_us);
        }
      }
    }
    if (progress) {
      char note[96];
      std::snprintf(note, sizeof(note), "%s", round < options.warmup ? "warm-up" : "measuring");
      progress(round + 1, rounds, note);
    }
  }

  // Paired statistics: each round measures every method back to back, so the ratio and
  // difference within a round cancel the machine's slow drift; medians drop outliers.
  const std::vector<double>& baseline_rounds = samples[0].chunk_ms;
  auto paired = [&](const std::vector<double>& per_round, bool ratio) {
    std::vector<double> values;
    for (size_t r = 0; r < per_round.size(); ++r) {
      values.push_back(ratio ? per_round[r] / baseline_rounds[r] : per_round[r] - baseline_rounds[r]);
    }
    return Median(values);
  };
  DenoiseBenchmarkReport report;
  report.options = options;
  for (size_t i = 0; i < methods.size(); ++i) {
    MethodTiming t;
    t.name = methods[i];
    t.chunk_ms = samples[i].chunk_ms;
    t.ms_per_chunk = Median(samples[i].chunk_ms);
    t.ms_per_step = t.ms_per_chunk / options.num_steps;
    t.extra_ms_per_step = i == 0 ? 0.0 : paired(samples[i].chunk_ms, false) / options.num_steps;
    t.d_cost = i == 0 ? 1.0 : paired(samples[i].chunk_ms, true);
    t.guidance_us_per_step = Median(samples[i].guidance_us_per_step);
    t.expert_ms_per_chunk = Median(samples[i].expert_ms);
    t.d_cost_in_loop = Median(samples[i].guidance_cost_ratio);
    t.host_overhead_pct = Median(samples[i].host_overhead_pct);
    report.methods.push_back(std::move(t));
  }
  report.raw_expert_ms_per_chunk = Median(samples.back().chunk_ms);
  std::vector<double> overhead;
  for (size_t r = 0; r < baseline_rounds.size(); ++r) {
    overhead.push_back(100.0 * (baseline_rounds[r] / samples.back().chunk_ms[r] - 1.0));
  }
  report.host_loop_overhead_pct = Median(overhead);
  return report;
}

}  // namespace seam
