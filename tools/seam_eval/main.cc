// seam-eval: closed-loop evaluation of cross-chunk methods on the bifurcation suite,
// through a running seam-server.
//   seam-eval --target HOST:PORT --methods baseline,seam --episodes-per-task N --json FILE
//             [--model-name NAME] [--model-version N | --version-label L | --model-versions A,B]
// Progress goes to stderr, the summary tables to stdout, everything else to the JSON
// (schema: tools/seam_eval/eval_json.h; tables and plots: scripts/eval_report.py).
// Exit codes: 0 done, 2 bad usage or a server/model that cannot run the request,
// 3 an RPC or an episode failed.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "client/client_lib/policy_client.h"
#include "tools/sim/bifurcation_sim.h"
#include "tools/common/machine_info.h"
#include "tools/common/progress.h"
#include "tools/seam_eval/eval_json.h"
#include "tools/seam_eval/eval_summary.h"
#include "tools/seam_eval/method_spec.h"
#include "tools/seam_eval/rollout_runner.h"

namespace seam::eval {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitBadInput = 2;
constexpr int kExitRunFailed = 3;

constexpr char kMethodsHelp[] = R"(Methods (--methods, comma-separated; JSON keys are the specs as written):
  baseline                       the plain policy
  seam[:lambda=L,window=M,dims=D] SEAM; lambda in [0, 0.5], M >= 1, D = all, a dim group
                                 (position) or indices joined by '+' (0+1)
  rtc[:beta=B,schedule=S]        RTC with the true vector-Jacobian product; B > 0,
  rtc-nojac[:beta=B,schedule=S]  or without it; S = exp, linear, ones, zeros
  bid[:n=N,schedule=S]           best-of-N by backward coherence, N in [1, 64]
  act-te[:k=K]                   ACT temporal ensembling (client-side; a baseline query
                                 every step), K >= 0, default 0.01
  Parameters left out take the server's defaults. A token KEY=VALUE continues the method
  before it: "baseline,seam:lambda=0.05,dims=position,rtc:beta=5" is three methods.
Ablations (--ablations lambda-dims,window), SEAM only, with a baseline row each:
  lambda-dims  lambda in {0.05, 0.10, 0.15, 0.20} x dims in {all, position}, M = 20
  window       M in {2, 4, ..., 20}, lambda = 0.1, all dims
Paired seeds: episode e of task k starts from the same state and draws the same chunk
noise under every method (derived from --seed, the task and e).
Model versions (docs/model-repository.md): --model-name, --model-version or --version-label
pick what every request asks for. --model-versions 12,13 runs the whole method set (and the
ablations) once per version, with the same seeds, so the episodes pair across versions too;
rows are keyed "<method>@v<N>" (e.g. "seam@v13"), K and N are the first version's unless
given, and Extra / D-Cost are against each version's own baseline row. A reply from a version
other than the one named fails the run.)";

struct Flags {
  std::string target;
  std::string methods = "baseline,seam";
  int episodes_per_task = 10;
  std::string json_path;
  std::string tasks = "all";
  uint64_t seed = 0;
  int parallel = 2;
  int execute_steps = 0;
  int num_steps = 0;
  int delay = 0;
  std::string ablations;
  int ablation_episodes_per_task = 0;
  int deadline_ms = 30000;
  std::string trajectories = "all";
  std::string camera = "top-view";
  bool quiet = false;
  ModelSelector model;
  std::string model_versions;
};

int Fail(const std::string& message, int exit_code) {
  std::fprintf(stderr, "seam-eval: %s\n", message.c_str());
  return exit_code;
}

Result<std::vector<int>> ParseTasks(const std::string& text) {
  std::vector<int> indices;
  if (text == "all") {
    for (const sim::TaskSpec& task : sim::TaskSuite()) indices.push_back(task.index);
    return indices;
  }
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = text.find(',', start);
    const std::string token = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    Result<const sim::TaskSpec*> task = sim::FindTask(token);
    if (!task.ok()) return task.status().WithContext("--tasks '" + text + "'");
    for (int earlier : indices) {
      if (earlier == (*task)->index) {
        return InvalidArgumentError("--tasks '" + text + "': '" + token + "' is listed twice");
      }
    }
    indices.push_back((*task)->index);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return indices;
}

