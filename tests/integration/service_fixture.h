// ServiceTest: an in-process seam-server on a free loopback port with the tiny bundle, for
// the service integration tests (service_test.cc, bad_input_matrix_test.cc), plus the
// request builders they share.
//
// Contract
// - SetUp starts the server with a 64-request queue and one worker; StartServer(queue,
//   workers) restarts it with other sizes (reset server_ first). /metrics listens on a free
//   port too (server_->metrics_port()).
// - BaseRequest(seed) is a valid request for the tiny bundle (8-dim state, one 40x60 RGB
//   image from base_0_rgb, a short prompt, the given seed): a test edits it into what it
//   needs. The tiny bundle's geometry is kHorizon x kRealDims (robot), kActionDim padded.
// - Call() is a blocking Infer with a deadline in milliseconds (10 s by default).
// Thread-safety: a fixture belongs to its test's thread; the stub is safe from any thread.
#pragma once

#include <chrono>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/health_probe.h"
#include "tests/testing/proto_tensors.h"

namespace seam::testing {

inline constexpr int kHorizon = 50, kRealDims = 7, kActionDim = 32, kStateDim = 8;

inline seam::v1::InferRequest BaseRequest(uint64_t seed) {
  seam::v1::InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt("pick up the red block");
  std::vector<float> state(kStateDim, 0.25f);
  SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT32, {kStateDim}, state.data(), state.size() * 4);
  std::vector<uint8_t> pixels(40 * 60 * 3);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>((i * 7) % 251);
  auto* image = obs->add_images();
  image->set_camera("base_0_rgb");
  SetTensor(image->mutable_pixels(), seam::v1::DATA_TYPE_UINT8, {40, 60, 3}, pixels.data(), pixels.size());
  r.set_seed(seed);
  return r;
}

// A float32 [rows, kRealDims] previous_tail holding `tail` (robot units).
inline void SetTail(seam::v1::InferRequest& r, const std::vector<float>& tail, int rows) {
  SetTensor(r.mutable_previous_tail(), seam::v1::DATA_TYPE_FLOAT32, {rows, kRealDims}, tail.data(), tail.size() * 4);
}

// Prints the gRPC error when a call that should succeed fails.
inline ::testing::AssertionResult Ok(const grpc::Status& s) {
  if (s.ok()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "code " << s.error_code() << ": " << s.error_message();
}

inline std::vector<float> Actions(const seam::v1::InferResponse& response) {
  std::vector<float> out(response.actions().data().size() / 4);
  std::memcpy(out.data(), response.actions().data().data(), out.size() * 4);
  return out;
}

class ServiceTest : public ::testing::Test {
 protected:
  void StartServer(size_t queue = 64, int workers = 1) {
    ServerOptions o;
    o.engine.model_dir = TestDataPath("tiny");
    o.listen = "127.0.0.1:0";
    o.metrics_listen = "127.0.0.1:0";
    o.service.batching.queue_capacity = queue;
    o.service.workers = workers;
    auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = std::move(server).value();
    auto channel =
        grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials());
    stub_ = seam::v1::PolicyService::NewStub(channel);
    health_channel_ = channel;
  }
  void SetUp() override { StartServer(); }

  grpc::Status Call(const seam::v1::InferRequest& request, seam::v1::InferResponse* response, int deadline_ms = 10000) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(deadline_ms));
    return stub_->Infer(&context, request, response);
  }

  std::string HealthStatus() { return testing::HealthStatus(health_channel_); }

  std::unique_ptr<SeamServer> server_;
  std::unique_ptr<seam::v1::PolicyService::Stub> stub_;
  std::shared_ptr<grpc::Channel> health_channel_;
};

}  // namespace seam::testing
