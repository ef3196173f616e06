#include "server/service/seam_server.h"

#include <algorithm>
#include <mutex>
#include <set>
#include <utility>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "common/host_port.h"
#include "server/metrics/metrics_http_server.h"
#include "server/metrics/server_metrics.h"
#include "server/service/model_control_service.h"
#include "server/service/policy_service.h"

namespace seam {
namespace {

constexpr const char* kServiceName = "seam.v1.PolicyService";

}  // namespace

struct SeamServer::Impl {
  ServerOptions options;
  std::unique_ptr<ServerMetrics> metrics;
  std::unique_ptr<SessionStore> sessions;
  std::unique_ptr<PolicyService> service;
  std::unique_ptr<ModelManager> manager;  // --model-repository only
  std::unique_ptr<ModelControlService> control;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<MetricsHttpServer> http;
  // After `service`, so it is destroyed first: its connections end their sessions there.
  std::unique_ptr<OpenpiServer> openpi;
  std::atomic<bool> serving{false};
  std::atomic<bool> loaded{false};  // the first load is done: health follows the table
  std::atomic<bool> drained_flag{false};
  int port = 0;
  bool drained = false;
  std::mutex gauge_mu;
  std::set<std::pair<std::string, int64_t>> exported;  // versions with state series; guarded by gauge_mu

  // After every change in the table: the state gauge, and health once loading is done.
  void OnModelsChanged() {
    // Once draining, nothing is reported: the service's table is about to be destroyed, and
    // its last versions are released while it is (their callbacks land here).
    if (drained_flag.load()) return;
    const std::vector<ModelVersionInfo> listed = service->models().List();
    {
      std::lock_guard lock(gauge_mu);
      std::set<std::pair<std::string, int64_t>> now;
      for (const ModelVersionInfo& info : listed) {
        metrics->SetModelVersionState(info.name, info.version, ModelVersionStateName(info.state));
        now.emplace(info.name, info.version);
      }
      for (const auto& [name, version] : exported) {
        if (now.count({name, version}) == 0) metrics->RemoveModelVersion(name, version);
      }
      exported = std::move(now);
    }
    if (loaded.load() && !drained_flag.load()) {
      const bool up = service->models().AllModelsServing();
      if (up != serving.load()) {
        spdlog::log(up ? spdlog::level::info : spdlog::level::warn, "health: {}",
                    up ? "SERVING" : "NOT_SERVING (a model has no ready version)");
      }
      SetHealth(up);
    }
  }