// The model must speak the simulator's state and actions.
Status CheckModelFitsSimulator(const seam::v1::ModelMetadata& metadata) {
  if (metadata.state_dim() != sim::kStateDim) {
    return FailedPreconditionError("the server's model '" + metadata.model_name() +
                                   "' takes state_dim = " + std::to_string(metadata.state_dim()) +
                                   ", but the simulator's state has " + std::to_string(sim::kStateDim) +
                                   " values (x, y, g, holding): serve a bifurcation bundle");
  }
  if (metadata.real_action_dim() != sim::kActionDim) {
    return FailedPreconditionError("the server's model '" + metadata.model_name() + "' has real_action_dim = " +
                                   std::to_string(metadata.real_action_dim()) + ", but the simulator takes " +
                                   std::to_string(sim::kActionDim) + " (dx, dy, dg): serve a bifurcation bundle");
  }
  return Status::Ok();
}

// The metadata of what `model` selects, checked to describe that version when it names one:
// a server that ignores the field would otherwise answer every version with its own.
Result<seam::v1::ModelMetadata> DescribeModel(PolicyClient& client, const ModelSelector& model,
                                              const std::string& target) {
  Result<seam::v1::ModelMetadata> metadata = client.GetMetadataFor(model);
  if (!metadata.ok()) {
    return metadata.status().WithContext("GetMetadata of " + DescribeModelSelector(model) + " from " + target);
  }
  if (model.model_version != 0 && metadata->version() != model.model_version) {
    return FailedPreconditionError("asked " + target + " for " + DescribeModelSelector(model) +
                                   ", but its metadata describes version " + std::to_string(metadata->version()) +
                                   (metadata->version() == 0 ? " (a server that does not name versions)" : ""));
  }
  return metadata;
}

