// ServedModels: the routing table of a seam-server, every model and version it knows, with
// its state, and the loaded engines that requests are routed to (docs/model-repository.md).
// Torch-free and gRPC-free: it holds engines through the PolicyEngine interface.
//
// Contract
// - A version is in one state: LOADING (not routable), READY (routable), FAILED (never
//   routable; `message` says why), UNLOADING (no new requests; those in flight finish).
//   Only READY versions are routed to.
// - Resolve(selector): an empty name is the default model (set_default_model, else the
//   alphabetically first model); version 0 with no label its newest READY version; a
//   label the version it points at. NOT_FOUND naming what is served for an unknown model,
//   version or label; UNAVAILABLE for a version still LOADING (retry); NOT_FOUND with the
//   reason for a FAILED one; FAILED_PRECONDITION for an UNLOADING one; INVALID_ARGUMENT
//   for a negative version or a version and a label together.
// - ResolvePinned(name, version): for a session whose last chunk came from that version.
//   READY → it; anything else (unloading, unloaded, failed) → FAILED_PRECONDITION naming
//   the version, so the robot ends the session instead of waiting on it.
// - Lifetime: a routed request holds a shared_ptr to its ServedVersion, so unloading a
//   version (Unload) only stops new routing; the engine and its memory are released when
//   the last request that holds it finishes. Until then the version is listed UNLOADING
//   (a weak pointer tells); afterwards it disappears from List().
// - Labels (SetLabels): model -> label -> version; a label may point at any known version,
//   the checks (served, not failed) are the caller's (CheckVersionLabels); a label whose
//   version is not READY resolves as that version's state says.
// - AllModelsServing(): at least one READY version, and every model that has ever been
//   READY still has one (a model whose versions are all unloading is being removed and
//   does not count). A model whose versions are only loading or failed does not hold
//   health down, so adding a broken model never takes a serving server out of rotation.
// - Change notifications: on_change (optional) is called after every state change, outside
//   the lock (the server sets health and the state gauge from it).
// Thread-safety: every method may be called from any thread; one shared mutex guards the
// table. Resolve and List take it shared; no engine work ever runs under it.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/repository/model_repository.h"
#include "server/service/policy_engine.h"

namespace seam {

enum class ModelVersionState { kLoading, kReady, kFailed, kUnloading };
const char* ModelVersionStateName(ModelVersionState state);  // "loading", "ready", ...

// One loaded, warmed-up version. Immutable once published; shared by the requests routed
// to it. Its destructor releases the engine (and logs that the memory is released).
struct ServedVersion {
  std::string name;
  int64_t version = 0;
  std::string path;
  int64_t estimated_bytes = 0;
  std::unique_ptr<PolicyEngine> engine;
  std::function<void(const ServedVersion&)> on_release;  // optional, called by the destructor

  ServedVersion() = default;
  ServedVersion(const ServedVersion&) = delete;
  ServedVersion& operator=(const ServedVersion&) = delete;
  ~ServedVersion();
  const BundleManifest& manifest() const { return engine->manifest(); }
};

struct ModelVersionInfo {
  std::string name;
  int64_t version = 0;
  ModelVersionState state = ModelVersionState::kLoading;
  std::string message;
  std::vector<std::string> labels;
  int64_t estimated_bytes = 0;
  std::string path;
  bool is_default = false;
};

struct VersionSelector {
  std::string name;     // empty: the default model
  int64_t version = 0;  // 0: the newest READY version (or the label's)
  std::string label;    // exclusive with version
};

class ServedModels {
 public:
  using Handle = std::shared_ptr<const ServedVersion>;

  Result<Handle> Resolve(const VersionSelector& selector) const;
  Result<Handle> ResolvePinned(const std::string& name, int64_t version) const;

  // Lifecycle, driven by the loader (ModelManager) or, for --model, by the server.
  void SetLoading(const std::string& name, int64_t version, const std::string& path, int64_t estimated_bytes);
  void SetReady(std::shared_ptr<ServedVersion> served);
  void SetFailed(const std::string& name, int64_t version, const std::string& message);
  // Stops routing to it; it stays listed UNLOADING until its last request finishes. A
  // version that is not loaded (failed, loading) is forgotten at once. No-op if unknown.
  void Unload(const std::string& name, int64_t version);
  void SetLabels(VersionLabels labels);
  void set_default_model(std::string name);
  void set_on_change(std::function<void()> on_change);

  std::vector<ModelVersionInfo> List() const;  // by model, then version
  std::optional<ModelVersionInfo> Find(const std::string& name, int64_t version) const;
  bool AllModelsServing() const;
  bool AnyReady() const;
  // The estimates of every LOADING, READY and still-held UNLOADING version: what the
  // memory budget counts, since an unloading version's memory is not free yet.
  int64_t EstimatedBytesInUse() const;
  std::string DefaultModel() const;

 private:
  struct Entry {
    ModelVersionState state = ModelVersionState::kLoading;
    std::string message;
    std::string path;
    int64_t estimated_bytes = 0;
    Handle ready;                             // while READY
    std::weak_ptr<const ServedVersion> held;  // while UNLOADING
  };
  struct Model {
    std::map<int64_t, Entry> versions;
    bool ever_ready = false;
  };

  void PruneLocked();  // forgets unloading versions whose last request has finished
  std::string DefaultModelLocked() const;
  Result<Handle> RouteLocked(const std::string& name, const Model& model, int64_t version) const;
  void Notify() const;

  mutable std::shared_mutex mu_;
  std::map<std::string, Model> models_;  // guarded by mu_
  VersionLabels labels_;                 // guarded by mu_
  std::string default_model_;            // guarded by mu_
  std::function<void()> on_change_;      // set before use
};

}  // namespace seam