  void SetHealth(bool up) {
    serving.store(up);
    if (!server) return;
    grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
    if (!health) return;
    health->SetServingStatus(up);
    health->SetServingStatus(kServiceName, up);
  }
};

SeamServer::SeamServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SeamServer::~SeamServer() { Drain(std::chrono::milliseconds(0)); }

int SeamServer::port() const { return impl_->port; }
int SeamServer::metrics_port() const { return impl_->http ? impl_->http->port() : 0; }
int SeamServer::openpi_port() const { return impl_->openpi ? impl_->openpi->port() : 0; }

Result<std::unique_ptr<SeamServer>> SeamServer::Start(const ServerOptions& options, const EngineFactory& make_engine) {
  if (!make_engine) return InvalidArgumentError("SeamServer::Start needs an engine factory");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  SEAM_ASSIGN_OR_RETURN(impl->metrics, ServerMetrics::Create());
  impl->sessions = std::make_unique<SessionStore>(options.sessions);
  SEAM_RETURN_IF_ERROR(ValidateBatchingOptions(options.service.batching));
  impl->service = std::make_unique<PolicyService>(options.service, impl->sessions.get(), impl->metrics.get());
  if (options.repository.enabled() && !options.engine.model_dir.empty()) {
    return InvalidArgumentError("--model and --model-repository are exclusive: name one");
  }
  if (options.model_control && !options.repository.enabled()) {
    return InvalidArgumentError("--model-control needs --model-repository (a --model server has one fixed version)");
  }
  {
    Impl* raw = impl.get();
    impl->service->models().set_on_change([raw] { raw->OnModelsChanged(); });
  }
  if (options.repository.enabled()) {
    ModelManagerDeps deps;
    deps.models = &impl->service->models();
    deps.engine = options.engine;
    deps.make_engine = make_engine;
    PolicyService* service = impl->service.get();
    deps.accept = [service](const PolicyEngine& engine) { return service->AcceptEngine(engine); };
    Impl* raw = impl.get();
    deps.on_released = [raw](const std::string&, int64_t) { raw->OnModelsChanged(); };
    SEAM_ASSIGN_OR_RETURN(impl->manager, ModelManager::Create(options.repository, std::move(deps)));
    if (options.model_control) {
      impl->control = std::make_unique<ModelControlService>(impl->manager.get(), &impl->service->models(),
                                                            options.service.auth_token);
    }
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  SEAM_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ServerCredentials> credentials, MakeServerCredentials(options.tls));
  builder.AddListeningPort(options.listen, credentials, &impl->port);
  // gRPC sets SO_REUSEPORT by default, which would let a second server bind a port that is
  // in use and silently split the traffic; a port conflict must be a startup error.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  builder.RegisterService(impl->service.get());
  if (impl->control) builder.RegisterService(impl->control.get());
  impl->server = builder.BuildAndStart();
  if (!impl->server || impl->port == 0) {
    return UnavailableError("cannot listen on " + options.listen + " (address in use, or not a valid HOST:PORT)");
  }
  impl->SetHealth(false);
  spdlog::info("gRPC listening on {} (port {}, {}{}); NOT_SERVING until the model is warm", options.listen, impl->port,
               options.tls.client_ca_file.empty() ? (options.tls.enabled() ? "TLS" : "plaintext") : "mutual TLS",
               options.service.auth_token.empty() ? "" : ", bearer token required");
  if (IsLoopbackListen(options.listen)) {
    spdlog::info("loopback only: robots on other hosts cannot connect; pass --listen 0.0.0.0:{} to serve them",
                 impl->port);
  } else if (!options.tls.enabled()) {
    spdlog::warn(
        "serving {} without TLS: observations, actions{} cross the network in clear text; "
        "pass --tls-cert and --tls-key",
        options.listen, options.service.auth_token.empty() ? "" : " and the bearer token");
  }

  if (!options.metrics_listen.empty()) {
    // Port 0 asks for a free port (the tests' choice).
    SEAM_ASSIGN_OR_RETURN(
        const HostPort host_port,
        SplitHostPort(options.metrics_listen, "--metrics '" + options.metrics_listen + "' is not HOST:PORT", 0));
    Impl* raw = impl.get();
    MetricsHttpServerOptions http_options;
    if (options.metrics_require_token) {
      if (options.service.auth_token.empty()) {
        return InvalidArgumentError("--metrics-require-token needs a token: --auth-token-file or $SEAM_AUTH_TOKEN");
      }
      http_options.authorize_metrics = [token = options.service.auth_token](std::optional<std::string_view> header) {
        return CheckBearerToken(header, token).ok();
      };
    }
    impl->http = std::make_unique<MetricsHttpServer>(
        [raw] { return raw->metrics->RenderPrometheusText(); },
        [raw] {
          return raw->serving.load() ? HealthResponse{200, "SERVING\n"} : HealthResponse{503, "NOT_SERVING\n"};
        },
        http_options);
    Result<int> bound = impl->http->Start(host_port.host, host_port.port);
    if (!bound.ok()) return bound.status().WithContext("--metrics");
    spdlog::info("metrics on http://{}:{}/metrics", host_port.host, *bound);
  }

  if (!options.openpi.listen.empty()) {
    OpenpiServerDeps deps;
    deps.service = impl->service.get();
    deps.metrics = impl->metrics.get();
    Impl* raw = impl.get();
    deps.serving = [raw] { return raw->serving.load(); };
    deps.auth_token = options.service.auth_token;
    deps.tls = options.tls;
    deps.max_message_bytes = options.max_message_bytes;
    SEAM_ASSIGN_OR_RETURN(impl->openpi, OpenpiServer::Start(options.openpi, std::move(deps)));
    if (!IsLoopbackListen(options.openpi.listen) && !options.tls.enabled()) {
      spdlog::warn("openpi endpoint {} without TLS: observations and actions cross the network in clear text",
                   options.openpi.listen);
    }
  }

  const auto load_start = std::chrono::steady_clock::now();
  std::string model_name;
  if (impl->manager) {
    impl->service->StartWorkers();
    SEAM_RETURN_IF_ERROR(impl->manager->LoadInitial());
    model_name = impl->service->models().DefaultModel();
    if (impl->control) spdlog::info("seam.v1.ModelControl enabled (--model-control)");
  } else {
    SEAM_ASSIGN_OR_RETURN(std::unique_ptr<PolicyEngine> engine, make_engine(options.engine));
    model_name = engine->manifest().name;
    // Two whole requests at batch 1, so the first robot does not pay for graph
    // specialisation (pi05-small on the 2-core CPU: the first pass costs ~10 % more than
    // the second). Larger batches are not warmed: measured there, a first batch of 8 was no
    // slower than the second, and it would add 8× a request's time to every start.
    SEAM_RETURN_IF_ERROR(engine->WarmUp({1}));
    SEAM_RETURN_IF_ERROR(impl->service->SetEngine(std::move(engine), options.engine.model_dir));
  }
  impl->metrics->SetBuildInfo("", model_name);
  impl->loaded.store(true);
  impl->OnModelsChanged();
  spdlog::info("{} loaded and warm in {:.1f} s; {}", impl->manager ? "repository" : "model " + model_name,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - load_start).count(),
               impl->serving.load() ? "SERVING" : "NOT_SERVING");
  return std::unique_ptr<SeamServer>(new SeamServer(std::move(impl)));
}

void SeamServer::ReloadRepository() {
  if (impl_ && impl_->manager) impl_->manager->RequestReload();
}

void SeamServer::Drain(std::chrono::milliseconds timeout) {
  if (!impl_ || impl_->drained) return;
  impl_->drained = true;
  impl_->drained_flag.store(true);
  impl_->SetHealth(false);
  // No new loads or unloads while draining; a load in progress finishes first.
  if (impl_->manager) impl_->manager->Stop();
  impl_->service->BeginDrain();
  if (impl_->openpi) impl_->openpi->BeginDrain();
  spdlog::info("draining: finishing in-flight requests (up to {} ms)", timeout.count());
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  impl_->server->Shutdown(std::chrono::system_clock::now() + timeout);
  if (impl_->openpi) {
    // Before the workers stop: openpi requests still in flight get their results sent.
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    impl_->openpi->Drain(std::max(left, std::chrono::milliseconds(0)));
  }
  impl_->service->StopWorkers();
  if (impl_->http) impl_->http->Stop();
  spdlog::info("drained");
}

}  // namespace seam
