#include "server/repository/model_manager.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

namespace seam {
namespace {

namespace fs = std::filesystem;

constexpr auto kReloadWaitLimit = std::chrono::minutes(10);

double Mib(int64_t bytes) { return static_cast<double>(bytes) / (1 << 20); }

bool Routable(ModelVersionState state) {
  return state == ModelVersionState::kReady || state == ModelVersionState::kLoading;
}

Result<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

int64_t ModelManager::EstimateBundleBytes(const std::string& dir) {
  std::error_code error;
  int64_t total = 0;
  for (fs::recursive_directory_iterator it(dir, error), end; !error && it != end; it.increment(error)) {
    if (it->is_regular_file(error)) total += static_cast<int64_t>(it->file_size(error));
  }
  return total;
}

Result<std::unique_ptr<ModelManager>> ModelManager::Create(RepositoryOptions options, ModelManagerDeps deps) {
  if (!options.enabled()) return InvalidArgumentError("--model-repository: no directory given");
  if (!deps.models || !deps.make_engine)
    return InvalidArgumentError("ModelManager needs a table and an engine factory");
  Result<VersionPolicy> policy = ParseVersionPolicy(options.version_policy);
  if (!policy.ok()) return policy.status();
  if (options.max_model_memory_mb < 0) {
    return InvalidArgumentError(
        fmt::format("--max-model-memory-mb must be >= 0 (0 = no budget), got {}", options.max_model_memory_mb));
  }
  if (options.poll.count() < 0) {
    return InvalidArgumentError(fmt::format("--repository-poll-s must be >= 0, got {}", options.poll.count()));
  }
  return std::unique_ptr<ModelManager>(new ModelManager(std::move(options), *policy, std::move(deps)));
}

ModelManager::ModelManager(RepositoryOptions options, VersionPolicy policy, ModelManagerDeps deps)
    : options_(std::move(options)), policy_(std::move(policy)), deps_(std::move(deps)) {}

ModelManager::~ModelManager() { Stop(); }

void ModelManager::Stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

Status ModelManager::LoadInitial() {
  SEAM_RETURN_IF_ERROR(ScanRepository(options_.dir).status().WithContext("--model-repository"));
  ReloadReport report = Reconcile();
  if (!options_.default_model.empty()) {
    bool found = false;
    for (const ModelVersionInfo& info : deps_.models->List()) found = found || info.name == options_.default_model;
    if (!found) {
      return NotFoundError(
          fmt::format("--default-model '{}' is not a model in {}", options_.default_model, options_.dir));
    }
  }
  if (!deps_.models->AnyReady()) {
    std::string why;
    for (const std::string& p : report.problems) why += "\n  " + p;
    for (const std::string& s : report.skipped) why += "\n  skipped " + s;
    return FailedPreconditionError(fmt::format("no version in {} became ready ({} policy){}", options_.dir,
                                               policy_.ToString(), why.empty() ? " (no models found)" : why));
  }
  {
    std::lock_guard lock(mu_);
    last_report_ = report;
  }
  thread_ = std::thread([this] { ThreadLoop(); });
  return Status::Ok();
}

void ModelManager::RequestReload() {
  {
    std::lock_guard lock(mu_);
    reload_requested_ = true;
  }
  wake_.notify_all();
}

Result<ReloadReport> ModelManager::ReloadNow() {
  std::unique_lock lock(mu_);
  if (!thread_.joinable()) return UnavailableError("the repository has not been loaded yet");
  // A reconcile that started before this call may predate a change the caller just made:
  // wait for one that starts after it.
  const uint64_t target = reloads_started_ + 1;
  reload_requested_ = true;
  wake_.notify_all();
  if (!reloaded_.wait_for(lock, kReloadWaitLimit, [&] { return reloads_done_ >= target || stopping_; })) {
    return DeadlineExceededError("the repository is still reloading; see ListModels for its progress");
  }
  if (stopping_) return UnavailableError("the server is shutting down");
  return last_report_;
}

void ModelManager::ThreadLoop() {
  std::unique_lock lock(mu_);
  auto next_poll = std::chrono::steady_clock::now() + options_.poll;
  while (!stopping_) {
    if (!explicit_loads_.empty()) {
      const auto [key, path] = *explicit_loads_.begin();
      explicit_loads_.erase(explicit_loads_.begin());
      lock.unlock();
      (void)LoadVersion(key.first, key.second, path);
      ApplyLabels(nullptr);  // a label set while it loaded may point at it
      lock.lock();
      continue;
    }
    if (reload_requested_) {
      reload_requested_ = false;
      ++reloads_started_;
      lock.unlock();
      ReloadReport report = Reconcile();
      lock.lock();
      last_report_ = std::move(report);
      ++reloads_done_;
      reloaded_.notify_all();
      next_poll = std::chrono::steady_clock::now() + options_.poll;
      continue;
    }
    if (options_.poll.count() > 0) {
      if (wake_.wait_until(lock, next_poll) == std::cv_status::timeout) reload_requested_ = true;
    } else {
      wake_.wait(lock);
    }
  }
  reloaded_.notify_all();
}

std::string ModelManager::ManifestStamp(const std::string& path) const {
  std::error_code error;
  const fs::path manifest = fs::path(path) / "manifest.json";
  const auto time = fs::last_write_time(manifest, error);
  if (error) return "";
  const auto size = fs::file_size(manifest, error);
  return fmt::format("{}:{}", time.time_since_epoch().count(), error ? 0 : size);
}

Status ModelManager::CheckBudget(const std::string& name, int64_t version, int64_t estimate) const {
  const int64_t budget = budget_bytes();
  if (budget <= 0) return Status::Ok();
  int64_t in_use = deps_.models->EstimatedBytesInUse();
  // An explicit load lists the version as LOADING before it loads: do not count it twice.
  if (const auto self = deps_.models->Find(name, version); self && self->state == ModelVersionState::kLoading) {
    in_use -= self->estimated_bytes;
  }
  if (in_use + estimate <= budget) return Status::Ok();
  return ResourceExhaustedError(
      fmt::format("loading version {} of model '{}' needs about {:.1f} MiB (its files), and {:.1f} MiB of "
                  "--max-model-memory-mb {} are in use by the versions loaded or loading; unload one first",
                  version, name, Mib(estimate), Mib(in_use), options_.max_model_memory_mb));
}

std::string ModelManager::LoadVersion(const std::string& name, int64_t version, const std::string& path) {
  const Key key{name, version};
  const int64_t estimate = EstimateBundleBytes(path);
  auto fail = [&](const Status& status) {
    std::string message = status.ToString();
    spdlog::error("version {} of model '{}' ({}) failed to load: {}", version, name, path, message);
    deps_.models->SetFailed(name, version, message);
    std::lock_guard lock(mu_);
    failed_stamps_[key] = ManifestStamp(path);
    return message;
  };
  if (Status budget = CheckBudget(name, version, estimate); !budget.ok()) return fail(budget);
  deps_.models->SetLoading(name, version, path, estimate);
  spdlog::info("loading version {} of model '{}' from {} (~{:.1f} MiB of files)", version, name, path, Mib(estimate));
  const auto start = std::chrono::steady_clock::now();
  EngineConfig config = deps_.engine;
  config.model_dir = path;
  Result<std::unique_ptr<PolicyEngine>> engine = deps_.make_engine(config);
  if (!engine.ok()) return fail(engine.status());
  if (deps_.accept) {
    if (Status accepted = deps_.accept(**engine); !accepted.ok()) return fail(accepted);
  }
  if (Status warm = (*engine)->WarmUp(deps_.warmup_batch_sizes); !warm.ok()) return fail(warm.WithContext("warm-up"));
  {
    std::lock_guard lock(mu_);
    const auto it = overrides_.find(key);
    if (it != overrides_.end() && it->second == Override::kUnload) {
      spdlog::info("version {} of model '{}' was unloaded while it loaded; discarded", version, name);
      deps_.models->Unload(name, version);
      return "";
    }
    failed_stamps_.erase(key);
  }
  auto served = std::make_shared<ServedVersion>();
  served->name = name;
  served->version = version;
  served->path = path;
  served->estimated_bytes = estimate;
  served->engine = std::move(engine).value();
  served->on_release = [on_released = deps_.on_released](const ServedVersion& s) {
    spdlog::info("version {} of model '{}' unloaded: its last request finished, its memory is released", s.version,
                 s.name);
    if (on_released) on_released(s.name, s.version);
  };
  deps_.models->SetReady(std::move(served));
  spdlog::info("version {} of model '{}' ready in {:.1f} s", version, name,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return "";
}

ReloadReport ModelManager::Reconcile() {
  ReloadReport report;
  Result<RepositoryScan> scan = ScanRepository(options_.dir);
  if (!scan.ok()) {
    // A repository that vanished (an unmounted volume) must not unload what is serving.
    report.problems.push_back(scan.status().ToString());
    spdlog::error("repository scan failed, keeping what is loaded: {}", scan.status().ToString());
    return report;
  }
  report.skipped = scan->skipped;
  if (!options_.labels_file.empty()) {
    Result<std::string> text = ReadFile(options_.labels_file);
    Result<VersionLabels> labels = text.ok() ? ParseVersionLabels(*text, "--version-labels " + options_.labels_file)
                                             : Result<VersionLabels>(text.status().WithContext("--version-labels"));
    if (labels.ok()) {
      std::lock_guard lock(mu_);
      file_labels_ = std::move(labels).value();
    } else {
      report.problems.push_back(labels.status().ToString() + " (keeping the previous labels)");
      spdlog::warn("{} (keeping the previous labels)", labels.status().ToString());
    }
  }
  std::map<Key, Override> overrides;
  std::map<Key, std::string> failed_stamps;
  {
    std::lock_guard lock(mu_);
    overrides = overrides_;
    failed_stamps = failed_stamps_;
  }

  // What each model on disk should serve: the policy's choice, adjusted by explicit control.
  std::map<std::string, std::set<int64_t>> desired;
  for (const auto& [name, versions] : scan->models) {
    const VersionSelection selection = SelectVersions(versions, policy_);
    for (int64_t missing : selection.missing) {
      report.problems.push_back(fmt::format("model '{}': version {} of --version-policy {} is not in the repository",
                                            name, missing, policy_.ToString()));
    }
    std::set<int64_t>& want = desired[name];
    want.insert(selection.serve.begin(), selection.serve.end());
    for (const auto& [key, override] : overrides) {
      if (key.first != name) continue;
      const bool on_disk = std::binary_search(versions.begin(), versions.end(), key.second);
      if (override == Override::kLoad && on_disk) want.insert(key.second);
      if (override == Override::kUnload) want.erase(key.second);
    }
    for (int64_t version : want) {
      const std::optional<ModelVersionInfo> info = deps_.models->Find(name, version);
      if (info && Routable(info->state)) continue;
      const std::string& path = scan->paths.at(name).at(version);
      if (info && info->state == ModelVersionState::kFailed) {
        const auto stamp = failed_stamps.find({name, version});
        if (stamp != failed_stamps.end() && stamp->second == ManifestStamp(path)) continue;  // unchanged: no retry
      }
      const std::string failure = LoadVersion(name, version, path);
      if (!failure.empty()) report.problems.push_back(fmt::format("version {} of '{}': {}", version, name, failure));
    }
  }

  // Unload what is no longer wanted, keeping each model available.
  const std::vector<ModelVersionInfo> listed = deps_.models->List();
  for (const ModelVersionInfo& info : listed) {
    if (info.state == ModelVersionState::kUnloading) continue;
    const auto want = desired.find(info.name);
    if (want == desired.end()) {
      spdlog::info("model '{}' is gone from the repository: unloading version {}", info.name, info.version);
      deps_.models->Unload(info.name, info.version);
      continue;
    }
    if (want->second.count(info.version) != 0) continue;
    const auto override = overrides.find({info.name, info.version});
    if (override != overrides.end() && override->second == Override::kLoad) continue;
    if (info.state == ModelVersionState::kFailed) {
      deps_.models->Unload(info.name, info.version);  // forgets it
      continue;
    }
    const bool replacement_ready = std::any_of(listed.begin(), listed.end(), [&](const ModelVersionInfo& other) {
      return other.name == info.name && other.state == ModelVersionState::kReady &&
             want->second.count(other.version) != 0;
    });
    if (!replacement_ready) {
      report.problems.push_back(
          fmt::format("keeping version {} of '{}': no version the policy selects is ready", info.version, info.name));
      continue;
    }
    spdlog::info("unloading version {} of model '{}' (not selected by {}); in-flight requests finish first",
                 info.version, info.name, policy_.ToString());
    deps_.models->Unload(info.name, info.version);
  }
  ApplyLabels(&report);
  if (!options_.default_model.empty()) deps_.models->set_default_model(options_.default_model);
  for (const std::string& problem : report.problems) spdlog::warn("repository: {}", problem);
  return report;
}

void ModelManager::ApplyLabels(ReloadReport* report) {
  VersionLabels wanted;
  {
    std::lock_guard lock(mu_);
    wanted = file_labels_;
    for (const auto& [model, labels] : label_overrides_) {
      for (const auto& [label, version] : labels) {
        if (version == 0) {
          wanted[model].erase(label);
        } else {
          wanted[model][label] = version;
        }
      }
    }
  }
  VersionLabels applied;
  for (const auto& [model, labels] : wanted) {
    for (const auto& [label, version] : labels) {
      const std::optional<ModelVersionInfo> info = deps_.models->Find(model, version);
      if (info && Routable(info->state)) {
        applied[model][label] = version;
        continue;
      }
      const std::string problem = fmt::format(
          "label '{}' of model '{}' points at version {}, which is not served; dropped", label, model, version);
      if (report)
        report->problems.push_back(problem);
      else
        spdlog::warn("repository: {}", problem);
    }
  }
  deps_.models->SetLabels(std::move(applied));
}

Result<ModelVersionInfo> ModelManager::Load(const std::string& name, int64_t version) {
  if (!IsValidModelName(name)) return InvalidArgumentError(fmt::format("model_name '{}' is not a valid name", name));
  if (version < 0) return InvalidArgumentError(fmt::format("version must be >= 0, got {}", version));
  SEAM_ASSIGN_OR_RETURN(RepositoryScan scan, ScanRepository(options_.dir));
  const auto model = scan.models.find(name);
  if (model == scan.models.end() || model->second.empty()) {
    return NotFoundError(fmt::format("model_name '{}' is not in the repository {}", name, options_.dir));
  }
  if (version == 0) version = model->second.back();
  if (!std::binary_search(model->second.begin(), model->second.end(), version)) {
    return NotFoundError(fmt::format("model '{}' has no version {} in the repository (it has {})", name, version,
                                     fmt::join(model->second, ", ")));
  }
  const Key key{name, version};
  if (std::optional<ModelVersionInfo> info = deps_.models->Find(name, version); info && Routable(info->state)) {
    std::lock_guard lock(mu_);
    overrides_[key] = Override::kLoad;
    return *info;
  }
  const std::string& path = scan.paths.at(name).at(version);
  const int64_t estimate = EstimateBundleBytes(path);
  SEAM_RETURN_IF_ERROR(CheckBudget(name, version, estimate));
  {
    std::lock_guard lock(mu_);
    overrides_[key] = Override::kLoad;
    failed_stamps_.erase(key);
    explicit_loads_[key] = path;
    deps_.models->SetLoading(name, version, path, estimate);
  }
  wake_.notify_all();
  std::optional<ModelVersionInfo> info = deps_.models->Find(name, version);
  if (!info) return InternalError("the version vanished as it was queued");
  return *info;
}

Result<ModelVersionInfo> ModelManager::Unload(const std::string& name, int64_t version) {
  if (version <= 0) return InvalidArgumentError(fmt::format("version must be a positive version, got {}", version));
  std::optional<ModelVersionInfo> info = deps_.models->Find(name, version);
  if (!info) return NotFoundError(fmt::format("version {} of model '{}' is not loaded", version, name));
  if (info->state == ModelVersionState::kReady) {
    int ready = 0;
    for (const ModelVersionInfo& other : deps_.models->List()) {
      ready += other.name == name && other.state == ModelVersionState::kReady ? 1 : 0;
    }
    if (ready <= 1) {
      return FailedPreconditionError(
          fmt::format("version {} is the last ready version of model '{}'; load another version first", version, name));
    }
  }
  {
    std::lock_guard lock(mu_);
    overrides_[{name, version}] = Override::kUnload;
    explicit_loads_.erase({name, version});
  }
  deps_.models->Unload(name, version);
  spdlog::info("version {} of model '{}' unloaded by ModelControl; in-flight requests finish first", version, name);
  ApplyLabels(nullptr);
  info->state = ModelVersionState::kUnloading;
  return *info;
}

Status ModelManager::SetLabel(const std::string& name, const std::string& label, int64_t version) {
  if (!IsValidVersionLabel(label)) {
    return InvalidArgumentError(
        fmt::format("label '{}' must be 1-64 characters of [A-Za-z0-9._-] and not all digits", label));
  }
  if (version < 0) return InvalidArgumentError(fmt::format("version must be >= 0 (0 removes), got {}", version));
  if (version > 0) {
    const std::optional<ModelVersionInfo> info = deps_.models->Find(name, version);
    if (!info || !Routable(info->state)) {
      return FailedPreconditionError(fmt::format(
          "label '{}' cannot point at version {} of model '{}': it is not ready or loading", label, version, name));
    }
  }
  {
    std::lock_guard lock(mu_);
    label_overrides_[name][label] = version;
  }
  ApplyLabels(nullptr);
  return Status::Ok();
}

}  // namespace seam
