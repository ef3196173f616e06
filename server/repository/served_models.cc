#include "server/repository/served_models.h"

#include <algorithm>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace seam {

const char* ModelVersionStateName(ModelVersionState state) {
  switch (state) {
    case ModelVersionState::kLoading: return "loading";
    case ModelVersionState::kReady: return "ready";
    case ModelVersionState::kFailed: return "failed";
    case ModelVersionState::kUnloading: return "unloading";
  }
  return "failed";
}

ServedVersion::~ServedVersion() {
  // The engine goes first, so that whoever is told "released" can count its memory free.
  engine.reset();
  if (on_release) on_release(*this);
}

void ServedModels::PruneLocked() {
  for (auto model = models_.begin(); model != models_.end();) {
    auto& versions = model->second.versions;
    for (auto it = versions.begin(); it != versions.end();) {
      const bool released = it->second.state == ModelVersionState::kUnloading && it->second.held.expired();
      it = released ? versions.erase(it) : std::next(it);
    }
    model = versions.empty() ? models_.erase(model) : std::next(model);
  }
}

std::string ServedModels::DefaultModelLocked() const {
  if (!default_model_.empty()) return default_model_;
  return models_.empty() ? std::string() : models_.begin()->first;
}

std::string ServedModels::DefaultModel() const {
  std::shared_lock lock(mu_);
  return DefaultModelLocked();
}

namespace {

std::string ReadyVersionsText(const std::map<int64_t, ModelVersionState>& states) {
  std::string text;
  for (const auto& [version, state] : states) {
    if (state != ModelVersionState::kReady) continue;
    text += fmt::format("{}{}", text.empty() ? "" : ", ", version);
  }
  return text.empty() ? "none ready" : "ready: " + text;
}

}  // namespace

Result<ServedModels::Handle> ServedModels::RouteLocked(const std::string& name, const Model& model,
                                                       int64_t version) const {
  std::map<int64_t, ModelVersionState> states;
  for (const auto& [v, entry] : model.versions) states.emplace(v, entry.state);
  if (version == 0) {
    for (auto it = model.versions.rbegin(); it != model.versions.rend(); ++it) {
      if (it->second.state == ModelVersionState::kReady) return it->second.ready;
    }
    return UnavailableError(
        fmt::format("model '{}' has no ready version yet ({}); retry shortly", name, ReadyVersionsText(states)));
  }
  const auto it = model.versions.find(version);
  if (it == model.versions.end()) {
    return NotFoundError(fmt::format("model '{}' has no version {} ({})", name, version, ReadyVersionsText(states)));
  }
  switch (it->second.state) {
    case ModelVersionState::kReady: return it->second.ready;
    case ModelVersionState::kLoading:
      return UnavailableError(fmt::format("version {} of model '{}' is still loading; retry shortly", version, name));
    case ModelVersionState::kFailed:
      return NotFoundError(
          fmt::format("version {} of model '{}' failed to load: {}", version, name, it->second.message));
    case ModelVersionState::kUnloading:
      return FailedPreconditionError(
          fmt::format("version {} of model '{}' is being unloaded ({})", version, name, ReadyVersionsText(states)));
  }
  return InternalError("unreachable model state");
}

Result<ServedModels::Handle> ServedModels::Resolve(const VersionSelector& selector) const {
  if (selector.version != 0 && !selector.label.empty()) {
    return InvalidArgumentError("model_version and version_label are exclusive; name one of them");
  }
  if (selector.version < 0) {
    return InvalidArgumentError(fmt::format("model_version must be positive, got {}", selector.version));
  }
  std::shared_lock lock(mu_);
  const std::string name = selector.name.empty() ? DefaultModelLocked() : selector.name;
  const auto model = models_.find(name);
  if (model == models_.end()) {
    std::string served;
    for (const auto& [n, m] : models_) served += fmt::format("{}'{}'", served.empty() ? "" : ", ", n);
    if (selector.name.empty()) return UnavailableError("no model is loaded yet; retry shortly");
    return NotFoundError(
        fmt::format("model_name '{}' is not served here (served: {})", name, served.empty() ? "none" : served));
  }
  int64_t version = selector.version;
  if (!selector.label.empty()) {
    const auto labels = labels_.find(name);
    const auto label = labels == labels_.end() ? std::map<std::string, int64_t>::const_iterator{}
                                               : labels->second.find(selector.label);
    if (labels == labels_.end() || label == labels->second.end()) {
      std::string known;
      if (labels != labels_.end()) {
        for (const auto& [l, v] : labels->second) known += fmt::format("{}{}={}", known.empty() ? "" : ", ", l, v);
      }
      return NotFoundError(fmt::format("model '{}' has no version_label '{}' (labels: {})", name, selector.label,
                                       known.empty() ? "none" : known));
    }
    version = label->second;
  }
  return RouteLocked(name, model->second, version);
}

Result<ServedModels::Handle> ServedModels::ResolvePinned(const std::string& name, int64_t version) const {
  std::shared_lock lock(mu_);
  const auto model = models_.find(name);
  if (model != models_.end()) {
    const auto it = model->second.versions.find(version);
    if (it != model->second.versions.end() && it->second.state == ModelVersionState::kReady) return it->second.ready;
  }
  return FailedPreconditionError(fmt::format(
      "the session is pinned to version {} of model '{}', which is no longer served; end the session and start "
      "a new one, or name model_version",
      version, name));
}

