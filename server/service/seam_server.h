// SeamServer: one seam-server process: the gRPC server (PolicyService, grpc.health.v1,
// reflection), the model, the workers, the session table and the /metrics endpoint.
//
// Contract
// - Start() binds the gRPC and metrics ports first (a port in use fails here, with the
//   address named), reports NOT_SERVING on health while `make_engine` loads the bundle
//   and the engine warms up, then SERVING. A missing or corrupt bundle fails Start with
//   the loader's message; the caller exits non-zero. The service library knows no LibTorch:
//   seam-server passes LoadTorchPolicyEngine (server/engine/engine_loader.h), tests may
//   pass any EngineFactory.
// - With options.openpi.listen set, the openpi endpoint binds with the other ports and
//   answers 503 at the upgrade until SERVING.
// - Drain(timeout): health NOT_SERVING, new Infer calls UNAVAILABLE, in-flight and queued
//   calls finish (those still running at the deadline are cancelled), openpi connections
//   close with 1001 once their in-flight request is answered, workers stop.
//   Idempotent. The destructor drains with a zero timeout.
// - With options.repository set, Start loads the repository instead of one bundle
//   (ModelManager: background loads, the poll, the memory budget); Start fails when no
//   version becomes ready. Health is SERVING while every model that has served still has a
//   READY version. ReloadRepository() (seam-server's SIGHUP) asks for a rescan now.
//   seam_model_version_state follows every state change.
// Thread-safety: Start/Drain/Wait from one controlling thread; port() from any.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "common/status.h"
#include "server/openpi/openpi_server.h"
#include "server/repository/model_manager.h"
#include "server/service/access_control.h"
#include "server/service/policy_engine.h"
#include "server/service/policy_service.h"
#include "server/sessions/session_store.h"

namespace seam {

// Everything one seam-server process is configured with: the one source of truth, which
// seam-server's flags (and --config files) bind to field by field, and which Start hands
// on to each part as it is. Ranges are checked where the part that owns them starts
// (ValidateBatchingOptions, ValidateServiceDefaults, TorchPolicyEngine::Create).
struct ServerOptions {
  // Loopback by default: serving other hosts is a decision (--listen 0.0.0.0:50051).
  std::string listen = "127.0.0.1:50051";
  std::string metrics_listen = "127.0.0.1:9464";  // empty disables /metrics
  TlsFiles tls;                                   // TLS / mutual TLS (access_control.h); none = plaintext
  // /metrics asks for the bearer token too (Prometheus: authorization.credentials_file);
  // needs service.auth_token. /healthz and the gRPC health service stay open for probes.
  bool metrics_require_token = false;
  int max_message_bytes = 16 << 20;
  EngineConfig engine;  // the bundle, its loading (device, checksums) and the engine
  // --model-repository: several models and versions instead of engine.model_dir (which
  // must then be empty); docs/model-repository.md.
  RepositoryOptions repository;
  bool model_control = false;      // --model-control: serve seam.v1.ModelControl (repository only)
  PolicyServiceOptions service;    // batching, workers, request defaults, the bearer token
  SessionStore::Options sessions;  // table size, idle eviction
  // openpi's WebSocket protocol on a second port (server/openpi/openpi_server.h); off while
  // openpi.listen is empty. It shares the token (as an Api-Key), the TLS files and the
  // message limit above.
  OpenpiServerOptions openpi;
};

class SeamServer {
 public:
  static Result<std::unique_ptr<SeamServer>> Start(const ServerOptions& options, const EngineFactory& make_engine);
  ~SeamServer();

  void Drain(std::chrono::milliseconds timeout);
  void ReloadRepository();   // no-op without a repository
  int port() const;          // the bound gRPC port
  int metrics_port() const;  // 0 when disabled
  int openpi_port() const;   // 0 when disabled

 private:
  struct Impl;
  explicit SeamServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace seam
