// Retry policy for PolicyClient: which failures are retried and how long to wait between
// attempts.
//
// Contract
// - Only UNAVAILABLE is retried (a replica warming up, draining, or not reachable): the
//   request never ran, so sending it again is safe. Every other code is final, including
//   DEADLINE_EXCEEDED (the caller's time is spent) and RESOURCE_EXHAUSTED (retrying a full
//   queue at once only deepens it).
// - Delay before retry r (r = 0 for the first retry): d = min(max_backoff,
//   initial_backoff · multiplier^r), then scaled by a uniform factor in [1 − jitter,
//   1 + jitter] so that robots failing together do not retry in lockstep, and capped at
//   max_backoff again. Defaults: 50 ms, ×2, 1 s, ±20 %.
// - Retries never outlive the call's deadline: the caller stops when the next delay would
//   end past it (PolicyClient does this).
// Thread-safety: RetryOptions is a value. A Backoff is one call's state: not thread-safe,
// use one per call. Nothing blocks.
#pragma once

#include <chrono>
#include <cstdint>
#include <random>

#include "server/common/status.h"

namespace seam {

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

// True only for UNAVAILABLE.
bool IsRetryable(StatusCode code);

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
