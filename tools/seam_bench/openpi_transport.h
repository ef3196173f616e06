// OpenpiTransport: a synchronous client of seam-server's openpi endpoint (docs/openpi.md) for
// one virtual robot of `seam-bench load --protocol openpi`, so that the load tester sends the
// same seam.v1.InferRequest over openpi's WebSocket/msgpack protocol as over gRPC and the two
// transports can be compared in one run.
//
// Contract
// - Connect(options) opens ws://HOST:PORT/?QUERY (Boost.Beast), with "Authorization: Api-Key
//   <key>" when a key is given, and reads the metadata frame the server sends first; the
//   whole of it, TCP connect included, within options.timeout. A refused upgrade is a Status
//   by its HTTP code (400 INVALID_ARGUMENT, 401 UNAUTHENTICATED, 403 PERMISSION_DENIED, 503
//   UNAVAILABLE, others UNKNOWN) with the server's body as the message; an unreachable port
//   or a connection lost UNAVAILABLE; a timeout DEADLINE_EXCEEDED.
// - Infer(request, timeout) sends one observation frame and waits for its answer, both
//   within `timeout` (Beast's stream timeout; an expiry drops the connection). The request
//   becomes openpi's observation map (EncodeOpenpiObservation):
//     images[i].pixels (uint8 [H, W, 3]) -> "observation/<camera>", an ndarray map "|u1";
//     observation.state -> "observation/state", an ndarray map of its dtype ("<f4", "<f8",
//       "<i8", "|u1") and shape;
//     observation.prompt -> "prompt" (str, always sent);
//     guidance.method -> "seam/method" (its name; left out when UNSPECIFIED: the server's
//       default);
//     seed -> "seam/seed".
//   An ndarray map is openpi's msgpack_numpy layout: BIN keys "__ndarray__" (true), "data"
//   (the tensor's bytes as they are: little-endian, C order), "dtype" (str), "shape".
//   request_id is dropped (the protocol has none). What openpi cannot carry per request is
//   INVALID_ARGUMENT naming the field, not silently dropped: encoded (JPEG/PNG) images, a
//   previous_tail or session (the connection is the session: the server joins each request
//   to the chunk it sent last, K = the URI's `execute`), initial_noise, num_steps,
//   inference_delay and guidance parameters other than the method (they go in the URI).
// - InferBatch(requests, timeout) sends them as one batched frame, {"batch": [obs_0, ...]}
//   (each element as above; a refusal names its element, "batch[2]: ..."), and returns one
//   InferResponse per row, in order. The server joins row i to the chunk row i got last.
// - The wire format is the server's own (server/openpi/openpi_wire.h). The result map
//   becomes an InferResponse (DecodeOpenpiResult; DecodeOpenpiBatchResult per row of a
//   batched one): "actions" (an ndarray map "<f4" [H, D], or [B, H, D] for a batch,
//   required) -> actions float32 [H, D]; "chunk_id"; "seam" -> guidance requested / applied
//   (by name; an unknown name is UNSPECIFIED), skipped_reason, lambda, window;
//   "server_timing.infer_ms" -> timing.total_us (rounded µs), "server_timing.model_batch"
//   -> timing.batch_size. The keys other than "actions" are optional, so a plain openpi
//   server can be measured too; no other ServerTiming field is filled. A malformed result,
//   or one whose shape does not match the request (a batch for a single observation, or
//   another row count), is INTERNAL.
// - A text frame is the server's error (openpi's convention, followed by close 1011): the
//   Status is OpenpiErrorStatus(text), "CODE: message" as seam-server writes it parsed back
//   into its code and message (text without a known code prefix: UNKNOWN, the whole text).
//   After any failure but an encoding error the connection is closed: connected() turns
//   false and later calls are UNAVAILABLE; the caller connects again (a new connection is a
//   new server session, so its first request is not joined).
// Thread-safety: one OpenpiTransport belongs to one thread at a time (one I/O context per
// connection, no locking). The free functions are pure.
// Blocking: Connect and Infer block until done or their timeout.
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "seam/v1/policy.pb.h"

namespace seam::load {

struct OpenpiConnectOptions {
  std::string host;
  int port = 0;
  std::string query;    // the URI's query string without '?', e.g. "execute=5"; "" = none
  std::string api_key;  // sent as "Authorization: Api-Key <key>"; "" = no header
  std::chrono::milliseconds timeout{10000};
};

// What the metadata frame says, as far as the load tester uses it. Keys a server leaves out
// stay 0 / empty (openpi's own server sends whatever its policy's metadata holds).
struct OpenpiServerInfo {
  std::string model_name;
  std::string protocol;  // "openpi" from seam-server
  int horizon = 0;
  int action_dim = 0;
  int execute_steps = 0;  // K on this connection
  int max_batch = 0;      // rows a batched frame may hold; 0: the server takes none
};

Result<std::string> EncodeOpenpiObservation(const seam::v1::InferRequest& request);
Result<std::string> EncodeOpenpiBatchObservation(const std::vector<seam::v1::InferRequest>& requests);
Result<seam::v1::InferResponse> DecodeOpenpiResult(std::string_view frame);
Result<std::vector<seam::v1::InferResponse>> DecodeOpenpiBatchResult(std::string_view frame, size_t rows);
// INTERNAL when `frame` is not a msgpack map.
Result<OpenpiServerInfo> DecodeOpenpiMetadata(std::string_view frame);
Status OpenpiErrorStatus(std::string_view text);

class OpenpiTransport {
 public:
  static Result<std::unique_ptr<OpenpiTransport>> Connect(const OpenpiConnectOptions& options);
  // Closes the connection (close code 1000) when it is still open; does not wait long.
  ~OpenpiTransport();
  OpenpiTransport(const OpenpiTransport&) = delete;
  OpenpiTransport& operator=(const OpenpiTransport&) = delete;

  Result<seam::v1::InferResponse> Infer(const seam::v1::InferRequest& request, std::chrono::milliseconds timeout);
  Result<std::vector<seam::v1::InferResponse>> InferBatch(const std::vector<seam::v1::InferRequest>& requests,
                                                          std::chrono::milliseconds timeout);

  bool connected() const;
  const OpenpiServerInfo& server_info() const;

  struct Impl;

 private:
  explicit OpenpiTransport(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace seam::load
