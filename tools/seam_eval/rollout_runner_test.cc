#include "tools/seam_eval/rollout_runner.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "client/client_lib/testing/fake_policy_server.h"
#include "tools/sim/top_view.h"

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
  Result<seam::v1::Observation> no_camera = ObservationFor(episode, CameraMode::kTopView, seam::v1::ModelMetadata());
  EXPECT_EQ(no_camera.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(no_camera.status().message().find("--camera none"), std::string::npos);
  EXPECT_EQ(ObservationFor(episode, CameraMode::kTopView, OneCameraModel(4)).status().code(),
            StatusCode::kInvalidArgument);
}

// A model the simulator can drive, on the client library's fake server (which answers
// FakeAction values: large, so the simulator clips every step and episodes end quickly).
seam::v1::ModelMetadata SimulatorModel() {
  seam::v1::ModelMetadata m;
  m.set_model_name("bifurcation");
  m.set_horizon(10);
  m.set_action_dim(3);
  m.set_real_action_dim(sim::kActionDim);
  m.set_state_dim(sim::kStateDim);
  m.set_default_execute_steps(5);
  m.set_default_num_steps(4);
  m.add_guidance_methods()->set_name("baseline");
  return m;
}

TEST(RunEpisodeTest, NamesThePinnedVersionAndRefusesAReplyFromAnother) {
  auto server = testing::FakePolicyServer::Start();
  ASSERT_NE(server, nullptr);
  const seam::v1::ModelMetadata model = SimulatorModel();
  server->service().set_metadata(model);
  // Answers as the version named, except that a request for 13 gets version 12.
  server->service().set_infer_handler(
      [&](grpc::ServerContext*, const seam::v1::InferRequest& r, seam::v1::InferResponse* out) {
        grpc::Status status = server->service().DefaultInfer(r, out);
        out->set_model_version(r.model_version() == 13 ? 12 : r.model_version());
        return status;
      });
  PolicyClientOptions client_options;
  client_options.targets = {server->address()};
  auto client = PolicyClient::Create(client_options);
  ASSERT_TRUE(client.ok()) << client.status().ToString();

  PlannedMethod method;
  method.spec.key = "baseline@v12";
  method.model_version = 12;
  RolloutOptions options;
  options.camera = CameraMode::kNone;
  options.model.model_name = "bifurcation";
  options.model.version_label = "stable";  // a pinned row names its version instead
  const EpisodeJob job{0, 0, 0, PairedSeedsFor(1, 0, 0)};
  Result<EpisodeRecord> record = RunEpisode(client->get(), model, method, job, options);
  ASSERT_TRUE(record.ok()) << record.status().ToString();
  ASSERT_FALSE(record->queries.empty());
  for (const QueryRecord& q : record->queries) EXPECT_EQ(q.model_version, 12);
  std::vector<seam::v1::InferRequest> sent = server->service().infer_requests();
  ASSERT_EQ(sent.size(), record->queries.size());
  for (const seam::v1::InferRequest& r : sent) {
    EXPECT_EQ(r.model_name(), "bifurcation");
    EXPECT_EQ(r.model_version(), 12);
    EXPECT_EQ(r.version_label(), "");
  }

  method.spec.key = "baseline@v13";
  method.model_version = 13;
  record = RunEpisode(client->get(), model, method, job, options);
  EXPECT_EQ(record.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(record.status().message().find("asked for model version 13, but chunk 0 came from version 12"),
            std::string::npos)
      << record.status().ToString();

  // Unpinned, the run's selector goes out as given, and no version is checked.
  method.model_version = 0;
  const size_t before = server->service().infer_requests().size();
  record = RunEpisode(client->get(), model, method, job, options);
  ASSERT_TRUE(record.ok()) << record.status().ToString();
  sent = server->service().infer_requests();
  ASSERT_GT(sent.size(), before);
  EXPECT_EQ(sent.back().version_label(), "stable");
  EXPECT_EQ(sent.back().model_version(), 0);
  EXPECT_EQ(record->queries.back().model_version, 0);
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
