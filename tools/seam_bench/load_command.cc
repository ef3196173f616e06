#include "tools/seam_bench/load_command.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <memory>

#include "client/client_lib/policy_client.h"
#include "tools/common/machine_info.h"
#include "tools/common/progress.h"
#include "common/host_port.h"
#include "tools/seam_bench/load_generator.h"
#include "tools/seam_bench/load_report.h"

namespace seam::load {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitRunFailed = 1;
constexpr int kExitBadUsage = 2;

constexpr char kLoadFooter[] = R"(Virtual robots: each of C robots (one thread, one request in flight) sends three
image-size x image-size RGB images (one per camera the model lists, up to 3), the state and
the prompt, then executes K actions (sleeping K / control-hz seconds when --control-hz > 0)
and sends the next chunk's request with the previous chunk: its rows [K:] as previous_tail
(--mode tail, stateless, any replica) or {session_id, chunk_id, executed_actions = K}
(--mode session; one replica, or affinity between replicas). Each request's method is drawn
from --mix with the robot's own RNG (from --seed). Per level: --warmup requests per robot
are left out, then the measured window runs --duration seconds or --requests requests.
Latency is client-observed (ms); percentiles interpolate linearly between ranks, over OK
requests. --protocol openpi sends the same requests over seam-server's openpi WebSocket
endpoint (--openpi-target; ws://HOST:PORT/?execute=K, one connection per robot and level;
the connection is the session, so --mode does not apply); the metadata still comes over
gRPC from --target, and the server's timing is openpi's infer_ms only. $SEAM_AUTH_TOKEN, when
set, is sent as gRPC's bearer token and openpi's Api-Key.
Model versions (gRPC, docs/model-repository.md): --model-name and --model-version name the
model every request asks for; --version-mix 12=0.9,13=0.1 instead draws each request's
version with those weights (positive, normalized; reproducible from --seed, and the method
and noise draws stay those of a run without it; needs --mode tail). The report then breaks
each level down by the version that answered (InferResponse.model_version; a failed request
by the version it named), and the table gets a row per level and version.
Defaults: images at the model's image_size, and its first example prompt (the task labels
its bundle lists in ModelMetadata.example_prompts; "do the task" when it lists none).
Failed requests are counted by status code, and the first message of each code goes to
stderr after the table.
Exit codes: 0 done, 1 server unreachable / run or output failed / every request failed,
2 bad usage.)";

int Fail(const std::string& message, int exit_code) {
  std::fprintf(stderr, "seam-bench load: %s\n", message.c_str());
  return exit_code;
}

std::string JoinTargets(const std::vector<std::string>& targets) {
  std::string out;
  for (const std::string& t : targets) out += (out.empty() ? "" : ",") + t;
  return out;
}

bool Writable(const std::string& path) { return path.empty() || static_cast<bool>(std::ofstream(path, std::ios::app)); }

Status WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::trunc);
  out << text;
  out.close();
  if (!out) return InternalError("cannot write " + path);
  return Status::Ok();
}

// A progress line per level: measured requests (or seconds, by duration) out of the total.
class LevelProgressLine {
 public:
  LevelProgressLine(const LoadOptions& options, bool quiet) : options_(options), quiet_(quiet) {}

  void Update(const LevelProgress& p) {
    if (quiet_) return;
    if (!line_ || p.level_index != level_) {
      Finish();
      level_ = p.level_index;
      const int total = options_.requests_per_level > 0
                            ? static_cast<int>(std::min<int64_t>(options_.requests_per_level, 1 << 30))
                            : std::max(1, static_cast<int>(std::ceil(options_.duration_s)));
      char label[96];
      std::snprintf(label, sizeof(label), "load %zu/%zu c=%d", static_cast<size_t>(p.level_index) + 1,
                    options_.concurrency.size(), p.concurrency);
      line_ = std::make_unique<ProgressLine>(label, total);
      last_print_ = std::chrono::steady_clock::time_point{};
    }
    // A terminal's line is redrawn in place; a log gets a line every few seconds.
    const auto now = std::chrono::steady_clock::now();
    const auto every = interactive_ ? std::chrono::milliseconds(250) : std::chrono::milliseconds(5000);
    if (now - last_print_ < every) return;
    last_print_ = now;
    char note[160];
    if (p.warming_up) {
      std::snprintf(note, sizeof(note), "warm-up %lld/%lld", static_cast<long long>(p.warmup_done),
                    static_cast<long long>(options_.warmup) * p.concurrency);
    } else {
      std::snprintf(note, sizeof(note), "%lld ok, %lld errors, %.1f req/s", static_cast<long long>(p.ok),
                    static_cast<long long>(p.errors),
                    p.measured_s > 0 ? static_cast<double>(p.ok) / p.measured_s : 0.0);
    }
    const int done = options_.requests_per_level > 0 ? static_cast<int>(p.measured_done)
                                                     : static_cast<int>(std::min(p.measured_s, options_.duration_s));
    line_->Update(p.warming_up ? 0 : done, note);
  }

