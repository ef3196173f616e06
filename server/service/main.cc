// seam-server: serves a model bundle over gRPC (seam.v1.PolicyService).
//   seam-server --model DIR [--listen 0.0.0.0:50051] [--metrics 0.0.0.0:9464] [--config FILE]
//   seam-server --model-repository DIR [--version-policy latest:2] [--model-control] ...
// Every flag can also come from a TOML/INI config file (--config). SIGTERM or SIGINT
// drains gracefully and exits 0; SIGHUP rescans the model repository; startup failures
// exit 1 with the reason.
// The composition root: the only server/service file that sees server/engine (through its
// torch-free engine_loader.h) and the runtime's CPU and thread settings.
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <thread>

#include <pthread.h>

#include <CLI/CLI.hpp>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "proto/guidance_methods.h"
#include "common/json_escape.h"
#include "server/engine/engine_loader.h"
#include "server/runtime/bundle_manifest.h"
#include "server/runtime/cpu_settings.h"
#include "server/repository/model_repository.h"
#include "server/runtime/thread_config.h"
#include "server/service/seam_server.h"

namespace seam {
namespace {

// %* in a pattern: the log message as a JSON string body (quotes, backslashes and
// control characters escaped, invalid UTF-8 replaced), so --log-format json emits one valid
// object per line.
class JsonEscapedMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    const std::string escaped = JsonEscaped(std::string_view(msg.payload.data(), msg.payload.size()));
    dest.append(escaped.data(), escaped.data() + escaped.size());
  }
  std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<JsonEscapedMessage>(); }
};

void ConfigureLogging(const std::string& format, const std::string& level) {
  if (format == "json") {
    auto formatter = std::make_unique<spdlog::pattern_formatter>();
    formatter->add_flag<JsonEscapedMessage>('*').set_pattern(
        R"({"time":"%Y-%m-%dT%H:%M:%S.%f%z","level":"%l","thread":%t,"msg":"%*"})");
    spdlog::set_formatter(std::move(formatter));
  }
  spdlog::set_level(spdlog::level::from_str(level));
}

// The bundle whose dtype picks the thread defaults: --model's, or the repository's first
// version (every version of a repository is expected to share its compute dtype).
std::string FirstBundle(const ServerOptions& o) {
  if (!o.repository.enabled()) return o.engine.model_dir;
  Result<RepositoryScan> scan = ScanRepository(o.repository.dir);
  if (!scan.ok() || scan->paths.empty() || scan->paths.begin()->second.empty()) return o.engine.model_dir;
  return scan->paths.begin()->second.rbegin()->second;
}

