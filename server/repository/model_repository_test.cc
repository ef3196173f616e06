#include "server/repository/model_repository.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

namespace seam {
namespace {

namespace fs = std::filesystem;

class RepositoryDir {
 public:
  RepositoryDir() {
    std::random_device rd;
    path_ = fs::temp_directory_path() / ("seam_repo_" + std::to_string(rd()));
    fs::create_directories(path_);
  }
  ~RepositoryDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  // A version directory, with a manifest unless `ready` is false.
  void Version(const std::string& model, const std::string& version, bool ready = true) const {
    fs::create_directories(path_ / model / version);
    if (ready) std::ofstream(path_ / model / version / "manifest.json") << "{}";
  }
  std::string path() const { return path_.string(); }
  fs::path fs_path() const { return path_; }

 private:
  fs::path path_;
};

bool Mentions(const std::vector<std::string>& items, const std::string& fragment) {
  for (const auto& item : items) {
    if (item.find(fragment) != std::string::npos) return true;
  }
  return false;
}

TEST(ModelRepositoryTest, ScanListsModelsAndVersionsAscendingAndReportsWhatItSkips) {
  RepositoryDir repo;
  repo.Version("bifurcation", "12");
  repo.Version("bifurcation", "3");
  repo.Version("bifurcation", "13", /*ready=*/false);  // still being copied in
  repo.Version("bifurcation", "007");
  repo.Version("bifurcation", "latest");
  repo.Version("pi05-small", "1");
  repo.Version(".hidden", "1");
  std::ofstream(repo.fs_path() / "README") << "not a model";
  Result<RepositoryScan> scan = ScanRepository(repo.path());
  ASSERT_TRUE(scan.ok()) << scan.status().ToString();
  ASSERT_EQ(scan->models.size(), 2u);
  EXPECT_EQ(scan->models.at("bifurcation"), (std::vector<int64_t>{3, 12}));
  EXPECT_EQ(scan->models.at("pi05-small"), (std::vector<int64_t>{1}));
  EXPECT_EQ(scan->paths.at("bifurcation").at(12), (repo.fs_path() / "bifurcation" / "12").string());
  EXPECT_TRUE(Mentions(scan->skipped, "bifurcation/13: no manifest.json yet"));
  EXPECT_TRUE(Mentions(scan->skipped, "bifurcation/007: not a version"));
  EXPECT_TRUE(Mentions(scan->skipped, "bifurcation/latest: not a version"));
  EXPECT_TRUE(Mentions(scan->skipped, ".hidden: not a valid model name"));
  EXPECT_TRUE(Mentions(scan->skipped, "README: not a directory"));
}

TEST(ModelRepositoryTest, AMissingRepositoryIsNotFound) {
  Result<RepositoryScan> scan = ScanRepository("/nonexistent/seam_repository");
  ASSERT_FALSE(scan.ok());
  EXPECT_EQ(scan.status().code(), StatusCode::kNotFound);
  EXPECT_NE(scan.status().message().find("--model-repository"), std::string::npos);
}

TEST(ModelRepositoryTest, VersionPoliciesFollowTfServing) {
  const std::vector<int64_t> available = {3, 12, 5, 13};
  EXPECT_EQ(SelectVersions(available, *ParseVersionPolicy("latest")).serve, (std::vector<int64_t>{13}));
  EXPECT_EQ(SelectVersions(available, *ParseVersionPolicy("latest:2")).serve, (std::vector<int64_t>{12, 13}));
  EXPECT_EQ(SelectVersions(available, *ParseVersionPolicy("latest:9")).serve, (std::vector<int64_t>{3, 5, 12, 13}));
  EXPECT_EQ(SelectVersions(available, *ParseVersionPolicy("all")).serve, (std::vector<int64_t>{3, 5, 12, 13}));
  const VersionSelection specific = SelectVersions(available, *ParseVersionPolicy("specific:5,12,14"));
  EXPECT_EQ(specific.serve, (std::vector<int64_t>{5, 12}));
  EXPECT_EQ(specific.missing, (std::vector<int64_t>{14}));
  EXPECT_TRUE(SelectVersions({}, *ParseVersionPolicy("latest")).serve.empty());
  EXPECT_EQ(ParseVersionPolicy("specific:12,5")->ToString(), "specific:5,12");
  EXPECT_EQ(ParseVersionPolicy("latest")->ToString(), "latest:1");
}

TEST(ModelRepositoryTest, BadPoliciesNameTheFlag) {
  for (const char* text :
       {"newest", "latest:0", "latest:x", "latest:", "specific:", "specific:0", "specific:1,a", "specific:01"}) {
    Result<VersionPolicy> policy = ParseVersionPolicy(text);
    ASSERT_FALSE(policy.ok()) << text;
    EXPECT_EQ(policy.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(policy.status().message().find("--version-policy"), std::string::npos) << text;
  }
}

TEST(ModelRepositoryTest, LabelsParseAndMustPointAtServedVersions) {
  Result<VersionLabels> labels = ParseVersionLabels(R"({"bifurcation": {"stable": 12, "canary": 13}})", "labels.json");
  ASSERT_TRUE(labels.ok()) << labels.status().ToString();
  EXPECT_EQ(labels->at("bifurcation").at("canary"), 13);
  EXPECT_TRUE(CheckVersionLabels(*labels, {{"bifurcation", {12, 13}}}).ok());
  const Status unserved = CheckVersionLabels(*labels, {{"bifurcation", {12}}});
  EXPECT_EQ(unserved.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(unserved.message().find("bifurcation.canary -> 13"), std::string::npos) << unserved.message();
  EXPECT_EQ(CheckVersionLabels(*labels, {{"other", {1}}}).code(), StatusCode::kFailedPrecondition);
}

TEST(ModelRepositoryTest, BadLabelFilesNameTheEntry) {
  const std::pair<const char*, const char*> cases[] = {
      {"[1]", "must be an object"},
      {"{not json", "not valid JSON"},
      {R"({"m": 3})", "must map labels"},
      {R"({"m": {"12": 12}})", "not a number"},
      {R"({"m": {"stable": 0}})", "positive integer"},
      {R"({"m": {"stable": "12"}})", "positive integer"},
      {R"({"bad name": {"stable": 1}})", "not a valid model name"},
  };
  for (const auto& [text, fragment] : cases) {
    Result<VersionLabels> labels = ParseVersionLabels(text, "labels.json");
    ASSERT_FALSE(labels.ok()) << text;
    EXPECT_NE(labels.status().message().find(fragment), std::string::npos) << text << ": " << labels.status().message();
    EXPECT_NE(labels.status().message().find("labels.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace seam
