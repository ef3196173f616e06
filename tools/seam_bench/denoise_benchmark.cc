#include "tools/seam_bench/denoise_benchmark.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

#include <c10/core/InferenceMode.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include "common/median.h"
#include "server/guidance/bid_selection.h"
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
  if (method == RtcGuidance::kName || method == RtcGuidance::kNoJacobianName) {
    RtcOptions rtc = options.rtc;
    rtc.use_jacobian = method == RtcGuidance::kName;
    for (size_t b = 0; b < rows.size(); ++b) {
      SEAM_ASSIGN_OR_RETURN(rows[b], RtcGuidance::Create(rtc, geometry, tails[b], tail_rows));
    }
    return rows;
  }
  return InvalidArgumentError("unknown method '" + method + "'");
}

BidOptions BidOptionsFor(const DenoiseBenchmarkOptions& options) {
  BidOptions bid;
  bid.num_candidates = options.bid_candidates;
  bid.schedule = options.rtc.schedule;
  bid.inference_delay = options.rtc.inference_delay;
  bid.dims = options.rtc.dims;
  return bid;
}

// BID's inputs, made before timing: n candidates per query row (candidate j of row b at
// b·n + j, with the engine's seed derivation) and the prefix cache widened to match.
struct BidInputs {
  at::Tensor noise;    // [B·n, H, D]
  PrefixCache prefix;  // batch B·n
};

BidInputs MakeBidInputs(const PrefixCache& prefix, const std::vector<uint64_t>& seeds, int n,
                        const ChunkGeometry& geometry) {
  std::vector<uint64_t> candidate_seeds;
  std::vector<int64_t> source_rows;
  for (size_t b = 0; b < seeds.size(); ++b) {
    for (int j = 0; j < n; ++j) {
      candidate_seeds.push_back(BidSelector::CandidateSeed(seeds[b], j));
      source_rows.push_back(static_cast<int64_t>(b));
    }
  }
  BidInputs inputs;
  inputs.noise = BatchNoise(candidate_seeds, geometry.horizon, geometry.action_dim);
  c10::InferenceMode inference_mode;
  if (seeds.size() == 1) {
    // As the engine does: a stride-0 view, no copy of the cache.
    inputs.prefix =
        PrefixCache{prefix.keys.expand({prefix.keys.size(0), n, prefix.keys.size(2), prefix.keys.size(3)}),
                    prefix.values.expand({prefix.values.size(0), n, prefix.values.size(2), prefix.values.size(3)}),
                    prefix.mask.expand({n, prefix.mask.size(1)})};
  } else {
    const at::Tensor index = torch::tensor(source_rows, torch::kInt64).to(prefix.keys.device());
    inputs.prefix = PrefixCache{prefix.keys.index_select(1, index), prefix.values.index_select(1, index),
                                prefix.mask.index_select(0, index)};
  }
  return inputs;
}

// One BID query per row: sample every candidate as one batch, score, keep the best.
// `scoring` receives the time spent selecting.
Status RunBid(const EulerSampler& sampler, const BidInputs& inputs, const DenoiseBenchmarkOptions& options,
              const ChunkGeometry& geometry, const std::vector<std::vector<float>>& tails, int tail_rows,
              SamplerStats& stats, Clock::duration& scoring) {
  std::vector<std::unique_ptr<BidSelector>> selectors;
  for (const auto& tail : tails) {
    SEAM_ASSIGN_OR_RETURN(auto selector, BidSelector::Create(BidOptionsFor(options), geometry, tail, tail_rows));
    selectors.push_back(std::move(selector));
  }
  const int n = options.bid_candidates;
  const std::vector<const Guidance*> none(static_cast<size_t>(inputs.noise.size(0)), nullptr);
  SEAM_ASSIGN_OR_RETURN(at::Tensor chunks,
                        sampler.Sample(inputs.prefix, inputs.noise, none, options.num_steps, &stats));
  const auto start = Clock::now();
  const at::Tensor all = chunks.contiguous();
  const int64_t per_query = static_cast<int64_t>(n) * geometry.horizon * geometry.action_dim;
  float sink = 0;
  for (size_t b = 0; b < selectors.size(); ++b) {
    const float* first = all.data_ptr<float>() + static_cast<int64_t>(b) * per_query;
    const BidChoice choice = selectors[b]->Choose(first, n, geometry.action_dim);
    sink += first[static_cast<int64_t>(choice.index) * geometry.horizon * geometry.action_dim];
  }
  scoring = Clock::now() - start;
  if (!std::isfinite(sink)) return InternalError("bid: a chosen candidate is not finite");
  return Status::Ok();
}

