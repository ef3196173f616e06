#include "server/engine/torch_policy_engine.h"

#include <algorithm>
#include <chrono>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <utility>

#include <c10/core/InferenceMode.h>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include "common/micros.h"
#include "server/guidance/bid_selection.h"
#include "server/guidance/rtc_guidance.h"
#include "server/guidance/vls_guidance.h"
#include "server/preprocess/isolated_sentencepiece_tokenizer.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/preprocess/tokenizer.h"
#include "server/runtime/row_noise.h"
#include "server/runtime/torch_error.h"

namespace seam {
namespace {

using Clock = SteadyClock;

uint64_t DrawSeed() {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return rng();
}

Result<std::shared_ptr<const Tokenizer>> MakeTokenizer(const ModelBundle& bundle) {
  const BundleManifest& m = bundle.manifest();
  if (m.tokenizer_type == "sentencepiece") {
    SEAM_ASSIGN_OR_RETURN(std::unique_ptr<IsolatedSentencePieceTokenizer> tokenizer,
                          IsolatedSentencePieceTokenizer::Load(bundle.directory() + "/" + m.tokenizer_path));
    spdlog::info("tokenizer: SentencePiece {} ({} pieces, BOS {}), plugin {}", m.tokenizer_path,
                 tokenizer->vocab_size(), tokenizer->bos_id(), IsolatedSentencePieceTokenizer::PluginPath());
    return std::shared_ptr<const Tokenizer>(std::move(tokenizer));
  }
  return std::shared_ptr<const Tokenizer>(std::make_shared<ByteTokenizer>());
}

// The request's method, built against the prior: a guidance for the loop (SEAM, RTC), a
// selector (BID), or neither (the baseline, or a method skipped for want of a prior).
struct MethodPlan {
  std::unique_ptr<Guidance> guidance;
  std::unique_ptr<BidSelector> bid;
};

Result<MethodPlan> PlanMethod(const InferenceRequest& request, const std::optional<TailPrior>& prior,
                              const ChunkGeometry& geometry, GuidanceOutcome& outcome) {
  const GuidanceRequest& g = request.guidance;
  outcome.requested = g.method;
  MethodPlan plan;
  // Without a prior the outcome's reason stays empty: the service knows why there is none
  // (no tail, a fresh session, ...).
  if (g.method == GuidanceKind::kNone || !prior) return plan;
  if (request.inference_delay > prior->rows) {
    return InvalidArgumentError("inference_delay " + std::to_string(request.inference_delay) +
                                " exceeds the previous tail's " + std::to_string(prior->rows) +
                                " rows; it must be in [0, tail rows]");
  }
  switch (g.method) {
    case GuidanceKind::kNone: break;
    case GuidanceKind::kSeam: {
      if (g.lambda == 0.0) {
        outcome.skipped_reason = "lambda is 0";
        break;
      }
      VlsOptions options{g.lambda, g.window, g.dims, request.inference_delay};
      options.window_start = g.window_start;
      options.profile = g.row_profile;
      options.taper = g.taper;
      options.schedule = g.seam_schedule;
      options.late_steps = g.late_steps;
      options.gate = g.gate;
      SEAM_ASSIGN_OR_RETURN(auto vls, VlsGuidance::Create(options, geometry, prior->normalized, prior->rows));
      outcome.lambda = vls->lambda();
      outcome.window = vls->effective_window();
      outcome.dims = vls->dims();
      outcome.schedule = std::string(VlsTimeScheduleName(options.schedule));
      outcome.row_profile = std::string(VlsRowProfileName(options.profile));
      outcome.taper = options.profile == VlsRowProfile::kFlat ? 0.0 : options.taper;
      outcome.window_start = options.window_start;
      outcome.gate = options.gate;
      outcome.late_steps = options.schedule == VlsTimeSchedule::kLate ? options.late_steps : 0;
      plan.guidance = std::move(vls);
      break;
    }
    case GuidanceKind::kRtc:
    case GuidanceKind::kRtcNoJacobian: {
      RtcOptions options;
      options.beta = g.beta;
      options.schedule = g.schedule;
      options.inference_delay = request.inference_delay;
      options.use_jacobian = g.method == GuidanceKind::kRtc;
      options.dims = g.dims;
      SEAM_ASSIGN_OR_RETURN(auto rtc, RtcGuidance::Create(options, geometry, prior->normalized, prior->rows));
      outcome.beta = rtc->beta();
      outcome.dims = rtc->dims();
      plan.guidance = std::move(rtc);
      break;
    }
    case GuidanceKind::kBid: {
      BidOptions options;
      options.num_candidates = g.num_candidates;
      options.schedule = g.schedule;
      options.inference_delay = request.inference_delay;
      options.dims = g.dims;
      SEAM_ASSIGN_OR_RETURN(plan.bid, BidSelector::Create(options, geometry, prior->normalized, prior->rows));
      outcome.dims = plan.bid->dims();
      outcome.num_candidates = plan.bid->num_candidates();
      outcome.skipped_reason =
          "forward contrast skipped: no weak model is configured, so BID is best-of-n by "
          "backward coherence alone";
      break;
    }
  }
  if (plan.guidance || plan.bid) {
    outcome.applied = g.method;
    outcome.inference_delay = request.inference_delay;
    if (g.method != GuidanceKind::kSeam) outcome.schedule = std::string(PrefixScheduleName(g.schedule));
  }
  return plan;
}

// TorchScript's profiling executor specialises the expert's graph anew the first times
// its input requires grad; doing that now keeps it off the first RTC request (about one
// extra backward pass on pi05-small), and a bundle that cannot be differentiated fails at
// startup instead of on a robot's request.
Status WarmUpGradientPath(const ModelBundle& bundle) {
  constexpr int kPasses = 2;
  const BundleManifest& m = bundle.manifest();
  const PrefixCache cache = bundle.SyntheticPrefixCache(1, 0);  // made outside inference mode
  for (int pass = 0; pass < kPasses; ++pass) {
    // x and t of one batch-1 step, on the bundle's device.
    SEAM_ASSIGN_OR_RETURN(
        auto inputs, GuardTorch("gradient warm-up", [&]() -> Result<std::pair<at::Tensor, at::Tensor>> {
          const auto on = torch::TensorOptions().dtype(torch::kFloat32).device(bundle.device());
          return std::make_pair(torch::zeros({1, m.horizon, m.action_dim}, on), torch::full({1}, 0.5, on));
        }));
    SEAM_ASSIGN_OR_RETURN(VelocityPullback recorded,
                          bundle.expert().VelocityWithPullback(inputs.first, inputs.second, cache));
    SEAM_ASSIGN_OR_RETURN(at::Tensor cotangent, GuardTorch("gradient warm-up", [&]() -> Result<at::Tensor> {
                            return torch::ones_like(recorded.velocity);
                          }));
    SEAM_RETURN_IF_ERROR(recorded.pullback(cotangent).status());
  }
  return Status::Ok();
}

}  // namespace

Result<std::unique_ptr<TorchPolicyEngine>> TorchPolicyEngine::Create(std::unique_ptr<ModelBundle> bundle,
                                                                     EngineOptions options) {
  if (options.max_prefix_rows < 0) {
    return InvalidArgumentError("--max-prefix-batch must be >= 0 (0 = automatic), got " +
                                std::to_string(options.max_prefix_rows));
  }
  if (bundle->prefix_encoder() == nullptr) {
    return FailedPreconditionError("bundle '" + bundle->directory() +
                                   "' has no prefix.pt; the server needs the whole model");
  }
  SEAM_ASSIGN_OR_RETURN(std::shared_ptr<const Tokenizer> tokenizer, MakeTokenizer(*bundle));
  SEAM_ASSIGN_OR_RETURN(
      auto preprocessor,
      ObservationPreprocessor::Create(PreprocessorConfig::FromManifest(bundle->manifest()), std::move(tokenizer)));
  const BundleManifest& m = bundle->manifest();
  SEAM_ASSIGN_OR_RETURN(QuantileNormalizer actions,
                        QuantileNormalizer::Create(m.action_stats.q01, m.action_stats.q99, m.action_stats.lerobot_eps));
  if (Status warm = WarmUpGradientPath(*bundle); !warm.ok()) {
    return warm.WithContext("bundle '" + bundle->directory() + "': RTC needs a differentiable expert.pt");
  }
  int max_prefix_rows = options.max_prefix_rows;
  if (max_prefix_rows == 0) max_prefix_rows = bundle->device().is_cuda() ? std::numeric_limits<int>::max() : 1;
  const bool cuda = bundle->device().is_cuda();
  const bool device_loop = options.device_loop == EngineOptions::DeviceLoop::kOn ||
                           (options.device_loop == EngineOptions::DeviceLoop::kAuto && cuda);
  spdlog::info("denoising loop: {}{}", device_loop ? "on the device (VLS as tensor ops)" : "EulerSampler",
               device_loop && cuda
                   ? (options.cuda_graphs && DeviceLoopSampler::CudaGraphsCompiledIn() ? ", CUDA graphs per batch shape"
                                                                                       : ", no CUDA graphs")
                   : "");
  return std::unique_ptr<TorchPolicyEngine>(new TorchPolicyEngine(std::move(bundle), std::move(preprocessor),
                                                                  std::move(actions), max_prefix_rows, device_loop,
                                                                  options.cuda_graphs));
}

namespace {

// One request's state through a batch.
struct RowWork {
  size_t index = 0;  // into the batch's rows and results
  PreprocessedObservation obs;
  MethodPlan plan;
  EngineResult result;
  at::Tensor noise;                                     // [H, D], CPU
  int64_t cache_row = 0;                                // this row's index in the batch's prefix cache
  at::Tensor chunk;                                     // [H, real_action_dim], CPU, contiguous, normalized units
  Status status;                                        // non-OK: the row failed and is not worked on further
  const std::function<Status()>* keep_going = nullptr;  // the EngineRow's
};

// A loop over `group` goes on while any of its rows is still wanted; once none is (every
// deadline passed, every caller gone) it stops, with the first row's reason.
std::function<Status()> AnyRowWanted(const std::vector<RowWork*>& group) {
  return [&group]() -> Status {
    Status first;
    for (RowWork* w : group) {
      Status wanted = (*w->keep_going)();
      if (wanted.ok()) return wanted;
      if (first.ok()) first = std::move(wanted);
    }
    return first;
  };
}

// The rows' observations as one batch on `device`. A single row is viewed without
// copying (from_blob); several are gathered into one tensor per input, once.
ObservationBatch StackObservations(const std::vector<RowWork*>& rows, const BundleManifest& m, c10::Device device) {
  const int64_t cameras = static_cast<int64_t>(m.cameras.size());
  const int64_t size = m.image_size;
  std::vector<at::Tensor> images, image_masks, tokens, token_masks;
  for (RowWork* w : rows) {
    PreprocessedObservation& o = w->obs;
    images.push_back(torch::from_blob(o.images.data(), {1, cameras, 3, size, size}, torch::kFloat32));
    image_masks.push_back(torch::from_blob(o.image_mask.data(), {1, cameras}, torch::kUInt8));
    tokens.push_back(torch::from_blob(o.tokens.data(), {1, m.max_tokens}, torch::kInt64));
    token_masks.push_back(torch::from_blob(o.token_mask.data(), {1, m.max_tokens}, torch::kUInt8));
  }
  auto join = [](std::vector<at::Tensor>& parts) { return parts.size() == 1 ? parts[0] : torch::cat(parts, 0); };
  // On CUDA the host tensors go through pinned memory (ToDeviceStaged); on CPU nothing moves.
  return ObservationBatch{
      ToDeviceStaged(join(images), device), ToDeviceStaged(join(image_masks), device).to(torch::kBool),
      ToDeviceStaged(join(tokens), device), ToDeviceStaged(join(token_masks), device).to(torch::kBool)};
}

// The rows' prefix caches in passes of at most `max_rows` rows, joined along the batch
// dimension (a single pass is returned as is). Runs inside the caller's inference mode.
Result<PrefixCache> EncodeInPasses(const PrefixEncoder& encoder, const std::vector<RowWork*>& rows,
                                   const BundleManifest& m, c10::Device device, int max_rows) {
  const size_t step = static_cast<size_t>(std::max(max_rows, 1));
  std::vector<at::Tensor> keys, values, masks;
  for (size_t first = 0; first < rows.size(); first += step) {
    const std::vector<RowWork*> pass(rows.begin() + static_cast<ptrdiff_t>(first),
                                     rows.begin() + static_cast<ptrdiff_t>(std::min(rows.size(), first + step)));
    SEAM_ASSIGN_OR_RETURN(PrefixCache cache, encoder.Encode(StackObservations(pass, m, device)));
    if (pass.size() == rows.size()) return cache;
    keys.push_back(cache.keys);
    values.push_back(cache.values);
    masks.push_back(cache.mask);
  }
  return PrefixCache{torch::cat(keys, 1), torch::cat(values, 1), torch::cat(masks, 0)};
}

// The cache rows `rows` (in that order) of a batch's prefix cache; the cache itself when
// they are all of its rows in order, so an unmixed batch copies nothing.
PrefixCache SelectCacheRows(const PrefixCache& cache, const std::vector<int64_t>& rows) {
  bool identity = static_cast<int64_t>(rows.size()) == cache.batch();
  for (size_t i = 0; identity && i < rows.size(); ++i) identity = rows[i] == static_cast<int64_t>(i);
  if (identity) return cache;
  const at::Tensor index = torch::tensor(rows, torch::kInt64).to(cache.mask.device());
  return PrefixCache{cache.keys.index_select(1, index), cache.values.index_select(1, index),
                     cache.mask.index_select(0, index)};
}

// Runs the rows that need the plain loop (baseline, SEAM, RTC), grouped by N: rows with
// the same num_steps share one loop.
void SampleLoopRows(const EulerSampler& sampler, const DeviceLoopSampler* device_sampler, const BundleManifest& m,
                    const PrefixCache& cache, const std::vector<RowWork*>& rows) {
  std::map<int, std::vector<RowWork*>> by_steps;
  for (RowWork* w : rows) by_steps[w->result.num_steps].push_back(w);
  for (auto& [steps, group] : by_steps) {
    std::vector<int64_t> cache_rows;
    std::vector<at::Tensor> noise;
    std::vector<const Guidance*> guidance;
    for (RowWork* w : group) {
      cache_rows.push_back(w->cache_row);
      noise.push_back(w->noise);
      guidance.push_back(w->plan.guidance.get());
    }
    SamplerStats stats;
    const PrefixCache rows_cache = SelectCacheRows(cache, cache_rows);
    Result<at::Tensor> sampled =
        device_sampler != nullptr && DeviceLoopSampler::Eligible(guidance)
            ? device_sampler->Sample(rows_cache, torch::stack(noise), guidance, steps, &stats, AnyRowWanted(group))
            : sampler.Sample(rows_cache, torch::stack(noise), guidance, steps, &stats, AnyRowWanted(group));
    for (size_t j = 0; j < group.size(); ++j) {
      RowWork& w = *group[j];
      w.result.timings.denoise_us = stats.loop_us;
      w.result.timings.guidance_us = stats.guidance_us;
      if (!sampled.ok()) {
        w.status = sampled.status();
        continue;
      }
      w.chunk = (*sampled)[static_cast<int64_t>(j)].slice(1, 0, m.real_action_dim).contiguous();
    }
  }
}

// BID: the row's n candidates as one batch over its cache row expanded to n rows (a
// stride-0 view of a narrowed view: no copy). Candidate 0 is the row's own noise; the
// others come from seeds derived from the row's seed. Scoring counts as guidance time.
void SampleBidRow(const EulerSampler& sampler, const BundleManifest& m, const PrefixCache& cache, RowWork& w) {
  const int n = w.plan.bid->num_candidates();
  at::Tensor candidates_noise = torch::empty({n, m.horizon, m.action_dim}, torch::kFloat32);
  candidates_noise[0].copy_(w.noise);
  for (int j = 1; j < n; ++j) {
    candidates_noise[j].copy_(RowNoise(BidSelector::CandidateSeed(w.result.seed, j), m.horizon, m.action_dim));
  }
  const at::Tensor keys = cache.keys.narrow(1, w.cache_row, 1);
  const at::Tensor values = cache.values.narrow(1, w.cache_row, 1);
  const at::Tensor mask = cache.mask.narrow(0, w.cache_row, 1);
  const PrefixCache expanded{keys.expand({keys.size(0), n, keys.size(2), keys.size(3)}),
                             values.expand({values.size(0), n, values.size(2), values.size(3)}),
                             mask.expand({n, mask.size(1)})};
  SamplerStats stats;
  Result<at::Tensor> sampled =
      sampler.Sample(expanded, candidates_noise, std::vector<const Guidance*>(static_cast<size_t>(n), nullptr),
                     w.result.num_steps, &stats);
  if (!sampled.ok()) {
    w.result.timings.denoise_us = stats.loop_us;
    w.status = sampled.status();
    return;
  }
  const auto scoring_start = Clock::now();
  const at::Tensor all = sampled->contiguous();
  const BidChoice choice = w.plan.bid->Choose(all.data_ptr<float>(), n, m.action_dim);
  w.chunk = all[choice.index].slice(1, 0, m.real_action_dim).contiguous();
  const int64_t scoring_us = MicrosSince(scoring_start);
  w.result.guidance.chosen_candidate = choice.index;
  w.result.timings.denoise_us = stats.loop_us + scoring_us;
  w.result.timings.guidance_us = scoring_us;
}

}  // namespace

std::vector<Result<EngineResult>> TorchPolicyEngine::RunBatch(const std::vector<EngineRow>& rows) {
  const BundleManifest& m = bundle_->manifest();
  std::vector<Result<EngineResult>> results;
  results.reserve(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) results.emplace_back(InternalError("row was not run"));

  std::vector<RowWork> work;
  work.reserve(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    const EngineRow& row = rows[i];
    RowWork w;
    w.index = i;
    w.keep_going = &row.keep_going;
    w.result.num_steps = row.request->num_steps;
    const auto start = Clock::now();
    Result<PreprocessedObservation> obs = preprocessor_->Preprocess(row.request->observation);
    w.result.timings.preprocess_us = MicrosSince(start);
    if (!obs.ok()) {
      results[i] = obs.status();
      continue;
    }
    w.obs = std::move(obs).value();
    if (Status wanted = row.keep_going(); !wanted.ok()) {
      results[i] = wanted;
      continue;
    }
    // Guidance first: its parameters were validated, and building it costs microseconds.
    Result<MethodPlan> plan = PlanMethod(*row.request, *row.prior, m.geometry(), w.result.guidance);
    if (!plan.ok()) {
      results[i] = plan.status();
      continue;
    }
    w.plan = std::move(plan).value();
    work.push_back(std::move(w));
  }
  if (work.empty()) return results;

  std::vector<RowWork*> live;
  for (RowWork& w : work) {
    w.result.timings.batch_size = static_cast<int>(work.size());
    w.cache_row = static_cast<int64_t>(live.size());
    live.push_back(&w);
  }
  Status guarded = GuardTorch("prefix and denoising", [&] {
    c10::InferenceMode inference_mode;
    const auto start = Clock::now();
    Result<PrefixCache> cache =
        EncodeInPasses(*bundle_->prefix_encoder(), live, m, bundle_->device(), max_prefix_rows_);
    const int64_t prefix_us = MicrosSince(start);
    std::vector<RowWork*> loop_rows, bid_rows;
    for (RowWork* w : live) {
      w->result.timings.prefix_us = prefix_us;
      w->status = cache.ok() ? rows[w->index].keep_going() : cache.status();
      if (!w->status.ok()) continue;
      const InferenceRequest& request = *rows[w->index].request;
      if (!request.initial_noise.empty()) {
        w->noise = torch::from_blob(const_cast<float*>(request.initial_noise.data()), {m.horizon, m.action_dim},
                                    torch::kFloat32);
        // BID derives its other candidates' seeds from one, so it draws one regardless.
        if (w->plan.bid) w->result.seed = request.seed ? *request.seed : DrawSeed();
      } else {
        w->result.seed = request.seed ? *request.seed : DrawSeed();
        w->noise = RowNoise(w->result.seed, m.horizon, m.action_dim);
      }
      (w->plan.bid ? bid_rows : loop_rows).push_back(w);
    }
    if (!loop_rows.empty()) SampleLoopRows(sampler_, device_sampler_.get(), m, *cache, loop_rows);
    for (RowWork* w : bid_rows) SampleBidRow(sampler_, m, *cache, *w);
  });

  const size_t dims = static_cast<size_t>(m.real_action_dim);
  for (RowWork& w : work) {
    if (w.status.ok()) w.status = guarded;
    if (w.status.ok()) w.status = rows[w.index].keep_going();
    if (!w.status.ok()) {
      results[w.index] = w.status;
      continue;
    }
    const float* data = w.chunk.data_ptr<float>();
    w.result.normalized.assign(data, data + w.chunk.numel());
    w.result.actions = w.result.normalized;
    // The normalizer maps one action vector (extra entries pass through), so the [H, dims]
    // chunk goes row by row; the whole buffer at once would unnormalize row 0 only.
    Status unnormalized;
    for (size_t row = 0; unnormalized.ok() && row + dims <= w.result.actions.size(); row += dims) {
      unnormalized = action_normalizer_.Unnormalize(w.result.actions.data() + row, dims, "actions");
    }
    results[w.index] =
        unnormalized.ok() ? Result<EngineResult>(std::move(w.result)) : Result<EngineResult>(unnormalized);
  }
  return results;
}

Status TorchPolicyEngine::WarmUp(const std::vector<int>& batch_sizes) {
  constexpr int passes = 2;
  const BundleManifest& m = bundle_->manifest();
  const size_t pixels = static_cast<size_t>(m.image_size) * static_cast<size_t>(m.image_size) * 3;
  const std::vector<uint8_t> gray(pixels, 128);
  InferenceRequest request;
  for (const std::string& camera : m.cameras) {
    RawImage image;
    image.camera = camera;
    image.pixels = gray.data();
    image.pixels_size = gray.size();
    image.height = image.width = m.image_size;
    image.channels = 3;
    request.observation.images.push_back(image);
  }
  request.observation.state.assign(static_cast<size_t>(m.state_dim), 0.0);
  request.observation.prompt = "warm up";
  request.guidance.method = GuidanceKind::kSeam;
  request.guidance.window = std::min(request.guidance.window, m.horizon);  // LIBERO: H = 10
  request.num_steps = m.default_num_steps;
  request.seed = 0;
  request.request_id = "warm-up";
  // K = H (LeRobot's default n_action_steps = chunk_size) leaves no tail to join: the
  // warm-up then runs without a prior, as a session does after a fully executed chunk.
  std::optional<TailPrior> prior;
  if (m.horizon > m.default_execute_steps) {
    TailPrior tail;
    tail.rows = m.horizon - m.default_execute_steps;
    tail.normalized.assign(static_cast<size_t>(tail.rows) * static_cast<size_t>(m.real_action_dim), 0.0f);
    prior = std::move(tail);
  }
  for (int batch : batch_sizes) {
    for (int pass = 0; pass < passes; ++pass) {
      std::vector<EngineRow> rows(static_cast<size_t>(std::max(batch, 1)),
                                  EngineRow{&request, &prior, [] { return Status::Ok(); }});
      const auto start = Clock::now();
      for (Result<EngineResult>& r : RunBatch(rows)) {
        if (!r.ok()) return r.status().WithContext("warm-up at batch " + std::to_string(batch));
      }
      spdlog::debug("warm-up: batch {} pass {} took {:.0f} ms", batch, pass + 1, MicrosSince(start) / 1000.0);
    }
  }
  return Status::Ok();
}

}  // namespace seam