void ServedModels::SetLoading(const std::string& name, int64_t version, const std::string& path,
                              int64_t estimated_bytes) {
  {
    std::unique_lock lock(mu_);
    PruneLocked();
    Entry& entry = models_[name].versions[version];
    entry = Entry{};
    entry.state = ModelVersionState::kLoading;
    entry.path = path;
    entry.estimated_bytes = estimated_bytes;
  }
  Notify();
}

void ServedModels::SetReady(std::shared_ptr<ServedVersion> served) {
  {
    std::unique_lock lock(mu_);
    Model& model = models_[served->name];
    Entry& entry = model.versions[served->version];
    entry.state = ModelVersionState::kReady;
    entry.message.clear();
    entry.path = served->path;
    entry.estimated_bytes = served->estimated_bytes;
    entry.held.reset();
    entry.ready = std::move(served);
    model.ever_ready = true;
  }
  Notify();
}

void ServedModels::SetFailed(const std::string& name, int64_t version, const std::string& message) {
  {
    std::unique_lock lock(mu_);
    Entry& entry = models_[name].versions[version];
    entry.state = ModelVersionState::kFailed;
    entry.message = message;
    entry.ready.reset();
  }
  Notify();
}

void ServedModels::Unload(const std::string& name, int64_t version) {
  Handle released;  // dropped after the lock: the engine may be destroyed here
  {
    std::unique_lock lock(mu_);
    const auto model = models_.find(name);
    if (model == models_.end()) return;
    const auto it = model->second.versions.find(version);
    if (it == model->second.versions.end()) return;
    Entry& entry = it->second;
    if (entry.state == ModelVersionState::kReady) {
      entry.state = ModelVersionState::kUnloading;
      entry.held = entry.ready;
      released = std::move(entry.ready);
    } else if (entry.state != ModelVersionState::kUnloading) {
      model->second.versions.erase(it);
    }
    PruneLocked();
  }
  released.reset();
  Notify();
}

void ServedModels::SetLabels(VersionLabels labels) {
  {
    std::unique_lock lock(mu_);
    labels_ = std::move(labels);
  }
  Notify();
}

void ServedModels::set_default_model(std::string name) {
  std::unique_lock lock(mu_);
  default_model_ = std::move(name);
}

void ServedModels::set_on_change(std::function<void()> on_change) { on_change_ = std::move(on_change); }

void ServedModels::Notify() const {
  if (on_change_) on_change_();
}

std::vector<ModelVersionInfo> ServedModels::List() const {
  std::shared_lock lock(mu_);
  const std::string default_model = DefaultModelLocked();
  std::vector<ModelVersionInfo> out;
  for (const auto& [name, model] : models_) {
    const auto labels = labels_.find(name);
    for (const auto& [version, entry] : model.versions) {
      // An unloading version whose last request has finished is gone: its memory is free.
      if (entry.state == ModelVersionState::kUnloading && entry.held.expired()) continue;
      ModelVersionInfo info;
      info.name = name;
      info.version = version;
      info.state = entry.state;
      info.message = entry.message;
      info.estimated_bytes = entry.estimated_bytes;
      info.path = entry.path;
      info.is_default = name == default_model;
      if (labels != labels_.end()) {
        for (const auto& [label, v] : labels->second) {
          if (v == version) info.labels.push_back(label);
        }
      }
      out.push_back(std::move(info));
    }
  }
  return out;
}

std::optional<ModelVersionInfo> ServedModels::Find(const std::string& name, int64_t version) const {
  for (ModelVersionInfo& info : List()) {
    if (info.name == name && info.version == version) return std::move(info);
  }
  return std::nullopt;
}

bool ServedModels::AnyReady() const {
  std::shared_lock lock(mu_);
  for (const auto& [name, model] : models_) {
    for (const auto& [version, entry] : model.versions) {
      if (entry.state == ModelVersionState::kReady) return true;
    }
  }
  return false;
}

bool ServedModels::AllModelsServing() const {
  std::shared_lock lock(mu_);
  bool any = false;
  for (const auto& [name, model] : models_) {
    const bool ready = std::any_of(model.versions.begin(), model.versions.end(),
                                   [](const auto& v) { return v.second.state == ModelVersionState::kReady; });
    // A model whose every version is unloading is being removed: it holds nothing down.
    const bool retiring = std::all_of(model.versions.begin(), model.versions.end(),
                                      [](const auto& v) { return v.second.state == ModelVersionState::kUnloading; });
    any = any || ready;
    if (model.ever_ready && !ready && !retiring) return false;
  }
  return any;
}

int64_t ServedModels::EstimatedBytesInUse() const {
  std::shared_lock lock(mu_);
  int64_t total = 0;
  for (const auto& [name, model] : models_) {
    for (const auto& [version, entry] : model.versions) {
      const bool held = entry.state == ModelVersionState::kUnloading && !entry.held.expired();
      if (entry.state == ModelVersionState::kLoading || entry.state == ModelVersionState::kReady || held) {
        total += entry.estimated_bytes;
      }
    }
  }
  return total;
}

}  // namespace seam
