#include "server/service/torch_policy_engine.h"

#include <chrono>
#include <random>

#include <c10/core/InferenceMode.h>
#include <torch/torch.h>

#include "server/guidance/bid_selection.h"
#include "server/guidance/rtc_guidance.h"
#include "server/guidance/vls_guidance.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/preprocess/tokenizer.h"
#include "server/runtime/row_noise.h"
#include "server/runtime/torch_error.h"

namespace seam {
namespace {

using Clock = std::chrono::steady_clock;

int64_t MicrosSince(Clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start).count();
}

uint64_t DrawSeed() {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return rng();
}

Result<std::shared_ptr<const Tokenizer>> MakeTokenizer(const ModelBundle& bundle) {
  const BundleManifest& m = bundle.manifest();
  if (m.tokenizer_type == "sentencepiece") {
    // See server/preprocess/CMakeLists.txt: Debian's libsentencepiece cannot share a
    // process with gRPC's protobuf, so the server refuses such bundles clearly for now.
    return UnimplementedError("bundle '" + bundle.directory() +
                              "' uses a SentencePiece tokenizer, which this server build cannot load yet "
                              "(Debian's libsentencepiece bundles a conflicting protobuf)");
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
      SEAM_ASSIGN_OR_RETURN(auto vls, VlsGuidance::Create(options, geometry, prior->normalized, prior->rows));
      outcome.lambda = vls->lambda();
      outcome.window = vls->effective_window();
      outcome.dims = vls->dims();
      outcome.schedule = "linear";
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
      outcome.skipped_reason = "forward contrast skipped: no weak model is configured, so BID is best-of-n by "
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
    at::Tensor x, t;
    SEAM_RETURN_IF_ERROR(GuardTorch("gradient warm-up", [&] {
      const auto on = torch::TensorOptions().dtype(torch::kFloat32).device(bundle.device());
      x = torch::zeros({1, m.horizon, m.action_dim}, on);
      t = torch::full({1}, 0.5, on);
    }));
    SEAM_ASSIGN_OR_RETURN(VelocityPullback recorded, bundle.expert().VelocityWithPullback(x, t, cache));
    at::Tensor cotangent;
    SEAM_RETURN_IF_ERROR(GuardTorch("gradient warm-up", [&] { cotangent = torch::ones_like(recorded.velocity); }));
    SEAM_RETURN_IF_ERROR(recorded.pullback(cotangent).status());
  }
  return Status::Ok();
}

}  // namespace

Result<std::unique_ptr<TorchPolicyEngine>> TorchPolicyEngine::Create(std::unique_ptr<ModelBundle> bundle) {
  if (bundle->prefix_encoder() == nullptr) {
    return FailedPreconditionError("bundle '" + bundle->directory() + "' has no prefix.pt; the server needs the whole model");
  }
  SEAM_ASSIGN_OR_RETURN(std::shared_ptr<const Tokenizer> tokenizer, MakeTokenizer(*bundle));
  SEAM_ASSIGN_OR_RETURN(auto preprocessor, ObservationPreprocessor::Create(
                                               PreprocessorConfig::FromManifest(bundle->manifest()), std::move(tokenizer)));
  const BundleManifest& m = bundle->manifest();
  SEAM_ASSIGN_OR_RETURN(QuantileNormalizer actions, QuantileNormalizer::Create(m.action_stats.q01, m.action_stats.q99));
  if (Status warm = WarmUpGradientPath(*bundle); !warm.ok()) {
    return warm.WithContext("bundle '" + bundle->directory() + "': RTC needs a differentiable expert.pt");
  }
  return std::unique_ptr<TorchPolicyEngine>(
      new TorchPolicyEngine(std::move(bundle), std::move(preprocessor), std::move(actions)));
}