int Run(int argc, char** argv) {
  CLI::App app{
      "seam-eval: closed-loop evaluation of cross-chunk methods on the bifurcation "
      "suite, through a running seam-server"};
  Flags flags;
  // The last of a repeated flag wins, so scripts/eval.sh's presets can be overridden.
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--target", flags.target, "seam-server address HOST:PORT")->required();
  app.add_option("--methods", flags.methods, "Methods to compare (grammar below)")->capture_default_str();
  app.add_option("--episodes-per-task", flags.episodes_per_task, "Episodes of each task per method")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--json", flags.json_path, "Write the full report here (schema: eval_json.h)");
  app.add_option("--tasks", flags.tasks, "all, or a list of tasks by label or name: T1,T3,reach_pillar")
      ->capture_default_str();
  app.add_option("--seed", flags.seed, "Run seed: every episode's simulator and noise seeds derive from it")
      ->capture_default_str();
  app.add_option("--parallel", flags.parallel,
                 "Episodes in flight at once, each with its own executor (the server queues them "
                 "for its workers)")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app.add_option("--execute-steps", flags.execute_steps, "K, actions executed per chunk; 0 = the model's default")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000));
  app.add_option("--num-steps", flags.num_steps, "N, Euler steps per chunk; 0 = the server's default")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000));
  app.add_option("--delay", flags.delay,
                 "d: asynchronous, delay-compensated execution (the next chunk is requested d "
                 "steps before the current one runs out); 0 = synchronous")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000));
  app.add_option("--ablations", flags.ablations, "lambda-dims, window, or both (comma-separated)");
  app.add_option("--ablation-episodes-per-task", flags.ablation_episodes_per_task,
                 "Episodes per task of the ablation rows; 0 = --episodes-per-task")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  app.add_option("--deadline-ms", flags.deadline_ms, "Deadline of each request")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600000));
  app.add_option("--trajectories", flags.trajectories,
                 "Whose episodes keep actions, positions and queries in the JSON: all, main "
                 "(the --methods rows), none")
      ->capture_default_str()
      ->check(CLI::IsMember({"all", "main", "none"}));
  app.add_option("--camera", flags.camera,
                 "What the model's first camera sees: top-view (the simulator's top-down picture, "
                 "sent as raw pixels at the model's image_size) or none (masked)")
      ->capture_default_str();
  app.add_option("--model-name", flags.model.model_name, "Model every request names (default: the server's default)");
  CLI::Option* model_version =
      app.add_option("--model-version", flags.model.model_version, "Version every request names; 0 = the newest ready")
          ->capture_default_str()
          ->check(CLI::NonNegativeNumber);
  CLI::Option* version_label =
      app.add_option("--version-label", flags.model.version_label, "An operator's label (stable, canary) instead")
          ->excludes(model_version);
  app.add_option("--model-versions", flags.model_versions,
                 "Run every method once per version, paired: 12,13 (rows keyed <method>@v<N>)")
      ->excludes(model_version)
      ->excludes(version_label);
  app.add_flag("--quiet", flags.quiet, "No progress line on stderr (the tables still go to stdout)");
  app.footer(kMethodsHelp);
  CLI11_PARSE(app, argc, argv);

  Result<std::vector<MethodSpec>> specs = ParseMethodList(flags.methods);
  if (!specs.ok()) return Fail(specs.status().ToString(), kExitBadInput);
  Result<std::vector<Ablation>> ablations = ParseAblationList(flags.ablations);
  if (!ablations.ok()) return Fail(ablations.status().ToString(), kExitBadInput);
  Result<CameraMode> camera = ParseCameraMode(flags.camera);
  if (!camera.ok()) return Fail(camera.status().ToString(), kExitBadInput);
  Result<std::vector<int>> tasks = ParseTasks(flags.tasks);
  if (!tasks.ok()) return Fail(tasks.status().ToString(), kExitBadInput);
  if (Status valid = ValidateModelSelector(flags.model); !valid.ok()) return Fail(valid.ToString(), kExitBadInput);
  std::vector<int64_t> versions;
  if (!flags.model_versions.empty()) {
    Result<std::vector<int64_t>> parsed = ParseModelVersions(flags.model_versions);
    if (!parsed.ok()) return Fail(parsed.status().ToString(), kExitBadInput);
    versions = *parsed;
  }
  const int ablation_episodes =
      flags.ablation_episodes_per_task > 0 ? flags.ablation_episodes_per_task : flags.episodes_per_task;
  // Fail before hours of rollouts, not after (appending leaves an earlier report intact
  // until this run has one to replace it with).
  if (!flags.json_path.empty() && !std::ofstream(flags.json_path, std::ios::app)) {
    return Fail("cannot write --json " + flags.json_path, kExitBadInput);
  }

  PolicyClientOptions client_options;
  client_options.targets = {flags.target};
  client_options.default_deadline = std::chrono::milliseconds(flags.deadline_ms);
  Result<std::unique_ptr<PolicyClient>> client = PolicyClient::Create(client_options);
  if (!client.ok()) return Fail(client.status().ToString(), kExitBadInput);
  // One model (as selected), or each version of --model-versions.
  std::vector<ModelSelector> selected = {flags.model};
  if (!versions.empty()) {
    selected.clear();
    for (int64_t version : versions) selected.push_back({flags.model.model_name, version, ""});
  }
  std::vector<std::pair<int64_t, seam::v1::ModelMetadata>> described;
  for (const ModelSelector& model : selected) {
    Result<seam::v1::ModelMetadata> m = DescribeModel(**client, model, flags.target);
    if (!m.ok()) {
      return Fail(m.status().ToString(),
                  m.status().code() == StatusCode::kFailedPrecondition ? kExitBadInput : kExitRunFailed);
    }
    if (Status fits = CheckModelFitsSimulator(*m); !fits.ok()) {
      return Fail(fits.WithContext(DescribeModelSelector(model)).ToString(), kExitBadInput);
    }
    // A camera the model cannot take is a usage error, found before any episode runs.
    if (Status view = ObservationFor(sim::Episode(sim::TaskSuite()[0], 0), *camera, *m).status(); !view.ok()) {
      return Fail(view.WithContext(DescribeModelSelector(model)).ToString(), kExitBadInput);
    }
    described.emplace_back(model.model_version, std::move(m).value());
  }
  const seam::v1::ModelMetadata* metadata = &described.front().second;
  Result<EvalPlan> plan =
      versions.empty() ? BuildEvalPlan(*specs, *ablations, flags.episodes_per_task, ablation_episodes, *metadata)
                       : BuildVersionedPlan(*specs, *ablations, flags.episodes_per_task, ablation_episodes, described);
  if (!plan.ok()) return Fail(plan.status().ToString(), kExitBadInput);

  RolloutOptions rollout;
  rollout.model = flags.model;
  rollout.execute_steps = flags.execute_steps;
  if (flags.num_steps > 0) rollout.num_steps = flags.num_steps;
  if (!versions.empty()) {
    // Paired versions run with one K and one N: the first version's defaults unless given,
    // so a difference between them is the checkpoints', not their settings'.
    rollout.execute_steps = flags.execute_steps > 0 ? flags.execute_steps : metadata->default_execute_steps();
    rollout.num_steps = flags.num_steps > 0 ? flags.num_steps : metadata->default_num_steps();
    for (const auto& [version, m] : described) {
      if (rollout.execute_steps > m.horizon()) {
        return Fail("K = " + std::to_string(rollout.execute_steps) + " exceeds version " + std::to_string(version) +
                        "'s horizon H = " + std::to_string(m.horizon()),
                    kExitBadInput);
      }
      if (m.default_execute_steps() != metadata->default_execute_steps() ||
          m.default_num_steps() != metadata->default_num_steps()) {
        std::fprintf(stderr,
                     "seam-eval: note: version %lld's defaults (K = %d, N = %d) differ from version %lld's; "
                     "every version runs K = %d, N = %d\n",
                     static_cast<long long>(version), m.default_execute_steps(), m.default_num_steps(),
                     static_cast<long long>(described.front().first), rollout.execute_steps, *rollout.num_steps);
      }
    }
  }
  rollout.delay_steps = flags.delay;
  rollout.camera = *camera;
  rollout.deadline = std::chrono::milliseconds(flags.deadline_ms);
  rollout.parallel = flags.parallel;
  const int execute_steps = flags.execute_steps > 0 ? flags.execute_steps : metadata->default_execute_steps();
  const int num_steps = flags.num_steps > 0 ? flags.num_steps : metadata->default_num_steps();

  for (const PlannedMethod& method : plan->methods) {
    if (flags.delay > 0 && method.spec.kind == MethodKind::kActTe) {
      std::fprintf(stderr,
                   "seam-eval: note: '%s' queries at every step, synchronously; --delay "
                   "does not apply to it\n",
                   method.spec.key.c_str());
    }
  }
  const std::vector<EpisodeJob> jobs = PlanJobs(*plan, *tasks, flags.seed);
  std::string versions_note;
  for (int64_t version : versions)
    versions_note += (versions_note.empty() ? ", versions " : ",") + std::to_string(version);
  if (versions.empty() && !flags.model.is_default())
    versions_note = ", asking for " + DescribeModelSelector(flags.model);
  std::fprintf(stderr,
               "seam-eval: %s (%s, version %s) at %s%s: %zu methods x %zu tasks, %zu episodes, "
               "K = %d, N = %d, d = %d, %d in flight\n",
               metadata->model_name().c_str(), metadata->model_config().c_str(), metadata->model_version().c_str(),
               flags.target.c_str(), versions_note.c_str(), plan->methods.size(), tasks->size(), jobs.size(),
               execute_steps, num_steps, flags.delay, flags.parallel);
  ProgressLine progress("seam-eval", static_cast<int>(jobs.size()));
  const auto started = std::chrono::steady_clock::now();
  // A terminal's line is redrawn in place; a log gets a new line per update, so it gets one
  // every 10 % rather than one per episode.
  const int percent_step = ::isatty(STDERR_FILENO) != 0 ? 1 : 10;
  int last_percent = -1;
  const ProgressCallback on_done = [&](int done, int total) {
    if (flags.quiet) return;
    const int percent = (total > 0 ? 100 * done / total : 100) / percent_step;
    if (percent == last_percent && done != total) return;
    last_percent = percent;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    char note[64];
    std::snprintf(note, sizeof(note), "%.2f episodes/s", elapsed > 0 ? done / elapsed : 0.0);
    progress.Update(done, note);
  };
  Result<std::vector<EpisodeRecord>> episodes = RunRollouts(client->get(), *metadata, *plan, jobs, rollout, on_done);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (!flags.quiet) progress.Finish();
  if (!episodes.ok()) return Fail(episodes.status().ToString(), kExitRunFailed);

  std::vector<MethodSummary> summaries;
  for (size_t m = 0; m < plan->methods.size(); ++m) {
    const PlannedMethod& method = plan->methods[m];
    std::vector<const EpisodeRecord*> mine;
    for (const EpisodeRecord& episode : *episodes) {
      if (episode.job.method == m) mine.push_back(&episode);
    }
    summaries.push_back(
        SummarizeMethod(method.spec.key, ServerGuidanceMethod(method.spec.kind), mine, *tasks, execute_steps));
  }
  FillRelativeTimingPerVersion(summaries, *plan);

  if (!flags.json_path.empty()) {
    RunInfo info;
    info.target = flags.target;
    info.metadata = *metadata;
    info.seed = flags.seed;
    info.execute_steps = execute_steps;
    info.num_steps = num_steps;
    info.delay_steps = flags.delay;
    info.camera = std::string(CameraModeName(rollout.camera));
    info.parallel = flags.parallel;
    info.episodes_per_task = flags.episodes_per_task;
    info.ablation_episodes_per_task = ablations->empty() ? 0 : ablation_episodes;
    info.ablations = *ablations;
    info.task_indices = *tasks;
    info.deadline_ms = flags.deadline_ms;
    info.trajectories = flags.trajectories == "all"    ? TrajectoryDetail::kAll
                        : flags.trajectories == "main" ? TrajectoryDetail::kMain
                                                       : TrajectoryDetail::kNone;
    info.date = UtcNowIso8601();
    info.machine = ReadMachineInfo();
    info.wall_s = wall_s;
    info.model = flags.model;
    info.model_versions = versions;
    std::ofstream json_out(flags.json_path, std::ios::trunc);
    json_out << EvalToJson(info, *plan, summaries, *episodes)
                    .dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
             << "\n";
    json_out.close();
    if (!json_out) return Fail("writing --json " + flags.json_path + " failed", kExitRunFailed);
  }

  char rate[32];
  std::snprintf(rate, sizeof(rate), "%.2f", wall_s > 0 ? static_cast<double>(episodes->size()) / wall_s : 0.0);
  std::cout << "Closed loop on " << metadata->model_name() << ", K = " << execute_steps << ", N = " << num_steps
            << ", d = " << flags.delay << ", " << episodes->size() << " episodes in " << FormatDuration(wall_s) << " ("
            << rate << " episodes/s); timing columns are ms, medians over queries\n\n"
            << FormatMainTable(summaries) << "\nSuccess per task (%)\n"
            << FormatPerTaskTable(summaries);
  if (!flags.json_path.empty()) std::cout << "\nJSON: " << flags.json_path << "\n";
  return kExitOk;
}

}  // namespace
}  // namespace seam::eval

int main(int argc, char** argv) { return seam::eval::Run(argc, argv); }
