#include "server/repository/model_manager.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "server/repository/fake_engine_test_util.h"

namespace seam {
namespace {

namespace fs = std::filesystem;

using testing::NamedFakeEngine;

// A repository of fake bundles: a version directory with manifest.json and a weights file
// of a chosen size; a file named FAIL makes the fake factory refuse it.
class Repository {
 public:
  Repository() {
    std::random_device rd;
    root_ = fs::temp_directory_path() / ("seam_manager_" + std::to_string(rd()));
    fs::create_directories(root_);
  }
  ~Repository() {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  void Add(const std::string& model, int64_t version, size_t bytes = 1000, bool fail = false) const {
    const fs::path dir = root_ / model / std::to_string(version);
    fs::create_directories(dir);
    std::ofstream(dir / "weights.pt") << std::string(bytes, 'w');
    if (fail) std::ofstream(dir / "FAIL") << "x";
    std::ofstream(dir / "manifest.json") << "{}";
  }
  void Remove(const std::string& model, int64_t version = 0) const {
    fs::remove_all(version == 0 ? root_ / model : root_ / model / std::to_string(version));
  }
  void Fix(const std::string& model, int64_t version) const {
    const fs::path dir = root_ / model / std::to_string(version);
    fs::remove(dir / "FAIL");
    std::ofstream(dir / "manifest.json") << "{\"fixed\": true}";  // a new stamp
  }
  std::string path() const { return root_.string(); }
  fs::path root() const { return root_; }

 private:
  fs::path root_;
};

struct Harness {
  ServedModels models;
  std::atomic<int> loads{0};
  std::atomic<int> released{0};
  std::unique_ptr<ModelManager> manager;