  void Finish() {
    if (line_) line_->Finish();
    line_.reset();
  }

 private:
  const LoadOptions& options_;
  const bool quiet_;
  const bool interactive_ = ::isatty(STDERR_FILENO) != 0;
  std::unique_ptr<ProgressLine> line_;
  int level_ = -1;
  std::chrono::steady_clock::time_point last_print_;
};

// Why the metadata of `model` could not be had: the targets, the model when one is named,
// and the gRPC error.
std::string UnreachableMessage(const std::string& targets, const ModelSelector& model, const Status& error) {
  std::string out = "cannot reach seam-server at " + targets;
  if (!model.is_default()) out += " for " + DescribeModelSelector(model);
  return out + ": " + error.ToString();
}

// ", version 12" / ", versions 12=0.9,13=0.1" for the start line; "" when none is named.
std::string VersionsNote(const LoadOptions& options) {
  if (!options.version_mix.empty()) return ", versions " + VersionMixString(options.version_mix);
  if (options.model.model_version != 0) return ", version " + std::to_string(options.model.model_version);
  return "";
}

}  // namespace

CLI::App* AddLoadCommand(CLI::App& app, LoadFlags& flags) {
  CLI::App* load =
      app.add_subcommand("load", "Load test a running seam-server with virtual robots over concurrency levels");
  load->add_option("--target", flags.targets,
                   "seam-server HOST:PORT; repeat or comma-separate for several replicas (round-robin)")
      ->required()
      ->delimiter(',');
  load->add_option("--concurrency", flags.concurrency, "Concurrency levels (robots), e.g. 1,2,4,8,16")
      ->capture_default_str();
  auto* duration = load->add_option("--duration", flags.duration_s, "Measured seconds per level")
                       ->capture_default_str()
                       ->check(CLI::PositiveNumber);
  load->add_option("--requests", flags.requests,
                   "Measured requests per level, all robots together (instead of --duration)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40))
      ->excludes(duration);
  load->add_option("--warmup", flags.warmup, "Warm-up requests per robot and level, left out of the figures")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  load->add_option("--json", flags.json_path, "Write the report as JSON (scripts/load_report.py reads it)");
  load->add_option("--csv", flags.csv_path, "Write one CSV row per level");
  load->add_option("--control-hz", flags.control_hz,
                   "Control rate: a robot sends its next request K/HZ s after a reply; 0 = as fast as possible")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  load->add_option("--execute-steps", flags.execute_steps,
                   "K, actions executed per chunk; 0 = the model's default_execute_steps")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  load->add_option("--mix", flags.mix,
                   "Methods as fractions summing to 1: baseline, seam, rtc, rtc-nojac, bid "
                   "(e.g. seam=0.5,baseline=0.5)")
      ->capture_default_str();
  load->add_option("--mode", flags.mode, "How robots send the previous chunk: tail or session")
      ->capture_default_str()
      ->check(CLI::IsMember({"session", "tail"}));
  load->add_option("--deadline-ms", flags.deadline_ms, "Deadline of each request")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600000));
  load->add_option("--retries", flags.retries,
                   "Client retries on UNAVAILABLE (0: every UNAVAILABLE is counted as the server sent it)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  load->add_option("--seed", flags.seed, "Seeds each robot's method draws and noise seeds")->capture_default_str();
  load->add_option("--image-size", flags.image_size, "Width and height of the raw RGB images; 0 = the model's")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  load->add_option("--prompt", flags.prompt,
                   "Task instruction sent with every observation (default: the model's first example prompt)");
  load->add_option("--protocol", flags.protocol,
                   "Transport of the Infer requests: grpc (--target) or openpi (--openpi-target)")
      ->capture_default_str()
      ->check(CLI::IsMember({"grpc", "openpi"}));
  load->add_option("--openpi-target", flags.openpi_target,
                   "HOST:PORT of seam-server's --openpi-listen, for --protocol openpi");
  load->add_option("--openpi-batch", flags.openpi_batch,
                   "Rows per openpi frame: each connection sends {\"batch\": [...]} frames of this many rows")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  load->add_option("--model-name", flags.model_name, "Model every request names (default: the server's default)");
  auto* model_version = load->add_option("--model-version", flags.model_version,
                                         "Version every request names (default 0: the newest ready one)")
                            ->check(CLI::Range(int64_t{0}, INT64_MAX));
  load->add_option("--version-mix", flags.version_mix,
                   "Versions drawn per request with these weights, e.g. 12=0.9,13=0.1 (gRPC, --mode tail)")
      ->excludes(model_version);
  load->add_flag("--quiet", flags.quiet, "No progress line on stderr");
  load->footer(kLoadFooter);
  return load;
}

