// OpenpiServer: seam-server's second front door, for robot code written against openpi's
// WebSocket client (`WebsocketClientPolicy`): the protocol of openpi's serve_policy.py, on
// Boost.Beast, calling the same PolicyService as gRPC (docs/openpi.md).
//
// Contract
// - Start binds `options.listen` at once (a port in use fails here, naming the address) and
//   serves on its own I/O threads. Each TCP connection, after the TLS handshake when TLS is
//   configured, sends one HTTP request within `handshake_timeout`:
//   - `GET /healthz`: 200 "OK\n" while `serving()` is true, 503 "NOT_SERVING\n" otherwise;
//   - a WebSocket upgrade: checked for the Api-Key (401), the server being ready and not
//     draining (503), the connection limit (503) and the URI's query options (400 naming the
//     option); then accepted;
//   - anything else: 404, or 400 for a request that is not HTTP.
// - On an accepted connection the server sends the metadata frame (a msgpack map), then
//   answers each binary observation frame with one result frame, strictly alternating. The
//   connection is a server session: each request is joined to the unexecuted tail of the
//   chunk last sent on it, unless an episode boundary rule says it starts fresh
//   (OpenpiEpisodeRules). The result's "actions" are float32 [H, real_action_dim] in robot
//   units.
// - A batched frame ({"batch": [obs_0, ...]}, at most `max_batch` rows) is answered with
//   actions [B, H, real_action_dim]. Row i of a connection's batched frames is environment i,
//   with its own server session, last chunk and episode rules, apart from the single frames'
//   episode. Its rows are submitted to the service as separate requests (so they batch with
//   each other and with gRPC traffic), and the reply waits for all of them. A refused frame
//   moves no row's episode state; a batch of B rows ends the episodes of rows B and up.
// - Errors are openpi's: a text frame with the message, then close code 1011. A frame over
//   `max_message_bytes` is closed with 1009. Other connections are not affected.
// - Drain(timeout) (BeginDrain is its first half, which returns at once): stops accepting; connections waiting for
// their next frame are closed
//   with 1001 at once, those with a request in flight after its result is sent; any left at
//   the deadline are closed without a handshake. Idempotent; the destructor drains with a
//   zero timeout. Call it before the service's workers stop, so in-flight results arrive.
// Thread-safety: Start, Drain and the destructor from one controlling thread; port() and
// active_connections() from any.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "common/status.h"
#include "server/metrics/server_metrics.h"
#include "server/openpi/openpi_session.h"
#include "server/service/access_control.h"
#include "server/service/policy_service.h"

namespace seam {

struct OpenpiServerOptions {
  // HOST:PORT; empty = the endpoint is off (the default). Loopback unless told otherwise,
  // as for gRPC.
  std::string listen;
  OpenpiSessionDefaults session;  // K, the episode gap
  int max_connections = 64;
  // Rows a batched frame may hold (--openpi-max-batch); each row holds a server session.
  int max_batch = 32;
  std::chrono::milliseconds handshake_timeout{10000};  // TCP accept to the upgrade's end
  // No frame and no pong for this long closes the connection; Beast pings at half of it,
  // so a half-open TCP connection cannot hold a slot. openpi's client answers pings.
  std::chrono::seconds idle_timeout{300};
  int io_threads = 2;
};

// What the endpoint shares with the gRPC side of the process (not owned; they outlive it).
struct OpenpiServerDeps {
  PolicyService* service = nullptr;
  ServerMetrics* metrics = nullptr;  // may be null
  std::function<bool()> serving;     // health: true while the model is SERVING
  std::string auth_token;            // "" = no key check
  TlsFiles tls;                      // none = plain ws://
  int max_message_bytes = 16 << 20;
};

class OpenpiServer {
 public:
  static Result<std::unique_ptr<OpenpiServer>> Start(const OpenpiServerOptions& options, OpenpiServerDeps deps);
  ~OpenpiServer();
  OpenpiServer(const OpenpiServer&) = delete;
  OpenpiServer& operator=(const OpenpiServer&) = delete;

  // Drain's first half, without waiting: stop accepting, close idle connections.
  void BeginDrain();
  void Drain(std::chrono::milliseconds timeout);
  int port() const;
  int active_connections() const;

  struct Impl;

 private:
  explicit OpenpiServer(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace seam
