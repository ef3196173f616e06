// ModelManager: keeps a ServedModels table in step with a model repository on disk
// (seam-server --model-repository DIR; docs/model-repository.md). Torch-free and gRPC-free:
// engines come from the EngineFactory it is given.
//
// Contract
// - LoadInitial() scans the repository and loads what the version policy selects, on the
//   calling thread, then starts the background thread. It fails only when no version of
//   any model became ready (nothing to serve); versions that fail are reported and left
//   FAILED while the others serve.
// - Loading one version: its estimate (the bundle's file sizes) against the memory budget
//   first, then the factory (which checks the checksums), `accept` (the service's check of
//   its defaults against the bundle) and a warm-up at each of `warmup_batch_sizes`. Only
//   then is it READY, at once routable. A failure at any step leaves it FAILED with the
//   message, and it is not retried until its manifest.json changes or an explicit load.
// - Reconcile (the poll every `poll`, RequestReload from SIGHUP, ReloadNow from the control
//   service) is availability-preserving, as TF Serving's default: new versions load first;
//   versions the policy no longer selects are unloaded only once a selected version of
//   the same model is READY; a model whose directory is gone is unloaded entirely. The
//   labels file is re-read each time; a label whose version is neither ready nor loading is
//   dropped with a warning (the others apply).
// - Explicit control (Load, Unload, SetLabel) overrides the policy for that version or label
//   until the next explicit call on it. Load is asynchronous (the version is LOADING when it
//   returns); a load the budget refuses is RESOURCE_EXHAUSTED naming --max-model-memory-mb.
//   Unloading a model's last READY version is FAILED_PRECONDITION.
// - Loads run one at a time on the background thread (LoadInitial's on the caller's), so
//   two versions never load at once and the budget check sees every earlier load.
// Thread-safety: every public method may be called from any thread; Stop() (or the
// destructor) joins the background thread after its current load.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "common/status.h"
#include "server/repository/model_repository.h"
#include "server/repository/served_models.h"
#include "server/service/policy_engine.h"

namespace seam {

// seam-server's repository flags, plain values.
struct RepositoryOptions {
  std::string dir;                        // --model-repository; empty = off
  std::string version_policy = "latest";  // --version-policy
  std::string labels_file;                // --version-labels
  std::chrono::seconds poll{30};          // --repository-poll-s; 0 = no polling
  int64_t max_model_memory_mb = 0;        // --max-model-memory-mb; 0 = no budget
  std::string default_model;              // --default-model; empty = the first by name
  bool enabled() const { return !dir.empty(); }
};

struct ModelManagerDeps {
  ServedModels* models = nullptr;  // not owned
  EngineConfig engine;             // model_dir is set per version
  EngineFactory make_engine;
  std::function<Status(const PolicyEngine&)> accept;  // optional
  std::vector<int> warmup_batch_sizes = {1};
  std::function<void(const std::string&, int64_t)> on_released;  // optional: a version's memory is free
};

struct ReloadReport {
  std::vector<std::string> skipped;   // what the scan did not take, and why
  std::vector<std::string> problems;  // missing specific versions, dropped labels, load failures
};

class ModelManager {
 public:
  static Result<std::unique_ptr<ModelManager>> Create(RepositoryOptions options, ModelManagerDeps deps);
  ~ModelManager();
  ModelManager(const ModelManager&) = delete;
  ModelManager& operator=(const ModelManager&) = delete;

  Status LoadInitial();
  void RequestReload();              // asynchronous: the background thread reconciles soon
  Result<ReloadReport> ReloadNow();  // reconciles on the background thread and waits
  Result<ModelVersionInfo> Load(const std::string& name, int64_t version);
  Result<ModelVersionInfo> Unload(const std::string& name, int64_t version);
  Status SetLabel(const std::string& name, const std::string& label, int64_t version);
  void Stop();

  int64_t budget_bytes() const { return options_.max_model_memory_mb * (int64_t{1} << 20); }
  const RepositoryOptions& options() const { return options_; }

  // The memory budget's estimate of one bundle directory: the sum of its files' sizes.
  static int64_t EstimateBundleBytes(const std::string& dir);

 private:
  enum class Override { kLoad, kUnload };
  using Key = std::pair<std::string, int64_t>;

  ModelManager(RepositoryOptions options, VersionPolicy policy, ModelManagerDeps deps);
  ReloadReport Reconcile();
  // Loads one version to READY or FAILED; returns the failure's message, empty on success.
  std::string LoadVersion(const std::string& name, int64_t version, const std::string& path);
  Status CheckBudget(const std::string& name, int64_t version, int64_t estimate) const;
  void ApplyLabels(ReloadReport* report);
  void ThreadLoop();
  std::string ManifestStamp(const std::string& path) const;

  RepositoryOptions options_;
  VersionPolicy policy_;
  ModelManagerDeps deps_;

  std::mutex mu_;  // guards what follows
  std::condition_variable wake_;
  std::map<Key, Override> overrides_;
  std::map<Key, std::string> failed_stamps_;                               // manifest stamp of a version that failed
  std::map<Key, std::string> explicit_loads_;                              // queued explicit loads: path
  std::map<std::string, std::map<std::string, int64_t>> label_overrides_;  // 0 = removed
  VersionLabels file_labels_;
  bool reload_requested_ = false;
  uint64_t reloads_started_ = 0;
  uint64_t reloads_done_ = 0;
  ReloadReport last_report_;
  bool stopping_ = false;
  std::condition_variable reloaded_;
  std::thread thread_;
};

}  // namespace seam