int RunLoadCommand(const LoadFlags& flags) {
  LoadOptions options;
  Result<std::vector<int>> levels = ParseConcurrencyList(flags.concurrency);
  if (!levels.ok()) return Fail(levels.status().ToString(), kExitBadUsage);
  options.concurrency = *levels;
  Result<std::vector<MixEntry>> mix = ParseMix(flags.mix);
  if (!mix.ok()) return Fail(mix.status().ToString(), kExitBadUsage);
  options.mix = *mix;
  if (!flags.version_mix.empty()) {
    Result<std::vector<VersionWeight>> versions = ParseVersionMix(flags.version_mix);
    if (!versions.ok()) return Fail(versions.status().ToString(), kExitBadUsage);
    options.version_mix = *versions;
  }
  options.model.model_name = flags.model_name;
  options.model.model_version = flags.model_version;
  Result<ChainMode> mode = ParseChainMode(flags.mode);
  if (!mode.ok()) return Fail(mode.status().ToString(), kExitBadUsage);
  options.mode = *mode;
  options.duration_s = flags.duration_s;
  options.requests_per_level = flags.requests;
  options.warmup = flags.warmup;
  options.control_hz = flags.control_hz;
  options.execute_steps = flags.execute_steps;
  options.deadline = std::chrono::milliseconds(flags.deadline_ms);
  options.seed = flags.seed;
  options.image_size = flags.image_size;
  options.prompt = flags.prompt;
  Result<LoadProtocol> protocol = ParseLoadProtocol(flags.protocol);
  if (!protocol.ok()) return Fail(protocol.status().ToString(), kExitBadUsage);
  options.protocol = *protocol;
  options.openpi_target = flags.openpi_target;
  options.openpi_batch = flags.openpi_batch;
  if (flags.openpi_batch > 1 && options.protocol != LoadProtocol::kOpenpi) {
    return Fail("--openpi-batch is for --protocol openpi", kExitBadUsage);
  }
  if (options.protocol == LoadProtocol::kOpenpi) {
    if (flags.openpi_target.empty()) {
      return Fail("--protocol openpi needs --openpi-target HOST:PORT (seam-server's --openpi-listen)", kExitBadUsage);
    }
    if (Status s = SplitHostPort(flags.openpi_target, "--openpi-target '" + flags.openpi_target + "'").status();
        !s.ok()) {
      return Fail(s.ToString(), kExitBadUsage);
    }
  } else if (!flags.openpi_target.empty()) {
    return Fail("--openpi-target is for --protocol openpi", kExitBadUsage);
  }
  if (Status s = ValidateModelOptions(options); !s.ok()) return Fail(s.ToString(), kExitBadUsage);
  // A token in a flag's value would show in `ps`; the environment does not.
  if (const char* token = std::getenv("SEAM_AUTH_TOKEN"); token != nullptr) options.openpi_api_key = token;
  for (const std::string& path : {flags.json_path, flags.csv_path}) {
    if (!Writable(path)) return Fail("cannot write " + path, kExitRunFailed);
  }

  PolicyClientOptions client_options;
  client_options.targets = flags.targets;
  client_options.default_deadline = options.deadline;
  client_options.retry.max_retries = flags.retries;
  client_options.auth_token = options.openpi_api_key;
  Result<std::unique_ptr<PolicyClient>> client = PolicyClient::Create(client_options);
  if (!client.ok()) return Fail(client.status().ToString(), kExitBadUsage);
  const std::string targets = JoinTargets(flags.targets);
  const auto metadata_deadline = std::min(options.deadline, std::chrono::milliseconds(10000));
  // The requests are built from the first version's metadata; the mix's other versions
  // must take them too (and offer the --mix methods).
  std::vector<ModelSelector> described = {options.model};
  if (!options.version_mix.empty()) {
    described.clear();
    for (const VersionWeight& e : options.version_mix) described.push_back({options.model.model_name, e.version, ""});
  }
  std::vector<seam::v1::ModelMetadata> described_metadata;
  for (const ModelSelector& model : described) {
    Result<seam::v1::ModelMetadata> m = (*client)->GetMetadataFor(model, metadata_deadline);
    if (!m.ok()) return Fail(UnreachableMessage(targets, model, m.status()), kExitRunFailed);
    if (Status valid = ValidateLoadOptions(options, *m); !valid.ok()) {
      return Fail(valid.ToString(), kExitBadUsage);
    }
    if (!described_metadata.empty()) {
      if (Status same = CheckSameRequestShape(described_metadata.front(), described.front().model_version, *m,
                                              model.model_version);
          !same.ok()) {
        return Fail(same.ToString(), kExitBadUsage);
      }
    }
    described_metadata.push_back(std::move(m).value());
  }
  const seam::v1::ModelMetadata* metadata = &described_metadata.front();
  if (options.mode == ChainMode::kSession && flags.targets.size() > 1) {
    std::fprintf(stderr,
                 "seam-bench load: note: --mode session with %zu targets: a session lives on one "
                 "replica, so requests round-robined to another get NOT_FOUND (use --mode tail)\n",
                 flags.targets.size());
  }
  const std::string per_level = options.requests_per_level > 0
                                    ? std::to_string(options.requests_per_level) + " requests"
                                    : FormatDuration(options.duration_s);
  char rate[64] = "as fast as possible";
  if (options.control_hz > 0) std::snprintf(rate, sizeof(rate), "%g Hz", options.control_hz);
  const bool openpi = options.protocol == LoadProtocol::kOpenpi;
  const std::string where = openpi ? "ws://" + options.openpi_target : targets;
  const std::string chaining =
      openpi ? "openpi (the connection is the session)" : "gRPC, mode " + std::string(ChainModeName(options.mode));
  std::fprintf(stderr,
               "seam-bench load: %s (%s) at %s: concurrency %s, %s per level, %d warm-up per robot, "
               "%s, mix %s, K = %d, %s%s; %dx%d images, prompt \"%s\"\n",
               metadata->model_name().c_str(), metadata->model_config().c_str(), where.c_str(),
               flags.concurrency.c_str(), per_level.c_str(), options.warmup, chaining.c_str(),
               MixString(options.mix).c_str(), EffectiveExecuteSteps(options, *metadata), rate,
               VersionsNote(options).c_str(), EffectiveImageSize(options, *metadata),
               EffectiveImageSize(options, *metadata), EffectivePrompt(options, *metadata).c_str());

  LevelProgressLine progress(options, flags.quiet);
  RunHooks hooks;
  hooks.progress = [&](const LevelProgress& p) { progress.Update(p); };
  Result<std::vector<LevelStats>> stats = RunLoad(**client, *metadata, options, hooks);
  progress.Finish();
  if (!stats.ok()) return Fail(stats.status().ToString(), kExitRunFailed);

  std::printf("\n%s", LevelsTable(*stats).c_str());
  std::fflush(stdout);
  if (const std::string why = FirstErrorsText(*stats); !why.empty()) {
    std::fprintf(stderr, "seam-bench load: failed requests, the first message of each status code:\n%s", why.c_str());
  }
  if (!flags.json_path.empty()) {
    nlohmann::ordered_json model = ModelJson(*metadata);
    if (!options.version_mix.empty()) {
      // Each version's own block: their weights (hash) and defaults may differ.
      nlohmann::ordered_json versions = nlohmann::ordered_json::object();
      for (size_t i = 0; i < described.size(); ++i) {
        versions[std::to_string(described[i].model_version)] = ModelJson(described_metadata[i]);
      }
      model["versions"] = std::move(versions);
    }
    const nlohmann::ordered_json report = LoadReportJson(*stats, SettingsJson(options, *metadata, flags.targets), model,
                                                         ReadMachineInfo(), UtcNowIso8601());
    if (Status s = WriteFile(flags.json_path, report.dump(2) + "\n"); !s.ok()) {
      return Fail(s.ToString(), kExitRunFailed);
    }
    std::fprintf(stderr, "seam-bench load: wrote %s\n", flags.json_path.c_str());
  }
  if (!flags.csv_path.empty()) {
    if (Status s = WriteFile(flags.csv_path, LevelsCsv(*stats)); !s.ok()) {
      return Fail(s.ToString(), kExitRunFailed);
    }
    std::fprintf(stderr, "seam-bench load: wrote %s\n", flags.csv_path.c_str());
  }
  if (EveryRequestFailed(*stats)) return Fail("every request failed (see the messages above)", kExitRunFailed);
  return kExitOk;
}

}  // namespace seam::load
