// MetricsHttpServer: the small HTTP endpoint beside the gRPC port, for Prometheus scrapes
// (GET /metrics) and liveness probes (GET /healthz).
//
// Contract
// - GET /metrics answers 200 (after options.authorize_metrics, if set) with the render callback's text, Content-Type
//   "text/plain; version=0.0.4; charset=utf-8" (compressed when the scraper sends
//   Accept-Encoding, as Prometheus does). GET /healthz answers the health callback's HTTP
//   status and body as text/plain; with no health callback it answers 200 "ok". HEAD works
//   on both. Any other path is 404. A callback that throws gives a 500 and the server
//   keeps serving.
// - Start(host, port) has bound and is listening when it returns, so a connection made
//   after it is served. Port 0 picks an ephemeral port (for tests); the bound port is
//   returned. Errors: INVALID_ARGUMENT for an empty host or a port outside [0, 65535];
//   FAILED_PRECONDITION if already started; UNAVAILABLE naming "host:port" and the OS
//   reason when it cannot bind, e.g. a port in use. (SO_REUSEPORT is deliberately not
//   set, unlike cpp-httplib's default, so a second server on a live port fails instead of
//   silently sharing its connections; SO_REUSEADDR is, so a restart need not wait out
//   TIME_WAIT.)
// - Serving runs on its own threads: one listener plus `worker_threads` workers; Start
//   never blocks beyond the bind. Callbacks run on the workers, possibly concurrently, so
//   they must be thread-safe (MetricsRegistry::RenderPrometheusText is).
// - Stop() closes the listener, lets in-flight requests finish and joins every thread.
//   An idle client connection is dropped after `timeout_seconds`, which bounds how long
//   Stop can wait. Stop is idempotent, the destructor calls it, and Start may be called
//   again after it.
// - SIGPIPE is blocked on this server's own threads (cpp-httplib 0.11 sends without
//   MSG_NOSIGNAL), so a scraper hanging up mid-response cannot kill the process; the
//   process-wide signal disposition is left alone.
// Thread-safety: Start, Stop and port() may be called from any thread; they serialize on
// an internal mutex. Never call Stop from inside a callback: it would wait for itself.
#pragma once

#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "common/status.h"

namespace seam {

struct HealthResponse {
  int http_status = 200;  // e.g. 503 while warming up or draining
  std::string body = "ok";
};

struct MetricsHttpServerOptions {
  int worker_threads = 2;   // scrapes are rare and rendering is fast
  int timeout_seconds = 2;  // idle keep-alive, read and write timeouts
  // Null: /metrics is open. Otherwise called with the request's Authorization header (absent:
  // nullopt); false answers 401 with `WWW-Authenticate: Bearer` and no metrics. /healthz
  // is never guarded: liveness probes carry no credentials.
  std::function<bool(std::optional<std::string_view> authorization)> authorize_metrics;
};

class MetricsHttpServer {
 public:
  using RenderFn = std::function<std::string()>;
  using HealthFn = std::function<HealthResponse()>;

  // `render` must be non-null; `health` may be null (then /healthz is always 200 "ok").
  explicit MetricsHttpServer(RenderFn render, HealthFn health = nullptr, MetricsHttpServerOptions options = {});
  ~MetricsHttpServer();
  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  Result<int> Start(const std::string& host, int port);
  void Stop();

  // The bound port while started, else 0.
  int port() const;

  static constexpr const char* kMetricsContentType = "text/plain; version=0.0.4; charset=utf-8";

 private:
  struct Running;  // the cpp-httplib server and its listener thread, kept out of this header

  RenderFn render_;
  HealthFn health_;
  MetricsHttpServerOptions options_;
  mutable std::mutex mu_;
  std::unique_ptr<Running> running_;  // guarded by mu_; null while stopped
};

}  // namespace seam
