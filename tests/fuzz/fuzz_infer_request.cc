// fuzz_infer_request: libFuzzer target over the server's request path up to the model.
//
// Input: arbitrary bytes, parsed as a serialized seam.v1.InferRequest (what gRPC hands the
// service). Bytes protobuf refuses get the service's diagnosis (UnparsableRequestError, as
// RawUnaryCall::Parse answers them); bytes it parses must have no wire problem by
// FindWireProblem's account. Each parsed request goes through the same steps, in the same
// order, as PolicyService::Infer and TorchPolicyEngine::RunBatch run before any tensor exists:
//   ValidateInferRequest -> NormalizePreviousTail (PolicyService::ResolvePrior) ->
//   ObservationPreprocessor::Preprocess (image decode of raw / JPEG / PNG, resize with pad,
//   state normalization, prompt building and tokenization).
// The bundle is described by an in-memory manifest shaped like the tiny test bundle (three
// cameras, 56 px images, 128 tokens, 8 state dims), read with the server's own manifest
// parser; no model is loaded and LibTorch is not linked.
//
// Besides the sanitizers (ASan, UBSan, LSan), the target checks the contracts callers rely
// on and aborts if one is broken: every refusal is INVALID_ARGUMENT with a message, and an
// accepted observation has the documented shapes, values in [-1, 1], 0/1 masks, finite
// normalized values (the tail's within ±kMaxNormalizedMagnitude) and tokens within the byte
// tokenizer's vocabulary.
#include <google/protobuf/stubs/logging.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "seam/v1/policy.pb.h"
#include "server/preprocess/observation_preprocessor.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/preprocess/tokenizer.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/request_parsing.h"
#include "server/service/request_validator.h"

namespace seam {
namespace {

// The tiny bundle's geometry, with uneven quantiles (one dim with q01 == q99) so the
// normalizers' overflow refusals are reachable.
constexpr const char* kManifestJson = R"json({
  "format_version": 1, "name": "fuzz", "config": "tiny", "seed": 0, "dtype": "float32",
  "param_count": {"prefix": 1, "expert": 1},
  "horizon": 50, "action_dim": 32, "real_action_dim": 7,
  "default_num_steps": 10, "default_execute_steps": 10,
  "dim_groups": {"position": [0, 1, 2], "rotation": [3, 4, 5], "gripper": [6]},
  "cameras": ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"],
  "image_size": 56, "max_tokens": 128, "state_dim": 8, "state_input": "discrete_in_prompt",
  "num_layers": 2, "num_kv_heads": 1, "head_dim": 16, "prefix_len": 176,
  "files": {
    "prefix": {"path": "prefix.pt", "sha256": "0000000000000000000000000000000000000000000000000000000000000000"},
    "expert": {"path": "expert.pt", "sha256": "0000000000000000000000000000000000000000000000000000000000000000"}
  },
  "tokenizer": {"type": "byte"},
  "normalization": {"mode": "quantile",
    "state": {"q01": [-1, -2, 0, -0.5, 0, -3, 10, -1], "q99": [1, 2, 0, 0.5, 1, 3, 20, 1]},
    "actions": {"q01": [-1, -1, -1, -0.1, -0.1, -0.1, 0], "q99": [1, 1, 1, 0.1, 0.1, 0.1, 0]}}
})json";

[[noreturn]] void ContractBroken(const std::string& what) {
  std::fprintf(stderr, "fuzz_infer_request: contract broken: %s\n", what.c_str());
  std::abort();
}

// Set by the seed replay test (SEAM_FUZZ_REQUIRE_ACCEPT=1): every seed must get through
// the whole path, or the corpus no longer starts the fuzzer next to valid requests.
bool RequireAccept() {
  static const bool require = std::getenv("SEAM_FUZZ_REQUIRE_ACCEPT") != nullptr;
  return require;
}

void ExpectInvalidArgument(const Status& status, const char* stage) {
  if (RequireAccept()) ContractBroken(std::string(stage) + " refused a seed: " + status.ToString());
  if (status.code() != StatusCode::kInvalidArgument || status.message().empty()) {
    ContractBroken(std::string(stage) + " refused with " + status.ToString() +
                   "; expected INVALID_ARGUMENT with a message");
  }
}

struct ServicePath {
  BundleManifest manifest;
  ServiceDefaults defaults;
  std::unique_ptr<QuantileNormalizer> action_normalizer;
  std::unique_ptr<ObservationPreprocessor> preprocessor;
};

const ServicePath& Path() {
  static const ServicePath* path = [] {
    auto* p = new ServicePath;
    Result<BundleManifest> manifest = ParseBundleManifest(kManifestJson);
    if (!manifest.ok()) ContractBroken("fuzz manifest: " + manifest.status().ToString());
    p->manifest = std::move(manifest).value();
    if (Status s = ValidateServiceDefaults(p->defaults, p->manifest); !s.ok()) {
      ContractBroken("service defaults: " + s.ToString());
    }
    Result<QuantileNormalizer> actions =
        QuantileNormalizer::Create(p->manifest.action_stats.q01, p->manifest.action_stats.q99);
    if (!actions.ok()) ContractBroken("action stats: " + actions.status().ToString());
    p->action_normalizer = std::make_unique<QuantileNormalizer>(std::move(actions).value());
    // TorchPolicyEngine::Create builds the same preprocessor for a byte-tokenizer bundle.
    auto preprocessor = ObservationPreprocessor::Create(PreprocessorConfig::FromManifest(p->manifest),
                                                        std::make_shared<ByteTokenizer>());
    if (!preprocessor.ok()) ContractBroken("preprocessor: " + preprocessor.status().ToString());
    p->preprocessor = std::move(preprocessor).value();
    return p;
  }();
  return *path;
}

