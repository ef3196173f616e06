#include "server/service/torch_policy_engine.h"

#include <chrono>
#include <random>

#include <c10/core/InferenceMode.h>
#include <torch/torch.h>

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
  GuidanceOutcome& outcome = result.guidance;
  outcome.requested = request.guidance.method;
  std::unique_ptr<VlsGuidance> vls;
  if (request.guidance.method == GuidanceKind::kSeam) {
    if (!prior) {
      // Left empty: the service knows why there is no prior (no tail, a fresh session, ...).
    } else if (request.guidance.lambda == 0.0) {
      outcome.skipped_reason = "lambda is 0";
    } else {
      VlsOptions options{request.guidance.lambda, request.guidance.window, request.guidance.dims};
      SEAM_ASSIGN_OR_RETURN(vls, VlsGuidance::Create(options, m.geometry(), prior->normalized, prior->rows));
      outcome.applied = GuidanceKind::kSeam;
      outcome.lambda = vls->lambda();
      outcome.window = vls->effective_window();
      outcome.dims = vls->dims();
    }
  }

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
    Result<at::Tensor> sampled = sampler_.Sample(*cache, noise, {vls.get()}, request.num_steps, &stats);
    result.timings.denoise_us = stats.loop_us;
    result.timings.guidance_us = stats.guidance_us;
    if (!sampled.ok()) {
      inner = sampled.status();
      return;
    }
    chunk = (*sampled)[0].slice(1, 0, m.real_action_dim).contiguous();
  });
  SEAM_RETURN_IF_ERROR(guarded);
  SEAM_RETURN_IF_ERROR(inner);
  SEAM_RETURN_IF_ERROR(keep_going());

  const float* data = chunk.data_ptr<float>();
  result.normalized.assign(data, data + chunk.numel());
  result.actions = result.normalized;
  SEAM_RETURN_IF_ERROR(action_normalizer_.Unnormalize(result.actions, "actions"));
  return result;
}

}  // namespace seam
