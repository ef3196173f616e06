#include "client/client_lib/testing/fake_policy_server.h"

#include <chrono>
#include <utility>

#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>

#include "client/client_lib/tensor_codec.h"

namespace seam::testing {

float FakeAction(uint64_t chunk_id, int row, int dim) {
  return static_cast<float>(chunk_id) * 100.0f + static_cast<float>(row) + 0.1f * static_cast<float>(dim);
}

FakePolicyService::FakePolicyService() {
  metadata_.set_model_name("fake");
  metadata_.set_model_config("tiny");
  metadata_.set_model_version("0123abcd");
  metadata_.set_horizon(6);
  metadata_.set_action_dim(8);
  metadata_.set_real_action_dim(2);
  metadata_.set_default_num_steps(4);
  metadata_.set_default_execute_steps(2);
  metadata_.add_cameras("base_0_rgb");
  metadata_.add_cameras("left_wrist_0_rgb");
  metadata_.set_image_size(224);
  metadata_.set_state_dim(2);
  metadata_.set_max_tokens(48);
  (*metadata_.mutable_dim_groups())["position"].add_dims(0);
  seam::v1::GuidanceDefaults* seam_defaults = metadata_.add_guidance_methods();
  seam_defaults->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  seam_defaults->set_name("seam");
  seam_defaults->set_lambda(0.1);
  seam_defaults->set_window(4);
  seam_defaults->set_dims("all");
  seam_defaults->set_schedule("linear");
  metadata_.set_default_guidance(seam::v1::GUIDANCE_METHOD_SEAM);
  metadata_.set_server_version("fake-0");
}

void FakePolicyService::set_metadata(const seam::v1::ModelMetadata& metadata) {
  std::lock_guard<std::mutex> lock(mutex_);
  metadata_ = metadata;
}

seam::v1::ModelMetadata FakePolicyService::metadata() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return metadata_;
}

void FakePolicyService::set_infer_handler(InferHandler handler) {
  std::lock_guard<std::mutex> lock(mutex_);
  handler_ = std::move(handler);
}

std::vector<seam::v1::InferRequest> FakePolicyService::infer_requests() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return requests_;
}

std::vector<std::string> FakePolicyService::ended_sessions() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return ended_;
}

grpc::Status FakePolicyService::DefaultInfer(const seam::v1::InferRequest& request, seam::v1::InferResponse* response) {
  uint64_t chunk_id = 0;
  int horizon = 0;
  int dims = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    chunk_id = next_chunk_id_++;
    horizon = metadata_.horizon();
    dims = metadata_.real_action_dim();
  }
  std::vector<float> actions;
  for (int h = 0; h < horizon; ++h) {
    for (int d = 0; d < dims; ++d) actions.push_back(FakeAction(chunk_id, h, d));
  }
  Result<seam::v1::Tensor> tensor = MakeFloatTensor(actions, {horizon, dims}, "actions");
  if (!tensor.ok()) return grpc::Status(grpc::StatusCode::INTERNAL, tensor.status().message());
  *response->mutable_actions() = std::move(tensor).value();
  response->set_chunk_id(chunk_id);
  response->set_seed(request.has_seed() ? request.seed() : 42);
  response->set_num_steps(request.has_num_steps() ? request.num_steps() : 4);
  response->set_request_id(request.request_id());
  response->mutable_guidance()->set_requested(request.guidance().method());
  response->mutable_guidance()->set_applied(request.has_previous_tail() || request.has_session()
                                                ? request.guidance().method()
                                                : seam::v1::GUIDANCE_METHOD_NONE);
  response->mutable_guidance()->set_inference_delay(request.inference_delay());
  response->mutable_timing()->set_total_us(1234);
  response->mutable_timing()->set_denoise_us(1000);
  return grpc::Status::OK;
}

grpc::Status FakePolicyService::GetMetadata(grpc::ServerContext*, const seam::v1::GetMetadataRequest* request,
                                            seam::v1::ModelMetadata* response) {
  ++metadata_calls_;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    metadata_requests_.push_back(*request);
  }
  *response = metadata();
  return grpc::Status::OK;
}

std::vector<seam::v1::GetMetadataRequest> FakePolicyService::metadata_requests() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return metadata_requests_;
}

grpc::Status FakePolicyService::Infer(grpc::ServerContext* context, const seam::v1::InferRequest* request,
                                      seam::v1::InferResponse* response) {
  ++infer_calls_;
  InferHandler handler;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    requests_.push_back(*request);
    handler = handler_;
  }
  if (handler) return handler(context, *request, response);
  return DefaultInfer(*request, response);
}

grpc::Status FakePolicyService::StartSession(grpc::ServerContext*, const seam::v1::StartSessionRequest* request,
                                             seam::v1::StartSessionResponse* response) {
  ++start_session_calls_;
  std::lock_guard<std::mutex> lock(mutex_);
  response->set_session_id(request->session_id().empty() ? "session-" + std::to_string(next_session_++)
                                                         : request->session_id());
  response->set_idle_timeout_ms(60000);
  return grpc::Status::OK;
}

grpc::Status FakePolicyService::EndSession(grpc::ServerContext*, const seam::v1::EndSessionRequest* request,
                                           seam::v1::EndSessionResponse*) {
  std::lock_guard<std::mutex> lock(mutex_);
  ended_.push_back(request->session_id());
  return grpc::Status::OK;
}

std::unique_ptr<FakePolicyServer> FakePolicyServer::Start() {
  // The default health service is what the real server registers; the client's health
  // checking (Watch) and CheckHealth (Check) talk to it.
  grpc::EnableDefaultHealthCheckService(true);
  std::unique_ptr<FakePolicyServer> fake(new FakePolicyServer());
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &fake->port_);
  builder.RegisterService(&fake->service_);
  // Like the real server: room for several raw camera images (gRPC's default is 4 MiB).
  builder.SetMaxReceiveMessageSize(64 * 1024 * 1024);
  fake->server_ = builder.BuildAndStart();
  if (!fake->server_ || fake->port_ == 0) return nullptr;
  fake->address_ = "127.0.0.1:" + std::to_string(fake->port_);
  fake->SetServing(true);
  return fake;
}

FakePolicyServer::~FakePolicyServer() {
  if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

void FakePolicyServer::SetServing(bool serving) {
  if (server_ && server_->GetHealthCheckService()) {
    server_->GetHealthCheckService()->SetServingStatus(serving);
  }
}

}  // namespace seam::testing