// PolicyService::ResolvePrior's tail normalization, row by row.
void NormalizeTail(const ServicePath& path, const InferenceRequest& request) {
  if (request.tail.empty()) return;
  const size_t dims = request.tail.size() / static_cast<size_t>(request.tail_rows);
  if (dims * static_cast<size_t>(request.tail_rows) != request.tail.size()) {
    ContractBroken("validated tail is not tail_rows x real_action_dim");
  }
  Result<std::vector<float>> tail = NormalizePreviousTail(request.tail, request.tail_rows, *path.action_normalizer);
  if (!tail.ok()) {
    ExpectInvalidArgument(tail.status(), "NormalizePreviousTail");
    return;
  }
  if (tail->size() != request.tail.size()) ContractBroken("NormalizePreviousTail changed the tail's size");
  for (float v : *tail) {
    if (!std::isfinite(v)) ContractBroken("normalized previous_tail holds a non-finite value");
    if (std::fabs(v) > kMaxNormalizedMagnitude) ContractBroken("normalized previous_tail exceeds the model's range");
  }
}

// Bytes protobuf refused: the diagnosis the service sends back.
void CheckUnparsable(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const Status status = UnparsableRequestError(bytes, *seam::v1::InferRequest::descriptor());
  if (status.code() != StatusCode::kInvalidArgument || status.message().empty()) {
    ContractBroken("UnparsableRequestError gave " + status.ToString());
  }
}

void CheckPreprocessed(const ServicePath& path, const InferenceRequest& request, const PreprocessedObservation& out) {
  const BundleManifest& m = path.manifest;
  const size_t cameras = m.cameras.size();
  const size_t plane = 3 * static_cast<size_t>(m.image_size) * static_cast<size_t>(m.image_size);
  if (out.images.size() != cameras * plane) ContractBroken("images is not [C, 3, S, S]");
  if (out.image_mask.size() != cameras) ContractBroken("image_mask is not [C]");
  for (size_t k = 0; k < cameras; ++k) {
    bool sent = false;
    for (const RawImage& image : request.observation.images) sent = sent || image.camera == m.cameras[k];
    if (out.image_mask[k] != (sent ? 1 : 0)) ContractBroken("image_mask disagrees with the cameras sent");
  }
  // Resampled pixels are within 1 ulp of x/255*2-1, so allow a hair beyond the unit range.
  for (float v : out.images) {
    if (!(v >= -1.0001f && v <= 1.0001f)) ContractBroken("an image value lies outside [-1, 1]");
  }
  const size_t max_tokens = static_cast<size_t>(m.max_tokens);
  if (out.tokens.size() != max_tokens || out.token_mask.size() != max_tokens) {
    ContractBroken("tokens or token_mask is not [T]");
  }
  if (out.token_mask[0] != 1 || out.tokens[0] != ByteTokenizer::kBosId) {
    ContractBroken("the first token is not BOS");
  }
  bool padding = false;
  for (size_t i = 0; i < max_tokens; ++i) {
    if (out.token_mask[i] > 1) ContractBroken("token_mask holds a value other than 0/1");
    if (out.token_mask[i] == 0) padding = true;
    if (padding && out.token_mask[i] == 1) ContractBroken("a real token follows padding");
    if (padding && out.tokens[i] != ByteTokenizer::kPadId) ContractBroken("padding is not the pad id");
    if (out.tokens[i] < 0 || out.tokens[i] >= ByteTokenizer::kVocabSize) {
      ContractBroken("a token id lies outside the byte tokenizer's vocabulary");
    }
  }
  if (out.normalized_state.size() != static_cast<size_t>(m.state_dim)) {
    ContractBroken("normalized_state is not [state_dim]");
  }
  for (float v : out.normalized_state) {
    if (!std::isfinite(v)) ContractBroken("normalized_state holds a non-finite value");
  }
}

// Protobuf logs each string field with invalid UTF-8 it refuses; at fuzzing rates that
// drowns libFuzzer's own output. Refusals are still seen as ParseFromArray's result.
void DiscardProtobufLog(google::protobuf::LogLevel, const char*, int, const std::string&) {}

}  // namespace
}  // namespace seam

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(&seam::DiscardProtobufLog);
  seam::Path();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;  // an empty request has no observation: nothing to explore
  seam::v1::InferRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) {
    seam::CheckUnparsable(data, size);
    return 0;
  }
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  if (auto problem = seam::FindWireProblem(bytes, *seam::v1::InferRequest::descriptor())) {
    seam::ContractBroken("FindWireProblem found a problem in bytes protobuf parses: " + *problem);
  }
  const seam::ServicePath& path = seam::Path();
  seam::Result<seam::InferenceRequest> validated = seam::ValidateInferRequest(request, path.manifest, path.defaults);
  if (!validated.ok()) {
    seam::ExpectInvalidArgument(validated.status(), "ValidateInferRequest");
    return 0;
  }
  seam::NormalizeTail(path, *validated);
  seam::Result<seam::PreprocessedObservation> observation = path.preprocessor->Preprocess(validated->observation);
  if (!observation.ok()) {
    seam::ExpectInvalidArgument(observation.status(), "ObservationPreprocessor::Preprocess");
    return 0;
  }
  seam::CheckPreprocessed(path, *validated, *observation);
  return 0;
}
