#include "client/tools/seam_eval/rollout_runner.h"

#include <gtest/gtest.h>

#include <cstring>

#include "client/sim/top_view.h"

namespace seam::eval {
namespace {

seam::v1::ModelMetadata OneCameraModel(int image_size) {
  seam::v1::ModelMetadata metadata;
  metadata.add_cameras("base_0_rgb");
  metadata.set_image_size(image_size);
  return metadata;
}

TEST(ObservationForTest, TopViewSendsTheSimulatorsPixelsAtTheModelsSize) {
  sim::Episode episode(sim::TaskSuite()[4], 7);
  episode.Step({0.01f, 0.02f, 0.3f});
  Result<seam::v1::Observation> obs = ObservationFor(episode, CameraMode::kTopView, OneCameraModel(64));
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  ASSERT_EQ(obs->images_size(), 1);
  const seam::v1::CameraImage& image = obs->images(0);
  EXPECT_EQ(image.camera(), "base_0_rgb");
  ASSERT_TRUE(image.has_pixels());
  EXPECT_EQ(image.pixels().dtype(), seam::v1::DATA_TYPE_UINT8);
  ASSERT_EQ(image.pixels().shape_size(), 3);
  EXPECT_EQ(image.pixels().shape(0), 64);
  EXPECT_EQ(image.pixels().shape(1), 64);
  EXPECT_EQ(image.pixels().shape(2), 3);
  Result<std::vector<uint8_t>> expected = sim::RenderTopView(episode.task(), episode.state(), 64);
  ASSERT_TRUE(expected.ok());
  ASSERT_EQ(image.pixels().data().size(), expected->size());
  EXPECT_EQ(std::memcmp(image.pixels().data().data(), expected->data(), expected->size()), 0);
  // The state and prompt travel as before.
  EXPECT_EQ(obs->prompt(), episode.task().prompt);
  float state[sim::kStateDim];
  ASSERT_EQ(obs->state().data().size(), sizeof(state));
  std::memcpy(state, obs->state().data().data(), sizeof(state));
  EXPECT_FLOAT_EQ(state[2], episode.state()[2]);
}

TEST(ObservationForTest, NoneSendsNoImage) {
  sim::Episode episode(sim::TaskSuite()[0], 1);
  Result<seam::v1::Observation> obs = ObservationFor(episode, CameraMode::kNone, seam::v1::ModelMetadata());
  ASSERT_TRUE(obs.ok());
  EXPECT_EQ(obs->images_size(), 0);
}

TEST(ObservationForTest, RefusesATopViewTheModelCannotTake) {
  sim::Episode episode(sim::TaskSuite()[0], 1);
  Result<seam::v1::Observation> no_camera =
      ObservationFor(episode, CameraMode::kTopView, seam::v1::ModelMetadata());
  EXPECT_EQ(no_camera.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(no_camera.status().message().find("--camera none"), std::string::npos);
  EXPECT_EQ(ObservationFor(episode, CameraMode::kTopView, OneCameraModel(4)).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(CameraModeTest, ParsesBothSpellingsAndNamesThemBack) {
  for (CameraMode mode : {CameraMode::kNone, CameraMode::kTopView}) {
    Result<CameraMode> parsed = ParseCameraMode(CameraModeName(mode));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, mode);
  }
  EXPECT_EQ(ParseCameraMode("wrist").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace seam::eval
