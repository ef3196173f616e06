#include "server/repository/served_models.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "server/repository/fake_engine_test_util.h"

namespace seam {
namespace {

using testing::NamedFakeEngine;

std::shared_ptr<ServedVersion> Version(const std::string& name, int64_t version, int* released = nullptr) {
  auto served = std::make_shared<ServedVersion>();
  served->name = name;
  served->version = version;
  served->estimated_bytes = 100 * version;
  served->engine = std::make_unique<NamedFakeEngine>(name);
  if (released) served->on_release = [released](const ServedVersion&) { ++*released; };
  return served;
}

TEST(ServedModelsTest, RoutesTheDefaultModelsNewestReadyVersionAVersionOrALabel) {
  ServedModels models;
  models.SetReady(Version("bifurcation", 12));
  models.SetReady(Version("bifurcation", 13));
  models.SetLoading("bifurcation", 14, "/repo/bifurcation/14", 1400);
  models.SetReady(Version("pi05", 1));
  models.SetLabels({{"bifurcation", {{"stable", 12}, {"canary", 13}}}});

  auto newest = models.Resolve({});
  ASSERT_TRUE(newest.ok()) << newest.status().ToString();
  EXPECT_EQ((*newest)->name, "bifurcation");  // alphabetically first
  EXPECT_EQ((*newest)->version, 13);          // 14 is still loading
  EXPECT_EQ((*models.Resolve({"bifurcation", 12, ""}))->version, 12);
  EXPECT_EQ((*models.Resolve({"", 0, "stable"}))->version, 12);
  EXPECT_EQ((*models.Resolve({"pi05", 0, ""}))->name, "pi05");
  models.set_default_model("pi05");
  EXPECT_EQ((*models.Resolve({}))->name, "pi05");
}

TEST(ServedModelsTest, EachRefusalSaysWhyWithItsCode) {
  ServedModels models;
  models.SetReady(Version("bifurcation", 12));
  models.SetLoading("bifurcation", 14, "/p", 1);
  models.SetFailed("bifurcation", 15, "checksum mismatch in expert.pt");

  auto unknown = models.Resolve({"pi07", 0, ""});
  EXPECT_EQ(unknown.status().code(), StatusCode::kNotFound);
  EXPECT_NE(unknown.status().message().find("'bifurcation'"), std::string::npos) << unknown.status().ToString();
  auto missing = models.Resolve({"bifurcation", 3, ""});
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("ready: 12"), std::string::npos) << missing.status().ToString();
  EXPECT_EQ(models.Resolve({"bifurcation", 14, ""}).status().code(), StatusCode::kUnavailable);
  auto failed = models.Resolve({"bifurcation", 15, ""});
  EXPECT_EQ(failed.status().code(), StatusCode::kNotFound);
  EXPECT_NE(failed.status().message().find("checksum mismatch"), std::string::npos);
  EXPECT_EQ(models.Resolve({"bifurcation", 12, "stable"}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(models.Resolve({"bifurcation", -1, ""}).status().code(), StatusCode::kInvalidArgument);
  auto label = models.Resolve({"bifurcation", 0, "canary"});
  EXPECT_EQ(label.status().code(), StatusCode::kNotFound);
  EXPECT_NE(label.status().message().find("version_label 'canary'"), std::string::npos);
}

TEST(ServedModelsTest, AnUnloadedVersionLivesUntilItsLastRequestFinishes) {
  ServedModels models;
  int released = 0;
  models.SetReady(Version("bifurcation", 12, &released));
  models.SetReady(Version("bifurcation", 13));
  auto in_flight = models.Resolve({"bifurcation", 12, ""});
  ASSERT_TRUE(in_flight.ok());
  models.Unload("bifurcation", 12);

  EXPECT_EQ(released, 0);
  EXPECT_EQ(models.Find("bifurcation", 12)->state, ModelVersionState::kUnloading);
  EXPECT_EQ(models.EstimatedBytesInUse(), 1200 + 1300);  // its memory is not free yet
  EXPECT_EQ(models.Resolve({"bifurcation", 12, ""}).status().code(), StatusCode::kFailedPrecondition);
  auto pinned = models.ResolvePinned("bifurcation", 12);
  EXPECT_EQ(pinned.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(pinned.status().message().find("version 12 of model 'bifurcation'"), std::string::npos);
  EXPECT_EQ((*models.Resolve({}))->version, 13);

  in_flight = Result<ServedModels::Handle>(CancelledError("done"));  // the request finishes
  EXPECT_EQ(released, 1);
  EXPECT_FALSE(models.Find("bifurcation", 12).has_value());
  EXPECT_EQ(models.EstimatedBytesInUse(), 1300);
}

TEST(ServedModelsTest, HealthNeedsEveryModelThatWasReadyToStayReady) {
  ServedModels models;
  EXPECT_FALSE(models.AllModelsServing());
  models.SetLoading("bifurcation", 1, "/p", 1);
  EXPECT_FALSE(models.AllModelsServing());
  models.SetReady(Version("bifurcation", 1));
  EXPECT_TRUE(models.AllModelsServing());
  // A new model that fails or is still loading does not take the server out of rotation.
  models.SetFailed("broken", 1, "no manifest");
  models.SetLoading("pi05", 1, "/p", 1);
  EXPECT_TRUE(models.AllModelsServing());
  // A model that was serving and has nothing ready any more does.
  models.SetFailed("bifurcation", 1, "reload failed");
  EXPECT_FALSE(models.AllModelsServing());
}

TEST(ServedModelsTest, AModelBeingRemovedHoldsNothingDownAndListsItsLabels) {
  ServedModels models;
  models.SetReady(Version("bifurcation", 1));
  models.SetReady(Version("pi05", 2));
  models.SetLabels({{"pi05", {{"stable", 2}}}});
  auto held = models.Resolve({"pi05", 0, ""});
  const auto listed = models.List();
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_TRUE(listed[0].is_default);
  EXPECT_EQ(listed[1].labels, std::vector<std::string>{"stable"});
  models.Unload("pi05", 2);
  EXPECT_TRUE(models.AllModelsServing());
  int notified = 0;
  models.set_on_change([&] { ++notified; });
  models.SetFailed("pi05", 3, "x");
  EXPECT_EQ(notified, 1);
}

}  // namespace
}  // namespace seam
