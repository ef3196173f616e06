// seam-bench: SEAM Server's benchmarks.
//   seam-bench denoise --model DIR --methods baseline,seam,rtc,rtc-nojac,bid --json FILE
// times the cached-prefix denoising loop with the seed paper's columns (Extra, Step,
// Chunk, D-Cost). `scripts/bench_report.py` turns the JSON into Markdown and a plot.
//   seam-bench load --target HOST:PORT --concurrency 1,8 --duration SECONDS --json FILE
//                   [--model-name NAME] [--model-version N | --version-mix 12=0.9,13=0.1]
// load-tests a running seam-server with virtual robots (load_command.h), optionally naming
// a model version or drawing one per request, with a per-version breakdown in the report;
// `scripts/load_report.py` turns the JSON into Markdown and a latency-throughput plot.
// Bad usage exits 2 (CLI11's parse errors included).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "tools/common/machine_info.h"
#include "tools/common/progress.h"
#include "server/runtime/cpu_settings.h"
#include "server/runtime/model_bundle.h"
#include "server/runtime/thread_config.h"
#include "tools/common/tool_model.h"
#include "tools/seam_bench/denoise_benchmark.h"
#include "tools/seam_bench/load_command.h"
#include "tools/seam_bench/service_overhead.h"

namespace seam {
namespace {

struct DenoiseFlags {
  std::string model;
  std::string methods = "baseline,seam";
  std::string json_path;
  std::string device = "cpu";
  std::string dims = "all";
  std::string schedule = "exp";
  std::string seam_profile = "flat";
  std::string seam_schedule = "linear";
  int steps = 0;  // 0 = manifest default
  int execute_steps = 0;
  bool skip_prefix = false;
  bool no_verify = false;
  std::string compute_dtype;  // "" = the bundle's
  ThreadSettings threads;
  DenoiseBenchmarkOptions bench;
};

// What the CPU runs with, chosen in main() before any tensor op; recorded in every JSON.
struct CpuSetup {
  std::string features;
  std::string aten_capability;
  std::string allocator;
};
CpuSetup g_cpu;

// The dtype the matmuls run in: --compute-dtype, else the bundle's.
std::string EffectiveDtype(const std::string& model_dir, const std::string& compute_dtype) {
  if (!compute_dtype.empty()) return compute_dtype;
  Result<BundleManifest> manifest = ReadBundleManifest(model_dir);
  return manifest.ok() ? manifest->dtype : "float32";
}

// The thread defaults follow the compute dtype (cpu_settings.h), unless a flag set them.
ThreadSettings ResolveThreads(ThreadSettings given, const std::string& model_dir, const std::string& compute_dtype,
                              bool intra_given, bool blas_given) {
  const std::string dtype = EffectiveDtype(model_dir, compute_dtype);
  const ThreadSettings defaults =
      DefaultThreadsFor(dtype, static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  if (!intra_given) given.intra_op_threads = defaults.intra_op_threads;
  if (!blas_given) given.blas_threads = defaults.blas_threads;
  return given;
}

nlohmann::json CpuJson(const std::string& compute_dtype, const AppliedThreadSettings& threads) {
  const char* coretype = std::getenv("OPENBLAS_CORETYPE");
  return {{"compute_dtype", compute_dtype},
          {"cpu_features", g_cpu.features},
          {"aten_cpu_capability", g_cpu.aten_capability},
          {"allocator", g_cpu.allocator},
          {"openblas_coretype", coretype != nullptr ? coretype : ""},
          {"intra_op_threads", threads.intra_op_threads},
          {"blas_threads", threads.blas_threads}};
}

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

nlohmann::ordered_json ReportJson(const DenoiseBenchmarkReport& report, const ModelBundle& bundle,
                                  const DenoiseFlags& flags, const AppliedThreadSettings& threads) {
  const BundleManifest& m = bundle.manifest();
  const MachineInfo machine = ReadMachineInfo();
  // Ordered: methods appear in the order they were requested, as the report tables show them.
  nlohmann::ordered_json methods = nlohmann::ordered_json::object();
  for (const auto& t : report.methods) {
    methods[t.name] = {
        {"extra_ms_per_step", t.extra_ms_per_step},
        {"ms_per_step", t.ms_per_step},
        {"ms_per_chunk", t.ms_per_chunk},
        {"d_cost", t.d_cost},
        {"guidance_us_per_step", t.guidance_us_per_step},
        {"expert_ms_per_chunk", t.expert_ms_per_chunk},
        {"d_cost_in_loop", t.d_cost_in_loop},
        {"host_overhead_pct", t.host_overhead_pct},
        {"vjp_us_per_step", t.vjp_us_per_step},
        {"rows", t.rows},
        {"chunk_ms_samples", t.chunk_ms},
    };
  }
  const auto& o = report.options;
  return {
      {"benchmark", "denoise"},
      {"model",
       {{"dir", bundle.directory()},
        {"name", m.name},
        {"config", m.config},
        {"expert_params", m.expert_params},
        {"horizon", m.horizon},
        {"action_dim", m.action_dim},
        {"prefix_len", m.prefix_len},
        {"num_layers", m.num_layers}}},
      {"machine",
       {{"cpu", machine.cpu_model},
        {"hardware_threads", machine.hardware_threads},
        {"device", flags.device},
        {"threads", threads.ToString()}}},
      {"cpu_setup", CpuJson(EffectiveDtype(flags.model, flags.compute_dtype), threads)},
      {"num_steps", o.num_steps},
      {"batch", o.batch},
      {"warmup", o.warmup},
      {"repeats", o.repeats},
      {"execute_steps", o.execute_steps},
      {"guidance",
       {{"lambda", o.vls.lambda},
        {"window", o.vls.window},
        {"seam_window_start", o.vls.window_start},
        {"seam_profile", std::string(VlsRowProfileName(o.vls.profile))},
        {"seam_taper", o.vls.taper},
        {"seam_schedule", std::string(VlsTimeScheduleName(o.vls.schedule))},
        {"seam_late_steps", o.vls.late_steps},
        {"seam_gate", o.vls.gate},
        {"dims", flags.dims},
        {"beta", o.rtc.beta},
        {"schedule", std::string(PrefixScheduleName(o.rtc.schedule))},
        {"inference_delay", o.rtc.inference_delay},
        {"bid_candidates", o.bid_candidates}}},
      {"prefix",
       flags.skip_prefix || !bundle.prefix_encoder() ? "synthetic K/V cache" : "prefix.pt on a zero observation"},
      {"raw_expert_ms_per_chunk", report.raw_expert_ms_per_chunk},
      {"host_loop_overhead_pct", report.host_loop_overhead_pct},
      {"methods", methods},
  };
}

void PrintTable(const DenoiseBenchmarkReport& report) {
  std::printf("\n%-10s %5s %12s %10s %11s %8s %14s %13s %10s %12s\n", "method", "rows", "Extra ms/st", "Step ms",
              "Chunk ms", "D-Cost", "guidance us/st", "in-loop cost", "host loop", "vjp us/st");
  for (const auto& t : report.methods) {
    std::printf("%-10s %5d %12.4f %10.3f %11.2f %7.4fx %14.2f %12.5fx %9.3f%% %12.1f\n", t.name.c_str(), t.rows,
                t.extra_ms_per_step, t.ms_per_step, t.ms_per_chunk, t.d_cost, t.guidance_us_per_step, t.d_cost_in_loop,
                t.host_overhead_pct, t.vjp_us_per_step);
  }
  std::printf("raw expert calls: %.2f ms per chunk; host loop overhead %.2f%%\n", report.raw_expert_ms_per_chunk,
              report.host_loop_overhead_pct);
}

int RunDenoise(DenoiseFlags& flags) {
  const AppliedThreadSettings threads = ApplyThreadSettings(flags.threads);
  spdlog::info("threads: {}", threads.ToString());
  BundleLoadOptions load;
  load.device = flags.device;
  load.verify_checksums = !flags.no_verify;
  load.require_prefix = false;
  load.compute_dtype = flags.compute_dtype;
  Result<ToolModel> model = LoadToolModel(flags.model, load, flags.dims);
  if (!model.ok()) {
    spdlog::error("{}", model.status().ToString());
    return 2;
  }
  std::unique_ptr<ModelBundle>& bundle = model->bundle;
  const BundleManifest& m = bundle->manifest();
  DenoiseBenchmarkOptions& o = flags.bench;
  o.methods = SplitCommas(flags.methods);
  o.vls.dims = model->guided_dims;
  o.rtc.dims = model->guided_dims;
  Result<PrefixSchedule> schedule = ParsePrefixSchedule(flags.schedule);
  if (!schedule.ok()) {
    spdlog::error("--schedule: {}", schedule.status().ToString());
    return 2;
  }
  o.rtc.schedule = *schedule;
  o.vls.inference_delay = o.rtc.inference_delay;
  Result<VlsRowProfile> profile = ParseVlsRowProfile(flags.seam_profile, "--seam-profile");
  Result<VlsTimeSchedule> seam_schedule = ParseVlsTimeSchedule(flags.seam_schedule, "--seam-schedule");
  if (!profile.ok() || !seam_schedule.ok()) {
    spdlog::error("{}", (!profile.ok() ? profile.status() : seam_schedule.status()).ToString());
    return 2;
  }
  o.vls.profile = *profile;
  o.vls.schedule = *seam_schedule;
  o.num_steps = flags.steps > 0 ? flags.steps : m.default_num_steps;
  o.execute_steps = flags.execute_steps > 0 ? flags.execute_steps : m.default_execute_steps;

  PrefixCache cache = bundle->SyntheticPrefixCache(o.batch, o.seed);
  if (bundle->prefix_encoder() && !flags.skip_prefix) {
    auto encoded = bundle->prefix_encoder()->Encode(bundle->ZeroObservation(o.batch));
    if (!encoded.ok()) {
      spdlog::error("{}", encoded.status().ToString());
      return 1;
    }
    cache = *encoded;
  }
  spdlog::info("model {} ({}), N={}, batch={}, {} warm-up + {} measured rounds", m.name, m.config, o.num_steps, o.batch,
               o.warmup, o.repeats);
  ProgressLine progress("denoise", o.warmup + o.repeats);
  auto report = RunDenoiseBenchmark(bundle->expert(), cache, m.geometry(), o,
                                    [&](int done, int, const std::string& note) { progress.Update(done, note); });
  progress.Finish();
  if (!report.ok()) {
    spdlog::error("{}", report.status().ToString());
    return 1;
  }
  PrintTable(*report);
  if (!flags.json_path.empty()) {
    std::ofstream out(flags.json_path);
    out << ReportJson(*report, *bundle, flags, threads).dump(2) << "\n";
    if (!out) {
      spdlog::error("cannot write {}", flags.json_path);
      return 1;
    }
    spdlog::info("wrote {}", flags.json_path);
  }
  return 0;
}

int RunService(const ServiceOverheadOptions& options, const std::string& json_path, const ThreadSettings& threads) {
  const AppliedThreadSettings applied = ApplyThreadSettings(threads);
  spdlog::info("threads: {}; ATen kernels: {}; allocator: {}", applied.ToString(), g_cpu.aten_capability,
               g_cpu.allocator);
  auto report = RunServiceOverheadBenchmark(options);
  if (!report.ok()) {
    spdlog::error("{}", report.status().ToString());
    return 1;
  }
  const ServiceOverheadReport& r = *report;
  std::printf("\nin-process engine   %9.2f ms   (preprocess + prefix + loop, no gRPC)\n", r.in_process_ms);
  std::printf(
      "server total        %9.2f ms   %.4fx in-process (queue %.3f, preprocess %.3f, prefix %.2f, denoise %.2f)\n",
      r.server_total_ms, r.server_vs_in_process, r.server_queue_ms, r.server_preprocess_ms, r.server_prefix_ms,
      r.server_denoise_ms);
  std::printf("client round trip   %9.2f ms   wire (serialization + loopback) %.3f ms, request %d bytes\n",
              r.round_trip_ms, r.wire_ms, r.request_bytes);
  std::printf(
      "service overhead    %9.3f ms   (server total - prefix - denoise: queue, validation, preprocess, reply)\n",
      r.service_overhead_ms);
  if (!json_path.empty()) {
    const MachineInfo machine = ReadMachineInfo();
    nlohmann::json j = {
        {"benchmark", "service"},
        {"model_dir", options.model_dir},
        {"method", options.method},
        {"machine",
         {{"cpu", machine.cpu_model}, {"hardware_threads", machine.hardware_threads}, {"threads", applied.ToString()}}},
        {"cpu_setup", CpuJson(EffectiveDtype(options.model_dir, options.compute_dtype), applied)},
        {"warmup", options.warmup},
        {"repeats", options.repeats},
        {"request_bytes", r.request_bytes},
        {"in_process_ms", r.in_process_ms},
        {"server_total_ms", r.server_total_ms},
        {"round_trip_ms", r.round_trip_ms},
        {"server_vs_in_process", r.server_vs_in_process},
        {"service_overhead_ms", r.service_overhead_ms},
        {"wire_ms", r.wire_ms},
        {"server_breakdown_ms",
         {{"queue", r.server_queue_ms},
          {"preprocess", r.server_preprocess_ms},
          {"prefix", r.server_prefix_ms},
          {"denoise", r.server_denoise_ms}}},
        {"in_process_samples_ms", r.in_process_samples},
        {"server_samples_ms", r.server_samples},
    };
    std::ofstream(json_path) << j.dump(2) << "\n";
    spdlog::info("wrote {}", json_path);
  }
  return 0;
}

}  // namespace
}  // namespace seam

int main(int argc, char** argv) {
  CLI::App app{"seam-bench: SEAM Server benchmarks"};
  app.require_subcommand(1);
  bool retain_freed = true;
  app.add_option("--retain-freed-memory", retain_freed,
                 "Keep freed activations in the heap (as seam-server does by default; cpu_settings.h)")
      ->capture_default_str();
  seam::DenoiseFlags flags;
  CLI::App* denoise = app.add_subcommand(
      "denoise", "Time the cached-prefix denoising loop of each method side by side (the paper's columns)");
  denoise->add_option("--model", flags.model, "Model bundle directory")->required()->check(CLI::ExistingDirectory);
  denoise->add_option("--methods", flags.methods, "Comma-separated methods: baseline, seam, rtc, rtc-nojac, bid")
      ->capture_default_str();
  denoise->add_option("--json", flags.json_path, "Write the figures as JSON to this file");
  denoise->add_option("--device", flags.device, "cpu, cuda or cuda:N")->capture_default_str();
  denoise->add_option("--steps", flags.steps, "Euler steps N (default: the manifest's)");
  denoise->add_option("--execute-steps", flags.execute_steps,
                      "K, actions executed per chunk (default: the manifest's)");
  denoise->add_option("--batch", flags.bench.batch, "Rows per chunk query")->capture_default_str();
  denoise->add_option("--warmup", flags.bench.warmup, "Discarded warm-up rounds")->capture_default_str();
  denoise->add_option("--repeats", flags.bench.repeats, "Measured rounds (medians are reported)")
      ->capture_default_str();
  denoise->add_option("--lambda", flags.bench.vls.lambda, "SEAM lambda")->capture_default_str();
  denoise->add_option("--window", flags.bench.vls.window, "SEAM window M")->capture_default_str();
  denoise->add_option("--seam-window-start", flags.bench.vls.window_start, "First SEAM-guided row (0-based)")
      ->capture_default_str();
  denoise->add_option("--seam-profile", flags.seam_profile, "SEAM row profile: flat, linear, cosine or exp")
      ->capture_default_str();
  denoise->add_option("--seam-taper", flags.bench.vls.taper, "SEAM row profile length in rows (> 0 unless flat)")
      ->capture_default_str();
  denoise->add_option("--seam-schedule", flags.seam_schedule, "SEAM time schedule: linear, quadratic or late")
      ->capture_default_str();
  denoise->add_option("--seam-late-steps", flags.bench.vls.late_steps, "Final Euler steps 'late' guides")
      ->capture_default_str();
  denoise->add_option("--seam-gate", flags.bench.vls.gate, "SEAM disagreement gate (normalized units; 0 = off)")
      ->capture_default_str();
  denoise->add_option("--dims", flags.dims, "Guided dims: all, a manifest dim group, or indices 0,1,2")
      ->capture_default_str();
  denoise->add_option("--beta", flags.bench.rtc.beta, "RTC maximum guidance weight beta")->capture_default_str();
  denoise->add_option("--schedule", flags.schedule, "RTC and BID prefix weights: exp, linear, ones, zeros")
      ->capture_default_str()
      ->check(CLI::IsMember({"exp", "linear", "ones", "zeros"}));
  denoise
      ->add_option("--inference-delay", flags.bench.rtc.inference_delay,
                   "d, rows frozen by RTC / BID (SEAM's window grows by d)")
      ->capture_default_str();
  denoise->add_option("--bid-candidates", flags.bench.bid_candidates, "BID candidates n per query (one batch)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  denoise->add_option("--seed", flags.bench.seed, "Noise seed")->capture_default_str();
  denoise->add_flag("--skip-prefix", flags.skip_prefix, "Use a synthetic K/V cache even if prefix.pt exists");
  denoise->add_flag("--no-verify", flags.no_verify, "Skip the bundle's SHA-256 checks (faster start for huge bundles)");
  CLI::Option* denoise_intra = denoise->add_option("--intra-op-threads", flags.threads.intra_op_threads,
                                                   "LibTorch intra-op threads (default per compute dtype)");
  CLI::Option* denoise_blas = denoise->add_option("--blas-threads", flags.threads.blas_threads,
                                                  "OpenBLAS threads, 0 = all cores (default per compute dtype)");
  denoise->add_option("--compute-dtype", flags.compute_dtype, "float32 or bfloat16; default the bundle's")
      ->check(CLI::IsMember({"float32", "bfloat16"}));
  seam::ServiceOverheadOptions service_options;
  std::string service_json;
  seam::ThreadSettings service_threads;
  CLI::App* service = app.add_subcommand(
      "service",
      "Server-side total vs the in-process engine for the same request (an image per camera at the model's size)");
  service->add_option("--model", service_options.model_dir, "Model bundle directory")
      ->required()
      ->check(CLI::ExistingDirectory);
  service->add_option("--method", service_options.method, "seam or baseline")
      ->capture_default_str()
      ->check(CLI::IsMember({"seam", "baseline"}));
  service->add_option("--warmup", service_options.warmup, "Discarded warm-up rounds")->capture_default_str();
  service->add_option("--repeats", service_options.repeats, "Measured rounds")->capture_default_str();
  service->add_option("--json", service_json, "Write the figures as JSON to this file");
  CLI::Option* service_intra = service->add_option("--intra-op-threads", service_threads.intra_op_threads,
                                                   "LibTorch intra-op threads (default per compute dtype)");
  CLI::Option* service_blas = service->add_option("--blas-threads", service_threads.blas_threads,
                                                  "OpenBLAS threads, 0 = all cores (default per compute dtype)");
  service->add_option("--compute-dtype", service_options.compute_dtype, "float32 or bfloat16; default the bundle's")
      ->check(CLI::IsMember({"float32", "bfloat16"}));
  seam::load::LoadFlags load_flags;
  CLI::App* load = seam::load::AddLoadCommand(app, load_flags);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  // Before any tensor op: ATen picks its kernels once (cpu_settings.h).
  seam::g_cpu.features = seam::DetectCpuFeatures().ToString();
  seam::g_cpu.aten_capability = seam::ApplyCpuCapability().reason;
  seam::g_cpu.allocator = seam::ApplyAllocatorSettings(retain_freed);
  if (denoise->parsed()) {
    flags.threads = seam::ResolveThreads(flags.threads, flags.model, flags.compute_dtype, denoise_intra->count() > 0,
                                         denoise_blas->count() > 0);
    return seam::RunDenoise(flags);
  }
  if (service->parsed()) {
    service_threads = seam::ResolveThreads(service_threads, service_options.model_dir, service_options.compute_dtype,
                                           service_intra->count() > 0, service_blas->count() > 0);
    return seam::RunService(service_options, service_json, service_threads);
  }
  if (load->parsed()) return seam::load::RunLoadCommand(load_flags);
  return 0;
}
