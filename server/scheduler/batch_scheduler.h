// BatchScheduler<Task, Clock>: the dynamic batcher between gRPC handlers (producers) and
// model workers (consumers). It groups queued tasks into batches of up to max_batch_size,
// waiting at most max_queue_delay for a batch to fill, and drops tasks whose deadline
// passed while they waited.
//
// Contract
// - TryPush never blocks. It takes the task only when it returns OK; on
//   RESOURCE_EXHAUSTED (queue_capacity tasks already waiting) or UNAVAILABLE (closed) the
//   caller still owns `task` and answers the RPC itself, at once: a handler sheds load
//   instead of stalling a completion thread.
// - The batching rule, decided by TakeReady(now) without blocking: a batch is released
//   when max_batch_size tasks are queued, when the oldest queued task has waited
//   max_queue_delay, or when the scheduler is closed. It holds the oldest tasks, FIFO.
//   A worker that was busy for longer than the delay therefore takes everything that
//   queued meanwhile at once (up to the maximum): under load, batches fill by themselves
//   and the delay is only ever paid at low load.
// - Deadlines: every decision first removes the queued tasks whose deadline is at or
//   before `now`, FIFO, into Batch::expired, so the caller answers them
//   DEADLINE_EXCEEDED and never computes them. They do not count toward a batch.
// - WaitForBatch blocks until TakeReady has something (ready or expired tasks), or the
//   scheduler is closed and empty (Batch::closed: the worker exits). After Close, the
//   tasks still queued come out at once, so a drain finishes in-flight work.
// - Time: Clock::now() stamps each push and drives WaitForBatch; tests pass a fake
//   clock and call TakeReady with explicit times, so nothing sleeps.
// - No knowledge of the task type: no LibTorch, no gRPC.
// Thread-safety: every method may be called from any thread.
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace seam {

struct BatchingOptions {
  size_t queue_capacity = 64;  // tasks waiting (not counting those being computed)
  int max_batch_size = 8;      // 1 disables batching
  std::chrono::microseconds max_queue_delay{2000};
};

// INVALID_ARGUMENT naming the seam-server flag for a zero capacity, a batch size outside
// [1, 256] or a negative delay.
inline Status ValidateBatchingOptions(const BatchingOptions& options) {
  if (options.queue_capacity == 0) return InvalidArgumentError("--queue must be at least 1");
  if (options.max_batch_size < 1 || options.max_batch_size > 256) {
    return InvalidArgumentError("--max-batch-size must be in [1, 256], got " + std::to_string(options.max_batch_size));
  }
  if (options.max_queue_delay.count() < 0) {
    return InvalidArgumentError("--max-queue-delay-us must be >= 0, got " +
                                std::to_string(options.max_queue_delay.count()));
  }
  return Status::Ok();
}

template <typename Task, typename Clock = std::chrono::steady_clock>
class BatchScheduler {
 public:
  using TimePoint = typename Clock::time_point;

  struct Batch {
    std::vector<std::unique_ptr<Task>> ready;    // compute these, as one batch
    std::vector<std::unique_ptr<Task>> expired;  // answer DEADLINE_EXCEEDED, do not compute
    bool closed = false;                         // closed and drained: the worker exits
    bool empty() const { return ready.empty() && expired.empty(); }
  };

  explicit BatchScheduler(BatchingOptions options) : options_(Sanitized(options)) {}

  Status TryPush(std::unique_ptr<Task>& task, TimePoint deadline) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (closed_) return UnavailableError("the server is shutting down");
      if (queue_.size() >= options_.queue_capacity) {
        return ResourceExhaustedError("request queue is full (" + std::to_string(options_.queue_capacity) +
                                      " waiting); retry with backoff or add replicas");
      }
      queue_.push_back(Entry{std::move(task), Clock::now(), deadline});
    }
    // Every waiting worker re-evaluates: one of them may now have a full batch.
    ready_.notify_all();
    return Status::Ok();
  }

  // The decision at `now`; never blocks. An empty Batch means: nothing to do yet.
  Batch TakeReady(TimePoint now) {
    std::lock_guard<std::mutex> lock(mu_);
    return TakeLocked(now);
  }

  // The next time TakeReady could release something without a new push: the oldest queued
  // task's delay running out, or the earliest queued deadline, whichever comes first;
  // nullopt when nothing is queued.
  std::optional<TimePoint> NextReleaseTime() const {
    std::lock_guard<std::mutex> lock(mu_);
    return NextReleaseLocked();
  }

  Batch WaitForBatch() {
    std::unique_lock<std::mutex> lock(mu_);
    for (;;) {
      Batch batch = TakeLocked(Clock::now());
      if (!batch.empty() || batch.closed) return batch;
      if (std::optional<TimePoint> release = NextReleaseLocked()) {
        ready_.wait_until(lock, *release);
      } else {
        ready_.wait(lock);
      }
    }
  }

  void Close() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      closed_ = true;
    }
    ready_.notify_all();
  }

  size_t size() const {
    std::lock_guard<std::mutex> lock(mu_);
    return queue_.size();
  }
  const BatchingOptions& options() const { return options_; }

 private:
  struct Entry {
    std::unique_ptr<Task> task;
    TimePoint enqueued;
    TimePoint deadline;
  };

  static BatchingOptions Sanitized(BatchingOptions o) {
    o.queue_capacity = std::max<size_t>(o.queue_capacity, 1);
    o.max_batch_size = std::max(o.max_batch_size, 1);
    o.max_queue_delay = std::max(o.max_queue_delay, std::chrono::microseconds(0));
    return o;
  }

  Batch TakeLocked(TimePoint now) {
    Batch batch;
    for (auto it = queue_.begin(); it != queue_.end();) {
      if (it->deadline <= now) {
        batch.expired.push_back(std::move(it->task));
        it = queue_.erase(it);
      } else {
        ++it;
      }
    }
    const size_t max_batch = static_cast<size_t>(options_.max_batch_size);
    const bool full = queue_.size() >= max_batch;
    const bool waited = !queue_.empty() && now - queue_.front().enqueued >= options_.max_queue_delay;
    if (full || waited || (closed_ && !queue_.empty())) {
      const size_t take = std::min(max_batch, queue_.size());
      for (size_t i = 0; i < take; ++i) {
        batch.ready.push_back(std::move(queue_.front().task));
        queue_.pop_front();
      }
    }
    batch.closed = closed_ && queue_.empty() && batch.empty();
    return batch;
  }

  std::optional<TimePoint> NextReleaseLocked() const {
    if (queue_.empty()) return std::nullopt;
    TimePoint release = queue_.front().enqueued + options_.max_queue_delay;
    // Wake for the earliest deadline too, so an expiring task is answered on time even
    // while its batch is still filling.
    for (const Entry& e : queue_) release = std::min(release, e.deadline);
    return release;
  }

  const BatchingOptions options_;
  mutable std::mutex mu_;
  std::condition_variable ready_;
  std::deque<Entry> queue_;  // guarded by mu_
  bool closed_ = false;      // guarded by mu_
};

}  // namespace seam