Result<EngineResult> TorchPolicyEngine::Run(const InferenceRequest& request, const std::optional<TailPrior>& prior,
                                            const std::function<Status()>& keep_going) {
  const BundleManifest& m = bundle_->manifest();
  EngineResult result;
  result.num_steps = request.num_steps;

  auto start = Clock::now();
  SEAM_ASSIGN_OR_RETURN(PreprocessedObservation obs, preprocessor_->Preprocess(request.observation));
  result.timings.preprocess_us = MicrosSince(start);
  SEAM_RETURN_IF_ERROR(keep_going());

  // Guidance first: its parameters were validated, and building it costs microseconds.
  SEAM_ASSIGN_OR_RETURN(MethodPlan plan, PlanMethod(request, prior, m.geometry(), result.guidance));

  // Errors inside the LibTorch section are kept in `inner`; GuardTorch catches the rest.
  at::Tensor chunk;
  Status inner;
  Status guarded = GuardTorch("prefix and denoising", [&] {
    c10::InferenceMode inference_mode;
    const auto on = torch::TensorOptions().device(bundle_->device());
    const int64_t cameras = static_cast<int64_t>(m.cameras.size());
    const int64_t size = m.image_size;
    // from_blob views the preprocessed vectors without copying; the prefix pass only reads.
    ObservationBatch batch{
        torch::from_blob(obs.images.data(), {1, cameras, 3, size, size}, torch::kFloat32).to(on.dtype(torch::kFloat32)),
        torch::from_blob(obs.image_mask.data(), {1, cameras}, torch::kUInt8).to(on.dtype(torch::kBool)),
        torch::from_blob(obs.tokens.data(), {1, m.max_tokens}, torch::kInt64).to(on.dtype(torch::kInt64)),
        torch::from_blob(obs.token_mask.data(), {1, m.max_tokens}, torch::kUInt8).to(on.dtype(torch::kBool)),
    };
    start = Clock::now();
    Result<PrefixCache> cache = bundle_->prefix_encoder()->Encode(batch);
    result.timings.prefix_us = MicrosSince(start);
    if (!cache.ok()) {
      inner = cache.status();
      return;
    }
    inner = keep_going();
    if (!inner.ok()) return;
    at::Tensor noise;
    if (!request.initial_noise.empty()) {
      noise = torch::from_blob(const_cast<float*>(request.initial_noise.data()), {1, m.horizon, m.action_dim},
                               torch::kFloat32);
    } else {
      result.seed = request.seed ? *request.seed : DrawSeed();
      noise = RowNoise(result.seed, m.horizon, m.action_dim).unsqueeze(0);
    }
    SamplerStats stats;
    if (!plan.bid) {
      Result<at::Tensor> sampled = sampler_.Sample(*cache, noise, {plan.guidance.get()}, request.num_steps, &stats);
      result.timings.denoise_us = stats.loop_us;
      result.timings.guidance_us = stats.guidance_us;
      if (!sampled.ok()) {
        inner = sampled.status();
        return;
      }
      chunk = (*sampled)[0].slice(1, 0, m.real_action_dim).contiguous();
      return;
    }
    // BID: candidate 0 is the request's own noise; the others come from derived seeds.
    const int n = plan.bid->num_candidates();
    if (!request.initial_noise.empty()) result.seed = request.seed ? *request.seed : DrawSeed();
    at::Tensor candidates_noise = torch::empty({n, m.horizon, m.action_dim}, torch::kFloat32);
    candidates_noise[0].copy_(noise[0]);
    for (int j = 1; j < n; ++j) {
      candidates_noise[j].copy_(RowNoise(BidSelector::CandidateSeed(result.seed, j), m.horizon, m.action_dim));
    }
    const PrefixCache expanded{cache->keys.expand({cache->keys.size(0), n, cache->keys.size(2), cache->keys.size(3)}),
                               cache->values.expand({cache->values.size(0), n, cache->values.size(2),
                                                     cache->values.size(3)}),
                               cache->mask.expand({n, cache->mask.size(1)})};
    Result<at::Tensor> sampled = sampler_.Sample(expanded, candidates_noise,
                                                 std::vector<const Guidance*>(static_cast<size_t>(n), nullptr),
                                                 request.num_steps, &stats);
    if (!sampled.ok()) {
      result.timings.denoise_us = stats.loop_us;
      inner = sampled.status();
      return;
    }
    const auto scoring_start = Clock::now();
    const at::Tensor all = sampled->contiguous();
    const BidChoice choice = plan.bid->Choose(all.data_ptr<float>(), n, m.action_dim);
    chunk = all[choice.index].slice(1, 0, m.real_action_dim).contiguous();
    const int64_t scoring_us = MicrosSince(scoring_start);
    result.guidance.chosen_candidate = choice.index;
    result.timings.denoise_us = stats.loop_us + scoring_us;
    result.timings.guidance_us = scoring_us;
  });
  SEAM_RETURN_IF_ERROR(guarded);
  SEAM_RETURN_IF_ERROR(inner);
  SEAM_RETURN_IF_ERROR(keep_going());

  const float* data = chunk.data_ptr<float>();
  result.normalized.assign(data, data + chunk.numel());
  result.actions = result.normalized;
  // The normalizer maps one action vector (extra entries pass through), so the [H, dims]
  // chunk goes row by row; the whole buffer at once would unnormalize row 0 only.
  const size_t dims = static_cast<size_t>(m.real_action_dim);
  for (size_t row = 0; row + dims <= result.actions.size(); row += dims) {
    SEAM_RETURN_IF_ERROR(action_normalizer_.Unnormalize(result.actions.data() + row, dims, "actions"));
  }
  return result;
}

}  // namespace seam