std::vector<const Guidance*> Pointers(const std::vector<std::unique_ptr<Guidance>>& rows) {
  std::vector<const Guidance*> out;
  out.reserve(rows.size());
  for (const auto& r : rows) out.push_back(r.get());
  return out;
}

}  // namespace

const std::vector<std::string>& SupportedDenoiseMethods() {
  static const std::vector<std::string> methods = {
      "baseline", std::string(VlsGuidance::kName), std::string(RtcGuidance::kName),
      std::string(RtcGuidance::kNoJacobianName), std::string(BidSelector::kName)};
  return methods;
}

Result<DenoiseBenchmarkReport> RunDenoiseBenchmark(const ActionExpert& expert, const PrefixCache& prefix,
                                                   const ChunkGeometry& geometry,
                                                   const DenoiseBenchmarkOptions& options,
                                                   const ProgressCallback& progress) {
  if (options.batch < 1 || options.repeats < 1 || options.warmup < 0) {
    return InvalidArgumentError("batch and repeats must be >= 1 and warmup >= 0");
  }
  if (options.execute_steps < 1 || options.execute_steps >= geometry.horizon) {
    return InvalidArgumentError("execute_steps (K) must be in [1, horizon)");
  }
  if (options.bid_candidates < 1 || options.bid_candidates > BidSelector::kMaxCandidates) {
    return InvalidArgumentError("bid candidates must be in [1, 64]");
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
  Result<at::Tensor> previous =
      sampler.Sample(prefix, BatchNoise(previous_seeds, horizon, action_dim), no_guidance, options.num_steps);
  if (!previous.ok()) return previous.status();
  const int tail_rows = horizon - options.execute_steps;
  std::vector<std::vector<float>> tails;
  for (int b = 0; b < options.batch; ++b) {
    at::Tensor tail =
        (*previous)[b].slice(0, options.execute_steps, horizon).slice(1, 0, geometry.real_action_dim).contiguous();
    tails.emplace_back(tail.data_ptr<float>(), tail.data_ptr<float>() + tail.numel());
  }

  const bool with_bid = std::find(methods.begin(), methods.end(), BidSelector::kName) != methods.end();
  const BidInputs bid_inputs = with_bid ? MakeBidInputs(prefix, seeds, options.bid_candidates, geometry) : BidInputs{};

  std::vector<std::string> rotation = methods;
  rotation.push_back(kRawExpert);
  struct Samples {
    std::vector<double> chunk_ms, guidance_us_per_step, expert_ms;
    std::vector<double> guidance_cost_ratio;  // loop / (loop − guidance), per round
    std::vector<double> host_overhead_pct;    // (loop − expert − guidance) / expert, per round
    std::vector<double> vjp_us_per_step;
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
      } else if (method == BidSelector::kName) {
        const auto start = Clock::now();
        Clock::duration scoring{};
        SEAM_RETURN_IF_ERROR(RunBid(sampler, bid_inputs, options, geometry, tails, tail_rows, stats, scoring));
        chunk_ms = MsSince(start);
        // Scoring happens after the loop: count it as BID's guidance, on top of the loop.
        const int64_t scoring_us = std::chrono::duration_cast<std::chrono::microseconds>(scoring).count();
        stats.guidance_us += scoring_us;
        stats.loop_us += scoring_us;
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
        samples[index].vjp_us_per_step.push_back(static_cast<double>(stats.vjp_us) / options.num_steps);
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
    t.vjp_us_per_step = Median(samples[i].vjp_us_per_step);
    t.rows = methods[i] == BidSelector::kName ? options.batch * options.bid_candidates : options.batch;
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
