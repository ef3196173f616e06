// WorkQueue<Task>: a bounded multi-producer, multi-consumer queue of owned tasks, the
// hand-off between gRPC handlers (producers) and model workers (consumers).
//
// Contract
// - TryPush never blocks. It takes the task only when it returns OK; on
//   RESOURCE_EXHAUSTED (full) or UNAVAILABLE (closed) the caller still owns `task` and
//   answers the RPC itself, at once. This is what lets handlers shed load instead of
//   stalling a completion thread.
// - PopBatch blocks until at least one task is queued or the queue is closed, then
//   returns up to `max_batch` tasks in FIFO order. After Close it keeps returning the
//   tasks still queued (so a drain finishes in-flight work) and then an empty vector,
//   which tells a worker to exit.
// - Close is idempotent; TryPush after Close fails with UNAVAILABLE.
// Thread-safety: every method may be called from any thread.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/common/status.h"

namespace seam {

template <typename Task>
class WorkQueue {
 public:
  explicit WorkQueue(size_t capacity) : capacity_(capacity == 0 ? 1 : capacity) {}

  Status TryPush(std::unique_ptr<Task>& task) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (closed_) return UnavailableError("the server is shutting down");
      if (tasks_.size() >= capacity_) {
        return ResourceExhaustedError("request queue is full (" + std::to_string(capacity_) +
                                      " waiting); retry with backoff or add replicas");
      }
      tasks_.push_back(std::move(task));
    }
    ready_.notify_one();
    return Status::Ok();
  }

  std::vector<std::unique_ptr<Task>> PopBatch(size_t max_batch) {
    std::unique_lock<std::mutex> lock(mu_);
    ready_.wait(lock, [&] { return closed_ || !tasks_.empty(); });
    std::vector<std::unique_ptr<Task>> batch;
    while (!tasks_.empty() && batch.size() < (max_batch == 0 ? 1 : max_batch)) {
      batch.push_back(std::move(tasks_.front()));
      tasks_.pop_front();
    }
    return batch;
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
    return tasks_.size();
  }
  size_t capacity() const { return capacity_; }

 private:
  const size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable ready_;
  std::deque<std::unique_ptr<Task>> tasks_;  // guarded by mu_
  bool closed_ = false;                      // guarded by mu_
};

}  // namespace seam
