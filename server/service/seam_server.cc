#include "server/service/seam_server.h"

#include <algorithm>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "common/host_port.h"
#include "server/metrics/metrics_http_server.h"
#include "server/metrics/server_metrics.h"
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
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<MetricsHttpServer> http;
  // After `service`, so it is destroyed first: its connections end their sessions there.
  std::unique_ptr<OpenpiServer> openpi;
  std::atomic<bool> serving{false};
  int port = 0;
  bool drained = false;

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
  impl->server = builder.BuildAndStart();
  if (!impl->server || impl->port == 0) {
    return UnavailableError("cannot listen on " + options.listen + " (address in use, or not a valid HOST:PORT)");
  }
  impl->SetHealth(false);
  spdlog::info("gRPC listening on {} (port {}, {}{}); NOT_SERVING until the model is warm", options.listen,
               impl->port, options.tls.client_ca_file.empty() ? (options.tls.enabled() ? "TLS" : "plaintext") : "mutual TLS",
               options.service.auth_token.empty() ? "" : ", bearer token required");
  if (IsLoopbackListen(options.listen)) {
    spdlog::info("loopback only: robots on other hosts cannot connect; pass --listen 0.0.0.0:{} to serve them",
                 impl->port);
  } else if (!options.tls.enabled()) {
    spdlog::warn("serving {} without TLS: observations, actions{} cross the network in clear text; "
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
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<PolicyEngine> engine, make_engine(options.engine));
  const std::string model_name = engine->manifest().name;
  // Defaults that the bundle cannot honour are a configuration error, found now rather
  // than on every request that leaves the field unset.
  SEAM_RETURN_IF_ERROR(ValidateServiceDefaults(options.service.defaults, engine->manifest()));
  // Two whole requests at batch 1, so the first robot does not pay for graph
  // specialisation (pi05-small on the 2-core CPU: the first pass costs ~10 % more than the
  // second). Larger batches are not warmed: measured there, a first batch of 8 was no
  // slower than the second, and it would add 8× a request's time to every start.
  SEAM_RETURN_IF_ERROR(engine->WarmUp({1}));
  SEAM_RETURN_IF_ERROR(impl->service->SetEngine(std::move(engine)));
  impl->metrics->SetBuildInfo("", model_name);
  impl->SetHealth(true);
  spdlog::info("model {} loaded and warm in {:.1f} s; SERVING", model_name,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - load_start).count());
  return std::unique_ptr<SeamServer>(new SeamServer(std::move(impl)));
}

void SeamServer::Drain(std::chrono::milliseconds timeout) {
  if (!impl_ || impl_->drained) return;
  impl_->drained = true;
  impl_->SetHealth(false);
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
