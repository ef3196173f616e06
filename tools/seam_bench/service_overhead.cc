#include "tools/seam_bench/service_overhead.h"

#include <chrono>
#include <cstring>

#include "client/client_lib/default_observation.h"
#include "client/client_lib/policy_client.h"
#include "client/client_lib/tensor_codec.h"
#include "tools/common/progress.h"
#include "common/median.h"
#include "server/engine/engine_loader.h"
#include "server/service/request_validator.h"
#include "server/service/seam_server.h"
#include "tools/seam_bench/denoise_benchmark.h"

namespace seam {
namespace {

using Clock = std::chrono::steady_clock;

// What a robot of this model sends: an image per camera at the model's image size, the
// state, and a prompt the model accepts (its first example prompt).
Result<seam::v1::InferRequest> MakeRequest(const BundleManifest& m, const std::string& method) {
  seam::v1::InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt(m.example_prompts.empty() ? std::string(kFallbackPrompt) : m.example_prompts.front());
  std::vector<float> state(static_cast<size_t>(m.state_dim), 0.1f);
  SEAM_ASSIGN_OR_RETURN(*obs->mutable_state(), MakeFloatTensor(state, {m.state_dim}, "observation.state"));
  const int size = m.image_size;
  std::vector<uint8_t> pixels(static_cast<size_t>(size) * static_cast<size_t>(size) * 3);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>((i * 31) % 253);
  for (const auto& camera : m.cameras) {
    auto* image = obs->add_images();
    image->set_camera(camera);
    SEAM_ASSIGN_OR_RETURN(*image->mutable_pixels(), MakeImageTensor(pixels, size, size, "observation.images"));
  }
  const int rows = m.horizon - m.default_execute_steps;
  std::vector<float> tail(static_cast<size_t>(rows * m.real_action_dim));
  for (size_t i = 0; i < tail.size(); ++i) tail[i] = 0.01f * static_cast<float>(i % 50);
  SEAM_ASSIGN_OR_RETURN(*r.mutable_previous_tail(), MakeFloatTensor(tail, {rows, m.real_action_dim}, "previous_tail"));
  r.mutable_guidance()->set_method(method == "baseline" ? seam::v1::GUIDANCE_METHOD_NONE
                                                        : seam::v1::GUIDANCE_METHOD_SEAM);
  r.set_seed(7);
  return r;
}

}  // namespace

Result<ServiceOverheadReport> RunServiceOverheadBenchmark(const ServiceOverheadOptions& options) {
  // The in-process engine: the same code the server's worker runs, without gRPC around it.
  EngineConfig engine_config;
  engine_config.model_dir = options.model_dir;
  engine_config.load.compute_dtype = options.compute_dtype;
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<PolicyEngine> engine, LoadTorchPolicyEngine(engine_config));
  const BundleManifest manifest = engine->manifest();

  ServerOptions server_options;
  server_options.engine = engine_config;
  server_options.listen = "127.0.0.1:0";
  server_options.metrics_listen = "";
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<SeamServer> server, SeamServer::Start(server_options, LoadTorchPolicyEngine));
  PolicyClientOptions client_options;
  client_options.targets = {"127.0.0.1:" + std::to_string(server->port())};
  client_options.default_deadline = std::chrono::minutes(5);
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<PolicyClient> client, PolicyClient::Create(client_options));

  SEAM_ASSIGN_OR_RETURN(const seam::v1::InferRequest request, MakeRequest(manifest, options.method));
  SEAM_ASSIGN_OR_RETURN(InferenceRequest typed, ValidateInferRequest(request, manifest, ServiceDefaults{}));
  std::optional<TailPrior> prior;
  {
    TailPrior p;
    p.rows = typed.tail_rows;
    p.normalized = typed.tail;  // the benchmark bundles use identity-like stats; cost is what matters
    prior = std::move(p);
  }

  ServiceOverheadReport report;
  report.request_bytes = static_cast<int>(request.ByteSizeLong());
  std::vector<double> total, rtt, prefix, denoise, preprocess, queue;
  const int rounds = options.warmup + options.repeats;
  ProgressLine progress("service", rounds);
  for (int round = 0; round < rounds; ++round) {
    auto start = Clock::now();
    Result<EngineResult> local = engine->Run(typed, prior, [] { return Status::Ok(); });
    const double local_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    if (!local.ok()) return local.status().WithContext("the in-process engine on the benchmark's request");
    start = Clock::now();
    Result<seam::v1::InferResponse> remote = client->Infer(request);
    const double rtt_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    if (!remote.ok()) return remote.status().WithContext("Infer through the server");
    progress.Update(round + 1, round < options.warmup ? "warm-up" : "measuring");
    if (round < options.warmup) continue;
    const auto& t = remote->timing();
    report.in_process_samples.push_back(local_ms);
    report.server_samples.push_back(static_cast<double>(t.total_us()) / 1000.0);
    total.push_back(static_cast<double>(t.total_us()) / 1000.0);
    rtt.push_back(rtt_ms);
    prefix.push_back(static_cast<double>(t.prefix_us()) / 1000.0);
    denoise.push_back(static_cast<double>(t.denoise_us()) / 1000.0);
    preprocess.push_back(static_cast<double>(t.preprocess_us()) / 1000.0);
    queue.push_back(static_cast<double>(t.queue_us()) / 1000.0);
  }
  progress.Finish();
  server->Drain(std::chrono::milliseconds(1000));

  report.in_process_ms = Median(report.in_process_samples);
  report.server_total_ms = Median(total);
  report.round_trip_ms = Median(rtt);
  report.server_prefix_ms = Median(prefix);
  report.server_denoise_ms = Median(denoise);
  report.server_preprocess_ms = Median(preprocess);
  report.server_queue_ms = Median(queue);
  std::vector<double> overhead, wire;
  for (size_t i = 0; i < total.size(); ++i) {
    overhead.push_back(total[i] - prefix[i] - denoise[i]);
    wire.push_back(rtt[i] - total[i]);
  }
  report.service_overhead_ms = Median(overhead);
  report.wire_ms = Median(wire);
  report.server_vs_in_process = report.in_process_ms > 0 ? report.server_total_ms / report.in_process_ms : 0;
  return report;
}

}  // namespace seam
