#include "server/scheduler/work_queue.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>

namespace seam {
namespace {

struct Job {
  int id;
};

std::unique_ptr<Job> MakeJob(int id) { return std::make_unique<Job>(Job{id}); }

TEST(WorkQueueTest, FifoBatchesUpToMax) {
  WorkQueue<Job> queue(8);
  for (int i = 0; i < 5; ++i) {
    auto job = MakeJob(i);
    ASSERT_TRUE(queue.TryPush(job).ok());
    EXPECT_EQ(job, nullptr) << "an accepted task is owned by the queue";
  }
  auto first = queue.PopBatch(3);
  ASSERT_EQ(first.size(), 3u);
  EXPECT_EQ(first[0]->id, 0);
  EXPECT_EQ(first[2]->id, 2);
  auto rest = queue.PopBatch(3);
  ASSERT_EQ(rest.size(), 2u);
  EXPECT_EQ(rest[1]->id, 4);
}

TEST(WorkQueueTest, FullQueueRefusesAndCallerKeepsTheTask) {
  WorkQueue<Job> queue(2);
  auto a = MakeJob(1), b = MakeJob(2), c = MakeJob(3);
  ASSERT_TRUE(queue.TryPush(a).ok());
  ASSERT_TRUE(queue.TryPush(b).ok());
  Status full = queue.TryPush(c);
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(full.message().find("queue is full"), std::string::npos);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->id, 3);
}

TEST(WorkQueueTest, CloseDrainsQueuedTasksThenReturnsEmpty) {
  WorkQueue<Job> queue(4);
  auto a = MakeJob(7);
  ASSERT_TRUE(queue.TryPush(a).ok());
  queue.Close();
  auto late = MakeJob(8);
  EXPECT_EQ(queue.TryPush(late).code(), StatusCode::kUnavailable);
  auto drained = queue.PopBatch(4);
  ASSERT_EQ(drained.size(), 1u);
  EXPECT_EQ(drained[0]->id, 7);
  EXPECT_TRUE(queue.PopBatch(4).empty());
}

TEST(WorkQueueTest, CloseWakesBlockedWorkers) {
  WorkQueue<Job> queue(4);
  std::atomic<int> exited{0};
  std::vector<std::thread> workers;
  for (int i = 0; i < 3; ++i) {
    workers.emplace_back([&] {
      while (!queue.PopBatch(1).empty()) {
      }
      ++exited;
    });
  }
  queue.Close();
  for (auto& w : workers) w.join();
  EXPECT_EQ(exited.load(), 3);
}

TEST(WorkQueueTest, ConcurrentProducersAndConsumersLoseNothing) {
  WorkQueue<Job> queue(16);
  std::atomic<int> accepted{0}, consumed{0};
  std::vector<std::thread> consumers;
  for (int i = 0; i < 2; ++i) {
    consumers.emplace_back([&] {
      for (auto batch = queue.PopBatch(4); !batch.empty(); batch = queue.PopBatch(4)) {
        consumed += static_cast<int>(batch.size());
      }
    });
  }
  std::vector<std::thread> producers;
  for (int p = 0; p < 4; ++p) {
    producers.emplace_back([&, p] {
      for (int i = 0; i < 500; ++i) {
        auto job = MakeJob(p * 1000 + i);
        while (!queue.TryPush(job).ok()) std::this_thread::yield();
        ++accepted;
      }
    });
  }
  for (auto& t : producers) t.join();
  queue.Close();
  for (auto& t : consumers) t.join();
  EXPECT_EQ(accepted.load(), 2000);
  EXPECT_EQ(consumed.load(), 2000);
}

}  // namespace
}  // namespace seam