int Run(int argc, char** argv) {
  // Logs, startup errors included, go to stderr: stdout stays free for --port-file-less
  // tooling, and a supervisor sees failures on the error stream.
  spdlog::set_default_logger(spdlog::stderr_color_mt("seam-server"));
  CLI::App app{"seam-server: serves a π0.5 model bundle over gRPC, with cross-chunk joining (SEAM, RTC, BID)"};
  ServerOptions o;
  ThreadSettings threads;
  std::string log_format = "text", log_level = "info", default_method = "seam", rtc_schedule = "exp", port_file;
  int drain_ms = 10000, max_message_mb = 16;
  app.set_config("--config", "", "TOML or INI file with any of these flags (flag = value)");
  app.allow_config_extras(false);  // a misspelt key in the file is an error, not a silent default
  CLI::Option* model_flag =
      app.add_option("--model", o.engine.model_dir, "Model bundle directory (one model, version 1)");
  CLI::Option* repository_flag =
      app.add_option("--model-repository", o.repository.dir,
                     "Model repository DIR/<model>/<version>/ (docs/model-repository.md); instead of --model");
  model_flag->excludes(repository_flag);
  app.add_option("--version-policy", o.repository.version_policy,
                 "Versions of each model to serve: latest, latest:N, all or specific:3,5")
      ->capture_default_str();
  app.add_option("--version-labels", o.repository.labels_file,
                 "JSON file {\"<model>\": {\"<label>\": version}}, re-read with the repository");
  app.add_option_function<int64_t>(
         "--repository-poll-s", [&o](int64_t s) { o.repository.poll = std::chrono::seconds(s); },
         "Rescan the repository this often, seconds; 0 = only on SIGHUP and ModelControl")
      ->default_str(std::to_string(o.repository.poll.count()))
      ->check(CLI::Range(int64_t{0}, int64_t{86400}));
  app.add_option("--max-model-memory-mb", o.repository.max_model_memory_mb,
                 "Refuse a load that would take the versions' weight files past this many MiB; 0 = no budget")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  app.add_option("--default-model", o.repository.default_model,
                 "The model that requests naming none get; default the first by name");
  app.add_flag("--model-control", o.model_control,
               "Serve seam.v1.ModelControl (list, load, unload, label, reload), behind the same token and TLS");
  app.add_option("--listen", o.listen, "gRPC address HOST:PORT (port 0 picks a free port)")->capture_default_str();
  app.add_option("--metrics", o.metrics_listen, "Prometheus /metrics address HOST:PORT; empty disables")
      ->capture_default_str();
  std::string token_file;
  app.add_option("--openpi-listen", o.openpi.listen,
                 "openpi WebSocket endpoint HOST:PORT (openpi's serve_policy.py protocol; docs/openpi.md); "
                 "empty = off");
  app.add_option("--openpi-execute-steps", o.openpi.session.execute_steps,
                 "Actions an openpi client executes per call (K, for joining chunks); 0 = the bundle's K")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  app.add_option_function<int64_t>(
         "--openpi-episode-gap-ms", [&o](int64_t ms) { o.openpi.session.episode_gap = std::chrono::milliseconds(ms); },
         "A longer pause between an openpi result and the next request starts a new episode (no join)")
      ->default_str(std::to_string(o.openpi.session.episode_gap.count()))
      ->check(CLI::Range(int64_t{0}, int64_t{86400000}));
  app.add_option("--openpi-max-connections", o.openpi.max_connections, "Open openpi connections before 503")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--openpi-max-batch", o.openpi.max_batch,
                 "Rows an openpi batched frame ({\"batch\": [...]}) may hold; each row is an environment with "
                 "its own server session")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option_function<int64_t>(
         "--openpi-handshake-timeout-ms",
         [&o](int64_t ms) { o.openpi.handshake_timeout = std::chrono::milliseconds(ms); },
         "Longest an openpi connection may take from TCP accept to the end of its upgrade")
      ->default_str(std::to_string(o.openpi.handshake_timeout.count()))
      ->check(CLI::Range(int64_t{1}, int64_t{600000}));
  app.add_option("--tls-cert", o.tls.cert_file, "PEM certificate chain: serve TLS (with --tls-key)");
  app.add_option("--tls-key", o.tls.key_file, "PEM private key of --tls-cert");
  app.add_option("--tls-client-ca", o.tls.client_ca_file,
                 "PEM CA bundle: require client certificates signed by it (mutual TLS)");
  app.add_option("--auth-token-file", token_file,
                 "File holding the bearer token every call must send ('authorization: Bearer <token>'); "
                 "without it, $SEAM_AUTH_TOKEN; neither = no token check. Health checks stay open");
  app.add_option("--device", o.engine.load.device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--workers", o.service.workers, "Model worker threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option("--queue", o.service.batching.queue_capacity,
                 "Requests waiting for a worker before RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--max-batch-size", o.service.batching.max_batch_size,
                 "Requests computed together in one prefix pass and denoising loop (1 disables batching)")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app.add_option("--max-prefix-batch", o.engine.engine.max_prefix_rows,
                 "Rows per prefix pass within a batch; 0 = automatic (1 on CPU, the whole batch on CUDA)")
      ->capture_default_str()
      ->check(CLI::Range(0, 256));
  app.add_flag("--metrics-require-token", o.metrics_require_token,
               "/metrics asks for the same bearer token as the gRPC API (/healthz stays open)");
  const std::map<std::string, EngineOptions::DeviceLoop> device_loops = {{"auto", EngineOptions::DeviceLoop::kAuto},
                                                                         {"on", EngineOptions::DeviceLoop::kOn},
                                                                         {"off", EngineOptions::DeviceLoop::kOff}};
  app.add_option("--device-loop", o.engine.engine.device_loop,
                 "Baseline/SEAM loops on the device with VLS as tensor ops: auto (on for CUDA), on, off")
      ->transform(CLI::CheckedTransformer(device_loops).description(""))
      ->type_name("{auto,on,off}")
      ->default_str("auto");
  app.add_option("--cuda-graphs", o.engine.engine.cuda_graphs,
                 "Capture each batch shape's device loop as one CUDA graph (CUDA builds)")
      ->capture_default_str();
  // Durations are bound through their count, in the unit the flag names.
  app.add_option_function<int64_t>(
         "--max-queue-delay-us",
         [&o](int64_t us) { o.service.batching.max_queue_delay = std::chrono::microseconds(us); },
         "Longest a request waits for its batch to fill, microseconds (0 = take what is queued)")
      ->default_str(std::to_string(o.service.batching.max_queue_delay.count()))
      ->check(CLI::Range(int64_t{0}, int64_t{1000000}));
  app.add_option("--max-message-mb", max_message_mb, "Largest request or reply, MiB")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--max-sessions", o.sessions.max_sessions, "Session table size")
      ->capture_default_str()
      ->check(CLI::Range(size_t{1}, size_t{10000000}));
  app.add_option_function<int64_t>(
         "--session-idle-seconds", [&o](int64_t s) { o.sessions.idle_timeout = std::chrono::seconds(s); },
         "Evict sessions idle this long")
      ->default_str(std::to_string(std::chrono::duration_cast<std::chrono::seconds>(o.sessions.idle_timeout).count()))
      ->check(CLI::Range(int64_t{1}, int64_t{86400 * 30}));
  CLI::Option* threads_flag =
      app.add_option("--threads", threads.intra_op_threads,
                     "LibTorch intra-op (OpenMP) threads; default per compute dtype: float32 1, bfloat16 one "
                     "per core (docs/performance.md, CPU settings)")
          ->check(CLI::Range(1, 1024));
  CLI::Option* blas_flag =
      app.add_option("--blas-threads", threads.blas_threads,
                     "OpenBLAS threads, 0 = one per core; default per compute dtype: float32 one per core, "
                     "bfloat16 1")
          ->check(CLI::Range(0, 1024));
  app.add_option("--compute-dtype", o.engine.load.compute_dtype,
                 "Dtype of the large matmuls: float32 or bfloat16; default the bundle's. bfloat16 casts a float32 "
                 "bundle at load (openpi's float32 set kept) and needs BF16 instructions on a CPU")
      ->check(CLI::IsMember({"float32", "bfloat16"}));
  bool retain_freed = true;
  app.add_option("--retain-freed-memory", retain_freed,
                 "Keep freed activations in the heap for the next request instead of returning them to the "
                 "kernel (glibc thresholds; faster, RSS stays at the peak)")
      ->capture_default_str();
  // SEAM's defaults are the benchmark's recommended setting (docs/methods.md); the flags
  // below start from it and --default-method seam-paper switches to the paper's.
  o.service.defaults = RecommendedSeamDefaults(o.service.defaults);
  std::string seam_profile(VlsRowProfileName(o.service.defaults.row_profile));
  std::string seam_schedule(VlsTimeScheduleName(o.service.defaults.seam_schedule));
  app.add_option("--default-method", default_method,
                 "Guidance when a request leaves it unset: baseline, seam, seam-paper (SEAM at the paper's "
                 "setting, whatever the --seam-* defaults), rtc, rtc-nojac or bid")
      ->capture_default_str()
      ->check(CLI::IsMember(GuidanceMethodNames()));
  std::vector<CLI::Option*> seam_flags;
  seam_flags.push_back(app.add_option("--lambda", o.service.defaults.lambda, "Default SEAM lambda")
                           ->capture_default_str()
                           ->check(CLI::Range(0.0, 0.5)));
  seam_flags.push_back(app.add_option("--window", o.service.defaults.window,
                                      "Default SEAM window M; 0 = the paper's 20, capped at the horizon")
                           ->capture_default_str());
  seam_flags.push_back(app.add_option("--seam-window-start", o.service.defaults.window_start,
                                      "Default first SEAM-guided row (0-based; rows before it are not guided)")
                           ->capture_default_str()
                           ->check(CLI::NonNegativeNumber));
  seam_flags.push_back(app.add_option("--seam-profile", seam_profile,
                                      "Default SEAM row profile by distance from the join: flat (the paper's), "
                                      "linear, cosine or exp")
                           ->capture_default_str()
                           ->check(CLI::IsMember({"flat", "linear", "cosine", "exp"})));
  seam_flags.push_back(app.add_option("--seam-taper", o.service.defaults.taper,
                                      "Default length in rows of the SEAM row profile (> 0 unless flat)")
                           ->capture_default_str());
  seam_flags.push_back(
      app.add_option("--seam-schedule", seam_schedule,
                     "Default SEAM time schedule: linear (the paper's lambda*(1-t)), quadratic or late")
          ->capture_default_str()
          ->check(CLI::IsMember({"linear", "quadratic", "late"})));
  seam_flags.push_back(app.add_option("--seam-late-steps", o.service.defaults.late_steps,
                                      "Final Euler steps the 'late' schedule guides (>= 1)")
                           ->capture_default_str());
  seam_flags.push_back(app.add_option("--seam-gate", o.service.defaults.gate,
                                      "Default SEAM disagreement gate in normalized action units; 0 = off")
                           ->capture_default_str()
                           ->check(CLI::NonNegativeNumber));
  app.add_option("--dims", o.service.defaults.dims,
                 "Default guided dims (SEAM, RTC) and scored dims (BID): all, a dim group, or 0,1,2")
      ->capture_default_str();
  app.add_option("--rtc-beta", o.service.defaults.beta, "Default RTC maximum guidance weight beta (> 0; the paper's 5)")
      ->capture_default_str();
  app.add_option("--rtc-schedule", rtc_schedule,
                 "Default RTC and BID prefix-weight schedule: exp, linear, ones or zeros")
      ->capture_default_str()
      ->check(CLI::IsMember({"exp", "linear", "ones", "zeros"}));
  app.add_option("--bid-candidates", o.service.defaults.num_candidates,
                 "Default BID candidates n, sampled as one batch (1 to 64)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option("--max-steps", o.service.defaults.max_num_steps, "Largest num_steps a request may ask for")
      ->capture_default_str();
  app.add_option("--drain-ms", drain_ms, "On SIGTERM, how long in-flight requests may take")->capture_default_str();
  app.add_flag(
      "--no-verify", [&o](int64_t) { o.engine.load.verify_checksums = false; }, "Skip the bundle's SHA-256 checks");
  app.add_option("--log-format", log_format, "text or json")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "json"}));
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error")->capture_default_str();
  app.add_option("--port-file", port_file, "Write the bound gRPC port here once serving (for scripts and tests)");
  CLI11_PARSE(app, argc, argv);
  if (model_flag->count() == 0 && repository_flag->count() == 0) {
    std::fprintf(stderr,
                 "seam-server: --model DIR or --model-repository DIR is required\nRun with --help for more "
                 "information.\n");
    return 106;  // CLI11's RequiredError exit code, as when --model was required on its own
  }
  o.max_message_bytes = max_message_mb << 20;
  o.service.defaults.row_profile = ParseVlsRowProfile(seam_profile, "--seam-profile").value();
  o.service.defaults.seam_schedule = ParseVlsTimeSchedule(seam_schedule, "--seam-schedule").value();
  if (default_method == "seam-paper") {
    // The paper's values, except for the SEAM flags the operator gave explicitly.
    ServiceDefaults given = o.service.defaults;
    o.service.defaults = PaperSeamDefaults(o.service.defaults);
    if (seam_flags[0]->count() > 0) o.service.defaults.lambda = given.lambda;
    if (seam_flags[1]->count() > 0) o.service.defaults.window = given.window;
    if (seam_flags[2]->count() > 0) o.service.defaults.window_start = given.window_start;
    if (seam_flags[3]->count() > 0) o.service.defaults.row_profile = given.row_profile;
    if (seam_flags[4]->count() > 0) o.service.defaults.taper = given.taper;
    if (seam_flags[5]->count() > 0) o.service.defaults.seam_schedule = given.seam_schedule;
    if (seam_flags[6]->count() > 0) o.service.defaults.late_steps = given.late_steps;
    if (seam_flags[7]->count() > 0) o.service.defaults.gate = given.gate;
    default_method = "seam";
  }
  o.service.defaults.method = GuidanceKindFromName(default_method).value_or(GuidanceKind::kSeam);
  o.service.defaults.schedule = ParsePrefixSchedule(rtc_schedule).value();
  ConfigureLogging(log_format, log_level);
  Result<std::string> token = LoadAuthToken(token_file);
  if (!token.ok()) {
    spdlog::error("startup failed: {}", token.status().ToString());
    return 1;
  }
  o.service.auth_token = std::move(token).value();

  // Signals are taken synchronously by this thread only; every thread started below
  // inherits the mask, so none of them is interrupted.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  // Before the first tensor op: ATen picks its kernels once, and the allocator settings
  // apply to what the model allocates from now on.
  spdlog::info("CPU: {}; ATen kernels: {}", DetectCpuFeatures().ToString(), ApplyCpuCapability().reason);
  spdlog::info("allocator: {}", ApplyAllocatorSettings(retain_freed));
  if (threads_flag->count() == 0 || blas_flag->count() == 0) {
    // The defaults follow the dtype the matmuls run in, which the manifest says unless
    // --compute-dtype does; a manifest that cannot be read fails in Start, with its message.
    std::string dtype = o.engine.load.compute_dtype;
    if (dtype.empty()) {
      Result<BundleManifest> manifest = ReadBundleManifest(FirstBundle(o));
      dtype = manifest.ok() ? manifest->dtype : "float32";
    }
    const ThreadSettings defaults =
        DefaultThreadsFor(dtype, static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
    if (threads_flag->count() == 0) threads.intra_op_threads = defaults.intra_op_threads;
    if (blas_flag->count() == 0) threads.blas_threads = defaults.blas_threads;
  }
  spdlog::info("threads: {}", ApplyThreadSettings(threads).ToString());
  Result<std::unique_ptr<SeamServer>> server = SeamServer::Start(o, LoadTorchPolicyEngine);
  if (!server.ok()) {
    spdlog::error("startup failed: {}", server.status().ToString());
    return 1;
  }
  if (!port_file.empty()) {
    std::ofstream(port_file) << (*server)->port() << "\n";
  }
  int received = 0;
  for (sigwait(&signals, &received); received == SIGHUP; sigwait(&signals, &received)) {
    spdlog::info("received SIGHUP; rescanning the model repository");
    (*server)->ReloadRepository();
  }
  spdlog::info("received {}; draining", received == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Drain(std::chrono::milliseconds(drain_ms));
  return 0;
}

}  // namespace
}  // namespace seam

int main(int argc, char** argv) { return seam::Run(argc, argv); }