  Status Start(const Repository& repo, RepositoryOptions options = {}) {
    options.dir = repo.path();
    options.poll = std::chrono::seconds(0);
    ModelManagerDeps deps;
    deps.models = &models;
    deps.make_engine = [this](const EngineConfig& config) -> Result<std::unique_ptr<PolicyEngine>> {
      ++loads;
      if (fs::exists(fs::path(config.model_dir) / "FAIL")) return DataLossError("sha256 of expert.pt does not match");
      return std::unique_ptr<PolicyEngine>(std::make_unique<NamedFakeEngine>(fs::path(config.model_dir).filename()));
    };
    deps.on_released = [this](const std::string&, int64_t) { ++released; };
    Result<std::unique_ptr<ModelManager>> created = ModelManager::Create(std::move(options), std::move(deps));
    if (!created.ok()) return created.status();
    manager = std::move(created).value();
    return manager->LoadInitial();
  }
  std::optional<ModelVersionState> State(const std::string& name, int64_t version) const {
    auto info = models.Find(name, version);
    return info ? std::optional(info->state) : std::nullopt;
  }
  // Waits for an explicit (asynchronous) load to finish.
  bool WaitUntilNotLoading(const std::string& name, int64_t version) const {
    for (int i = 0; i < 500; ++i) {
      if (State(name, version) != ModelVersionState::kLoading) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
};

TEST(ModelManagerTest, LoadsTheLatestVersionOfEveryModelAndSwapsToANewOne) {
  Repository repo;
  repo.Add("bifurcation", 12);
  repo.Add("bifurcation", 13);
  repo.Add("pi05", 1);
  Harness h;
  ASSERT_TRUE(h.Start(repo).ok());
  EXPECT_EQ(h.State("bifurcation", 13), ModelVersionState::kReady);
  EXPECT_FALSE(h.State("bifurcation", 12).has_value());  // latest:1
  EXPECT_EQ(h.State("pi05", 1), ModelVersionState::kReady);

  // A request in flight on 13 while 14 arrives and the repository is reloaded.
  auto in_flight = h.models.Resolve({"bifurcation", 0, ""});
  ASSERT_TRUE(in_flight.ok());
  repo.Add("bifurcation", 14);
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_EQ((*h.models.Resolve({"bifurcation", 0, ""}))->version, 14);
  EXPECT_EQ(h.State("bifurcation", 13), ModelVersionState::kUnloading);
  EXPECT_EQ(h.released.load(), 0);
  in_flight = Result<ServedModels::Handle>(CancelledError("finished"));
  EXPECT_EQ(h.released.load(), 1);
  EXPECT_FALSE(h.State("bifurcation", 13).has_value());
}

TEST(ModelManagerTest, AVersionThatFailsNeverServesAndTheOldOneKeepsServing) {
  Repository repo;
  repo.Add("bifurcation", 12);
  Harness h;
  ASSERT_TRUE(h.Start(repo).ok());
  repo.Add("bifurcation", 13, 1000, /*fail=*/true);
  Result<ReloadReport> report = h.manager->ReloadNow();
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(h.State("bifurcation", 13), ModelVersionState::kFailed);
  EXPECT_NE(h.models.Find("bifurcation", 13)->message.find("sha256"), std::string::npos);
  EXPECT_EQ(h.State("bifurcation", 12), ModelVersionState::kReady);
  EXPECT_EQ((*h.models.Resolve({}))->version, 12);
  const int loads = h.loads.load();
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_EQ(h.loads.load(), loads) << "an unchanged failed version is not retried";
  repo.Fix("bifurcation", 13);
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_EQ(h.State("bifurcation", 13), ModelVersionState::kReady);
  EXPECT_FALSE(h.State("bifurcation", 12).has_value());
}

TEST(ModelManagerTest, TheMemoryBudgetRefusesALoadNamingTheFlag) {
  Repository repo;
  repo.Add("bifurcation", 1, 600 << 10);
  repo.Add("bifurcation", 2, 600 << 10);
  Harness h;
  RepositoryOptions options;
  options.max_model_memory_mb = 1;
  options.version_policy = "all";
  ASSERT_TRUE(h.Start(repo, options).ok());
  EXPECT_EQ(h.State("bifurcation", 1), ModelVersionState::kReady);
  ASSERT_EQ(h.State("bifurcation", 2), ModelVersionState::kFailed);
  EXPECT_NE(h.models.Find("bifurcation", 2)->message.find("--max-model-memory-mb 1"), std::string::npos);
  auto explicit_load = h.manager->Load("bifurcation", 2);
  EXPECT_EQ(explicit_load.status().code(), StatusCode::kResourceExhausted);
}

TEST(ModelManagerTest, ExplicitControlOverridesThePolicyUntilTheNextExplicitCall) {
  Repository repo;
  repo.Add("bifurcation", 12);
  repo.Add("bifurcation", 13);
  Harness h;
  ASSERT_TRUE(h.Start(repo).ok());
  auto last = h.manager->Unload("bifurcation", 13);
  EXPECT_EQ(last.status().code(), StatusCode::kFailedPrecondition) << "the last ready version stays";

  auto loading = h.manager->Load("bifurcation", 12);
  ASSERT_TRUE(loading.ok()) << loading.status().ToString();
  // The load runs in the background; the fake engine is instant, so under a slow (sanitized,
  // loaded) run it may already be ready by the time Load reports the version's state.
  EXPECT_TRUE(loading->state == ModelVersionState::kLoading || loading->state == ModelVersionState::kReady)
      << static_cast<int>(loading->state);
  ASSERT_TRUE(h.WaitUntilNotLoading("bifurcation", 12));
  EXPECT_EQ(h.State("bifurcation", 12), ModelVersionState::kReady);
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_EQ(h.State("bifurcation", 12), ModelVersionState::kReady) << "the poll does not undo an explicit load";

  ASSERT_TRUE(h.manager->SetLabel("bifurcation", "stable", 12).ok());
  EXPECT_EQ((*h.models.Resolve({"bifurcation", 0, "stable"}))->version, 12);
  EXPECT_EQ(h.manager->SetLabel("bifurcation", "canary", 7).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(h.manager->SetLabel("bifurcation", "42", 12).code(), StatusCode::kInvalidArgument);

  ASSERT_TRUE(h.manager->Unload("bifurcation", 13).ok());
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_FALSE(h.State("bifurcation", 13).has_value()) << "the poll does not undo an explicit unload";
  EXPECT_EQ(h.manager->Load("bifurcation", 99).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(h.manager->Load("nope", 0).status().code(), StatusCode::kNotFound);
}

TEST(ModelManagerTest, LabelsComeFromTheFileAndOnlyServedVersionsKeepThem) {
  Repository repo;
  repo.Add("bifurcation", 12);
  repo.Add("bifurcation", 13);
  const std::string labels = (repo.root() / "labels.json").string();
  std::ofstream(labels) << R"({"bifurcation": {"stable": 12, "canary": 13}})";
  Harness h;
  RepositoryOptions options;
  options.version_policy = "all";
  options.labels_file = labels;
  ASSERT_TRUE(h.Start(repo, options).ok());
  EXPECT_EQ((*h.models.Resolve({"", 0, "stable"}))->version, 12);
  EXPECT_EQ((*h.models.Resolve({"", 0, "canary"}))->version, 13);

  std::ofstream(labels) << R"({"bifurcation": {"stable": 13, "old": 5}})";
  Result<ReloadReport> report = h.manager->ReloadNow();
  ASSERT_TRUE(report.ok());
  EXPECT_EQ((*h.models.Resolve({"", 0, "stable"}))->version, 13);
  EXPECT_EQ(h.models.Resolve({"", 0, "old"}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(h.models.Resolve({"", 0, "canary"}).status().code(), StatusCode::kNotFound);
  bool reported = false;
  for (const auto& p : report->problems) reported = reported || p.find("label 'old'") != std::string::npos;
  EXPECT_TRUE(reported);
}

TEST(ModelManagerTest, AModelGoneFromDiskIsUnloadedAndAnEmptyRepositoryIsAStartupError) {
  Repository repo;
  repo.Add("bifurcation", 1);
  repo.Add("pi05", 1);
  Harness h;
  ASSERT_TRUE(h.Start(repo).ok());
  repo.Remove("pi05");
  ASSERT_TRUE(h.manager->ReloadNow().ok());
  EXPECT_FALSE(h.State("pi05", 1).has_value());
  EXPECT_TRUE(h.models.AllModelsServing());

  Repository empty;
  empty.Add("broken", 1, 10, /*fail=*/true);
  Harness nothing;
  Status started = nothing.Start(empty);
  EXPECT_EQ(started.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(started.message().find("sha256"), std::string::npos) << started.ToString();

  Harness bad_default;
  RepositoryOptions options;
  options.default_model = "pi07";
  EXPECT_EQ(bad_default.Start(repo, options).code(), StatusCode::kNotFound);
}

// Routing, holding and releasing versions from several threads while the manager loads,
// swaps, unloads and relabels (the TSan stage runs this): every resolve either succeeds
// with a READY version or is refused with a status, and no version is released while a
// request holds it.
TEST(ModelManagerTest, RequestsRaceLoadsUnloadsAndReloadsSafely) {
  Repository repo;
  repo.Add("bifurcation", 1);
  Harness h;
  ASSERT_TRUE(h.Start(repo).ok());
  std::atomic<bool> stop{false};
  std::atomic<int> served{0};
  std::atomic<int> broken{0};
  std::vector<std::thread> robots;
  robots.reserve(3);
  for (int r = 0; r < 3; ++r) {
    robots.emplace_back([&] {
      while (!stop.load()) {
        Result<ServedModels::Handle> handle = h.models.Resolve({});
        if (!handle.ok()) continue;
        // A request in flight: the engine must stay alive until the handle goes.
        if ((*handle)->engine == nullptr || (*handle)->manifest().name.empty()) ++broken;
        ++served;
        (void)h.models.List();
      }
    });
  }
  for (int64_t version = 2; version <= 6; ++version) {
    repo.Add("bifurcation", version);
    ASSERT_TRUE(h.manager->ReloadNow().ok());
    (void)h.manager->SetLabel("bifurcation", "stable", version);
    (void)h.manager->Load("bifurcation", version - 1);
    ASSERT_TRUE(h.WaitUntilNotLoading("bifurcation", version - 1));
    (void)h.manager->Unload("bifurcation", version - 1);
  }
  stop = true;
  for (auto& robot : robots) robot.join();
  EXPECT_EQ(broken.load(), 0);
  EXPECT_GT(served.load(), 0);
  EXPECT_EQ((*h.models.Resolve({}))->version, 6);
}

}  // namespace
}  // namespace seam
