// Retry policy for PolicyClient: which failed calls are sent again and how long to wait
// between attempts.
//
// Contract
// - Only UNAVAILABLE is ever retried: a replica warming up or draining (seam-server sends
//   it before any work starts), one that cannot be reached, or one lost mid-call. Every
//   other code is final, including DEADLINE_EXCEEDED (the caller's time is spent),
//   RESOURCE_EXHAUSTED (retrying a full queue at once only deepens it), CANCELLED, NOT_FOUND,
//   FAILED_PRECONDITION and ABORTED.
// - UNAVAILABLE does not prove that the request never ran. A replica killed mid-call
//   (SIGKILL, OOM kill, node loss) fails the calls in flight on it with UNAVAILABLE
//   (gRPC 1.51 on Linux: "Socket closed", for the call running and those queued behind
//   it; checked by tests/integration/replica_failover_test.cc), and by then it may have
//   computed the chunk. A client cannot tell "never sent" from "lost after it was sent":
//   only gRPC can, and it already retries such attempts transparently (an attempt never
//   written to a connection, or one the server's transport refused), whatever this policy
//   says. So PolicyClient retries UNAVAILABLE only for calls that are safe to repeat:
//   - Idempotent Infer requests (IsIdempotentInfer): those that carry explicit noise, a
//     `seed` or `initial_noise` (the `noise` oneof is set; seed 0 counts, presence is what
//     matters). The same noise, observation, prior and parameters give the same chunk on
//     any replica that runs the same bundle on the same kind of device with the same
//     thread settings, so a repeat returns what the lost attempt would have returned:
//     bit-for-bit with --max-batch-size 1 (tested on CPU); with dynamic batching a row's
//     rounding depends on the requests batched with it, so to float precision (1e-5).
//     A stateless request carries its prior (previous_tail) itself. A session request's
//     prior is pinned by session.chunk_id, which the server checks, so a repeat is
//     applied at most once: after the lost attempt committed, it gets FAILED_PRECONDITION
//     (stale chunk id); on a replica that died, NOT_FOUND (a session lives in one
//     replica's memory). Neither is retried. So stateless requests (previous_tail) are
//     what survives failover; a session whose replica died must be started again
//     (StartSession, then a first request without a prior).
//   - Infer requests without explicit noise are not retried by PolicyClient (only by
//     gRPC's transparent retries above): the lost attempt may have run, and the repeat
//     would be a new draw, not the same request again. Set a seed to make them fail over
//     (ChunkExecutor does by default: base_seed = 0).
//   - GetMetadata (read-only), StartSession and EndSession are retried. A repeat of a
//     session call that did run is fenced by the session table, never applied twice:
//     StartSession with a name gets ALREADY_EXISTS, EndSession NOT_FOUND; a repeated
//     StartSession with a server-drawn id leaves an unused session that idle eviction
//     removes.
// - Each attempt of an idempotent Infer carries the metadata "x-seam-idempotent: 1"
//   (kIdempotentMetadataKey), so that a proxy in front of the replicas can apply the same
//   rule: docker/envoy/envoy.yaml retries UNAVAILABLE and upstream resets only for those.
// - Delay before retry r (r = 0 for the first retry): d = min(max_backoff,
//   initial_backoff · multiplier^r), then scaled by a uniform factor in [1 − jitter,
//   1 + jitter] so that robots failing together do not retry in lockstep, and capped at
//   max_backoff again. Defaults: 50 ms, ×2, 1 s, ±20 %.
// - Retries never outlive the call's deadline: the caller stops when the next delay would
//   end past it (PolicyClient does this).
// Thread-safety: RetryOptions is a value and the functions are pure. A Backoff is one
// call's state: not thread-safe, use one per call. Nothing blocks.
#pragma once

#include <chrono>
#include <cstdint>
#include <random>

#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam {

// The metadata key (value "1") on every attempt of an idempotent Infer.
inline constexpr char kIdempotentMetadataKey[] = "x-seam-idempotent";

struct RetryOptions {
  int max_retries = 3;  // attempts after the first; 0 disables retries
  std::chrono::milliseconds initial_backoff{50};
  double backoff_multiplier = 2.0;
  std::chrono::milliseconds max_backoff{1000};
  double jitter = 0.2;  // fraction, in [0, 1]
};

// INVALID_ARGUMENT naming the field for negative counts or delays, a multiplier below 1,
// max_backoff below initial_backoff, or jitter outside [0, 1].
Status ValidateRetryOptions(const RetryOptions& options);

// True only for UNAVAILABLE: the one code that may be retried at all.
bool IsRetryable(StatusCode code);

// True when `request` carries explicit noise (seed or initial_noise): repeating it gives
// the same chunk, so it may be retried after an attempt that may have run.
bool IsIdempotentInfer(const seam::v1::InferRequest& request);

// Whether a call that failed with `code` may be sent again (the retry count and the
// deadline are checked separately): IsRetryable(code) and the call is safe to repeat
// (`repeatable`: GetMetadata, the session calls, an idempotent Infer).
bool IsRetryable(StatusCode code, bool repeatable);

// The delay before retry `retry` with the jitter factor given by `unit` in [-1, 1]
// (−1: the shortest, +1: the longest). Deterministic, for tests and for Backoff.
std::chrono::microseconds BackoffDelay(const RetryOptions& options, int retry, double unit);

// One call's sequence of delays, with its own random jitter.
class Backoff {
 public:
  Backoff(const RetryOptions& options, uint64_t seed) : options_(options), rng_(seed) {}

  // The delay before the next retry; advances the retry counter.
  std::chrono::microseconds Next();
  // Retries handed out so far.
  int retries() const { return retries_; }

 private:
  RetryOptions options_;
  std::mt19937_64 rng_;
  int retries_ = 0;
};

}  // namespace seam
