#include "client/client_lib/retry_policy.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam {

Status ValidateRetryOptions(const RetryOptions& options) {
  if (options.max_retries < 0) {
    return InvalidArgumentError("retry.max_retries must be >= 0, got " + std::to_string(options.max_retries));
  }
  if (options.initial_backoff.count() < 0) {
    return InvalidArgumentError("retry.initial_backoff must be >= 0 ms");
  }
  if (!(options.backoff_multiplier >= 1.0) || !std::isfinite(options.backoff_multiplier)) {
    return InvalidArgumentError("retry.backoff_multiplier must be a finite number >= 1, got " +
                                std::to_string(options.backoff_multiplier));
  }
  if (options.max_backoff < options.initial_backoff) {
    return InvalidArgumentError("retry.max_backoff (" + std::to_string(options.max_backoff.count()) +
                                " ms) must be >= retry.initial_backoff (" +
                                std::to_string(options.initial_backoff.count()) + " ms)");
  }
  if (!(options.jitter >= 0.0 && options.jitter <= 1.0)) {
    return InvalidArgumentError("retry.jitter must be in [0, 1], got " + std::to_string(options.jitter));
  }
  return Status::Ok();
}

bool IsRetryable(StatusCode code) { return code == StatusCode::kUnavailable; }

bool IsIdempotentInfer(const seam::v1::InferRequest& request) {
  return request.noise_case() != seam::v1::InferRequest::NOISE_NOT_SET;
}

bool IsRetryable(StatusCode code, bool repeatable) { return repeatable && IsRetryable(code); }

std::chrono::microseconds BackoffDelay(const RetryOptions& options, int retry, double unit) {
  const double max_us =
      static_cast<double>(std::chrono::duration_cast<std::chrono::microseconds>(options.max_backoff).count());
  const double initial_us =
      static_cast<double>(std::chrono::duration_cast<std::chrono::microseconds>(options.initial_backoff).count());
  // pow can overflow to inf for a large retry count; min() against max_us keeps it finite.
  const double grown = initial_us * std::pow(options.backoff_multiplier, static_cast<double>(std::max(retry, 0)));
  const double base = std::min(max_us, grown);
  const double factor = 1.0 + options.jitter * std::clamp(unit, -1.0, 1.0);
  const double delay = std::clamp(base * factor, 0.0, max_us);
  return std::chrono::microseconds(static_cast<int64_t>(std::llround(delay)));
}

std::chrono::microseconds Backoff::Next() {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  return BackoffDelay(options_, retries_++, unit(rng_));
}

}  // namespace seam
