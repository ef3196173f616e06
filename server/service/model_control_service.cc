#include "server/service/model_control_service.h"

#include <optional>
#include <string_view>
#include <thread>

#include <spdlog/spdlog.h>

#include "proto/grpc_status.h"
#include "server/service/policy_service.h"
#include "server/service/access_control.h"

namespace seam {
namespace {

grpc::ServerUnaryReactor* Finish(grpc::CallbackServerContext* context, const Status& status) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(status));
  return reactor;
}

std::string Peer(grpc::CallbackServerContext* context) { return context->peer(); }

}  // namespace

ModelControlService::ModelControlService(ModelManager* manager, const ServedModels* models, std::string auth_token)
    : manager_(manager), models_(models), auth_token_(std::move(auth_token)) {}

ModelControlService::~ModelControlService() {
  // A reload in progress wakes up when the manager stops; wait for its reply to be sent.
  std::unique_lock lock(threads_mu_);
  threads_done_.wait(lock, [this] { return running_ == 0; });
}

Status ModelControlService::Authenticate(grpc::CallbackServerContext* context) const {
  return CheckCallToken(*context, auth_token_);
}

grpc::ServerUnaryReactor* ModelControlService::ListModels(grpc::CallbackServerContext* context,
                                                          const seam::v1::ListModelsRequest* request,
                                                          seam::v1::ListModelsResponse* response) {
  if (Status auth = Authenticate(context); !auth.ok()) return Finish(context, auth);
  for (const ModelVersionInfo& info : models_->List()) {
    if (!request->model_name().empty() && info.name != request->model_name()) continue;
    FillModelVersionStatus(info, response->add_models());
  }
  response->set_memory_budget_bytes(manager_->budget_bytes());
  response->set_memory_used_bytes(models_->EstimatedBytesInUse());
  return Finish(context, Status::Ok());
}

grpc::ServerUnaryReactor* ModelControlService::LoadModel(grpc::CallbackServerContext* context,
                                                         const seam::v1::LoadModelRequest* request,
                                                         seam::v1::LoadModelResponse* response) {
  if (Status auth = Authenticate(context); !auth.ok()) return Finish(context, auth);
  Result<ModelVersionInfo> info = manager_->Load(request->model_name(), request->version());
  spdlog::info("ModelControl.LoadModel {} v{} from {}: {}", request->model_name(), request->version(), Peer(context),
               info.ok() ? ModelVersionStateName(info->state) : info.status().ToString());
  if (!info.ok()) return Finish(context, info.status());
  FillModelVersionStatus(*info, response->mutable_status());
  return Finish(context, Status::Ok());
}

grpc::ServerUnaryReactor* ModelControlService::UnloadModel(grpc::CallbackServerContext* context,
                                                           const seam::v1::UnloadModelRequest* request,
                                                           seam::v1::UnloadModelResponse* response) {
  if (Status auth = Authenticate(context); !auth.ok()) return Finish(context, auth);
  Result<ModelVersionInfo> info = manager_->Unload(request->model_name(), request->version());
  spdlog::info("ModelControl.UnloadModel {} v{} from {}: {}", request->model_name(), request->version(), Peer(context),
               info.ok() ? "unloading" : info.status().ToString());
  if (!info.ok()) return Finish(context, info.status());
  FillModelVersionStatus(*info, response->mutable_status());
  return Finish(context, Status::Ok());
}

grpc::ServerUnaryReactor* ModelControlService::SetVersionLabel(grpc::CallbackServerContext* context,
                                                               const seam::v1::SetVersionLabelRequest* request,
                                                               seam::v1::SetVersionLabelResponse* /*response*/) {
  if (Status auth = Authenticate(context); !auth.ok()) return Finish(context, auth);
  Status set = manager_->SetLabel(request->model_name(), request->label(), request->version());
  spdlog::info("ModelControl.SetVersionLabel {} {}={} from {}: {}", request->model_name(), request->label(),
               request->version(), Peer(context), set.ok() ? "OK" : set.ToString());
  return Finish(context, set);
}

grpc::ServerUnaryReactor* ModelControlService::ReloadRepository(grpc::CallbackServerContext* context,
                                                                const seam::v1::ReloadRepositoryRequest* /*request*/,
                                                                seam::v1::ReloadRepositoryResponse* response) {
  if (Status auth = Authenticate(context); !auth.ok()) return Finish(context, auth);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // A reconcile may load versions for minutes: wait for it off gRPC's callback threads.
  {
    std::lock_guard lock(threads_mu_);
    ++running_;
  }
  std::thread([this, reactor, response, peer = Peer(context)] {
    Result<ReloadReport> report = manager_->ReloadNow();
    spdlog::info("ModelControl.ReloadRepository from {}: {}", peer, report.ok() ? "OK" : report.status().ToString());
    if (report.ok()) {
      for (const ModelVersionInfo& info : models_->List()) FillModelVersionStatus(info, response->add_models());
      for (const std::string& s : report->skipped) response->add_skipped(s);
    }
    reactor->Finish(ToGrpcStatus(report.ok() ? Status::Ok() : report.status()));
    std::lock_guard lock(threads_mu_);
    --running_;
    threads_done_.notify_all();
  }).detach();
  return reactor;
}

}  // namespace seam
