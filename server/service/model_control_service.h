// ModelControlService: seam.v1.ModelControl (proto/seam/v1/model_control.proto) over a
// ModelManager: list, load, unload, label, reload. seam-server registers it only with
// --model-control, and only over a --model-repository.
//
// Contract
// - Every call first checks the bearer token as PolicyService does (mutual TLS, when
//   configured, is the server's, so it covers this service too): UNAUTHENTICATED without it.
// - Loads are asynchronous (the reply says LOADING); ReloadRepository waits for a fresh
//   reconcile, loads included (up to 10 minutes, then DEADLINE_EXCEEDED).
// - Errors are the manager's, with the field named (model_name, version, label).
// - Each call is logged with its outcome: operators must be able to tell who changed what.
// Thread-safety: gRPC calls the handlers from many threads; the manager is thread-safe.
#pragma once

#include <condition_variable>
#include <mutex>
#include <string>

#include <grpcpp/grpcpp.h>

#include "seam/v1/model_control.grpc.pb.h"
#include "server/repository/model_manager.h"
#include "server/repository/served_models.h"

namespace seam {

class ModelControlService final : public seam::v1::ModelControl::CallbackService {
 public:
  // `manager` and `models` are not owned and must outlive the service.
  ModelControlService(ModelManager* manager, const ServedModels* models, std::string auth_token);
  ~ModelControlService() override;

  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* context, const seam::v1::ListModelsRequest* request,
                                       seam::v1::ListModelsResponse* response) override;
  grpc::ServerUnaryReactor* LoadModel(grpc::CallbackServerContext* context, const seam::v1::LoadModelRequest* request,
                                      seam::v1::LoadModelResponse* response) override;
  grpc::ServerUnaryReactor* UnloadModel(grpc::CallbackServerContext* context,
                                        const seam::v1::UnloadModelRequest* request,
                                        seam::v1::UnloadModelResponse* response) override;
  grpc::ServerUnaryReactor* SetVersionLabel(grpc::CallbackServerContext* context,
                                            const seam::v1::SetVersionLabelRequest* request,
                                            seam::v1::SetVersionLabelResponse* response) override;
  grpc::ServerUnaryReactor* ReloadRepository(grpc::CallbackServerContext* context,
                                             const seam::v1::ReloadRepositoryRequest* request,
                                             seam::v1::ReloadRepositoryResponse* response) override;

 private:
  Status Authenticate(grpc::CallbackServerContext* context) const;

  ModelManager* manager_;
  std::mutex threads_mu_;
  std::condition_variable threads_done_;
  int running_ = 0;  // ReloadRepository threads still to reply; guarded by threads_mu_
  const ServedModels* models_;
  std::string auth_token_;
};

}  // namespace seam
