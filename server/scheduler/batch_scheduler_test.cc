#include "server/scheduler/batch_scheduler.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>

namespace seam {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

// A clock the test moves by hand: pushes are stamped with FakeClock::now().
struct FakeClock {
  using rep = int64_t;
  using period = std::nano;
  using duration = std::chrono::nanoseconds;
  using time_point = std::chrono::time_point<FakeClock>;
  static constexpr bool is_steady = true;
  static time_point now() { return current; }
  static void Advance(duration d) { current += d; }
  static inline time_point current{};
};

struct Job {
  int id;
};

using Scheduler = BatchScheduler<Job, FakeClock>;
constexpr FakeClock::time_point kNoDeadline = FakeClock::time_point::max();

BatchingOptions Options(int max_batch, int64_t delay_us, size_t capacity = 16) {
  BatchingOptions o;
  o.queue_capacity = capacity;
  o.max_batch_size = max_batch;
  o.max_queue_delay = microseconds(delay_us);
  return o;
}

void Push(Scheduler& s, int id, FakeClock::time_point deadline = kNoDeadline) {
  auto job = std::make_unique<Job>(Job{id});
  ASSERT_TRUE(s.TryPush(job, deadline).ok());
  EXPECT_EQ(job, nullptr) << "an accepted task is owned by the scheduler";
}

std::vector<int> Ids(const std::vector<std::unique_ptr<Job>>& jobs) {
  std::vector<int> ids;
  for (const auto& j : jobs) ids.push_back(j->id);
  return ids;
}

class BatchSchedulerTest : public ::testing::Test {
 protected:
  void SetUp() override { FakeClock::current = FakeClock::time_point{} + std::chrono::seconds(100); }
};

TEST_F(BatchSchedulerTest, PartialBatchWaitsForTheDelayThenGoes) {
  Scheduler s(Options(4, 2000));
  Push(s, 1);
  FakeClock::Advance(microseconds(500));
  Push(s, 2);
  EXPECT_TRUE(s.TakeReady(FakeClock::now()).empty()) << "two of four, oldest waited 0.5 ms of 2";
  ASSERT_TRUE(s.NextReleaseTime().has_value());
  EXPECT_EQ(*s.NextReleaseTime(), FakeClock::now() + microseconds(1500));
  FakeClock::Advance(microseconds(1499));
  EXPECT_TRUE(s.TakeReady(FakeClock::now()).empty());
  FakeClock::Advance(microseconds(1));
  auto batch = s.TakeReady(FakeClock::now());
  EXPECT_EQ(Ids(batch.ready), (std::vector<int>{1, 2}));
  EXPECT_TRUE(batch.expired.empty());
  EXPECT_EQ(s.size(), 0u);
}

TEST_F(BatchSchedulerTest, FullBatchGoesAtOnceAndTheRestWaits) {
  Scheduler s(Options(3, 1000000));
  for (int i = 0; i < 5; ++i) Push(s, i);
  auto first = s.TakeReady(FakeClock::now());
  EXPECT_EQ(Ids(first.ready), (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(s.TakeReady(FakeClock::now()).empty()) << "two left, below the maximum, delay not over";
  EXPECT_EQ(s.size(), 2u);
}

TEST_F(BatchSchedulerTest, ZeroDelayTakesWhateverIsQueued) {
  Scheduler s(Options(8, 0));
  EXPECT_TRUE(s.TakeReady(FakeClock::now()).empty());
  EXPECT_FALSE(s.NextReleaseTime().has_value());
  Push(s, 7);
  EXPECT_EQ(Ids(s.TakeReady(FakeClock::now()).ready), (std::vector<int>{7}));
}

TEST_F(BatchSchedulerTest, BatchSizeOneNeverGroups) {
  Scheduler s(Options(1, 5000));
  Push(s, 1);
  Push(s, 2);
  EXPECT_EQ(Ids(s.TakeReady(FakeClock::now()).ready), (std::vector<int>{1}));
  EXPECT_EQ(Ids(s.TakeReady(FakeClock::now()).ready), (std::vector<int>{2}));
}

TEST_F(BatchSchedulerTest, ExpiredTasksAreDroppedBeforeComputeAndDoNotCount) {
  Scheduler s(Options(2, 1000000));
  const auto soon = FakeClock::now() + milliseconds(5);
  Push(s, 1, soon);
  Push(s, 2);
  Push(s, 3, soon);
  Push(s, 4);
  FakeClock::Advance(milliseconds(5));  // a deadline equal to now has passed
  auto batch = s.TakeReady(FakeClock::now());
  EXPECT_EQ(Ids(batch.expired), (std::vector<int>{1, 3}));
  EXPECT_EQ(Ids(batch.ready), (std::vector<int>{2, 4})) << "the live tasks fill the batch";
}

TEST_F(BatchSchedulerTest, ExpiredTasksComeOutEvenWithNoBatchReady) {
  Scheduler s(Options(4, 1000000));
  const auto deadline = FakeClock::now() + milliseconds(1);
  Push(s, 1, deadline);
  Push(s, 2);
  EXPECT_EQ(*s.NextReleaseTime(), deadline) << "the worker wakes for the deadline, not the batch delay";
  FakeClock::Advance(milliseconds(2));
  auto batch = s.TakeReady(FakeClock::now());
  EXPECT_EQ(Ids(batch.expired), (std::vector<int>{1}));
  EXPECT_TRUE(batch.ready.empty());
  EXPECT_EQ(s.size(), 1u);
}

TEST_F(BatchSchedulerTest, FullQueueRefusesAndCallerKeepsTheTask) {
  Scheduler s(Options(4, 0, 2));
  Push(s, 1);
  Push(s, 2);
  auto third = std::make_unique<Job>(Job{3});
  Status full = s.TryPush(third, kNoDeadline);
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(full.message().find("queue is full (2 waiting)"), std::string::npos) << full.message();
  ASSERT_NE(third, nullptr);
  EXPECT_EQ(third->id, 3);
}

TEST_F(BatchSchedulerTest, CloseReleasesPartialBatchesThenSaysClosed) {
  Scheduler s(Options(4, 1000000));
  Push(s, 1);
  s.Close();
  auto late = std::make_unique<Job>(Job{2});
  EXPECT_EQ(s.TryPush(late, kNoDeadline).code(), StatusCode::kUnavailable);
  auto drained = s.TakeReady(FakeClock::now());
  EXPECT_EQ(Ids(drained.ready), (std::vector<int>{1}));
  EXPECT_FALSE(drained.closed) << "closed is only reported once the queue is empty";
  EXPECT_TRUE(s.TakeReady(FakeClock::now()).closed);
  EXPECT_TRUE(s.WaitForBatch().closed) << "a closed, empty scheduler never blocks";
}

TEST_F(BatchSchedulerTest, OptionsAreValidatedByFlagName) {
  EXPECT_TRUE(ValidateBatchingOptions(Options(8, 2000)).ok());
  EXPECT_NE(ValidateBatchingOptions(Options(0, 0)).message().find("--max-batch-size"), std::string::npos);
  EXPECT_NE(ValidateBatchingOptions(Options(257, 0)).message().find("--max-batch-size"), std::string::npos);
  EXPECT_NE(ValidateBatchingOptions(Options(8, -1)).message().find("--max-queue-delay-us"), std::string::npos);
  EXPECT_NE(ValidateBatchingOptions(Options(8, 0, 0)).message().find("--queue"), std::string::npos);
}

// The blocking path on the real clock, with batches that are ready by construction
// (full, or zero delay), so the test never waits on time.
TEST(BatchSchedulerBlockingTest, WaitingWorkerWakesForAFullBatch) {
  BatchScheduler<Job> s(Options(2, 60 * 1000 * 1000));
  std::vector<int> got;
  std::thread worker([&] { got = Ids(s.WaitForBatch().ready); });
  auto a = std::make_unique<Job>(Job{1}), b = std::make_unique<Job>(Job{2});
  ASSERT_TRUE(s.TryPush(a, std::chrono::steady_clock::time_point::max()).ok());
  ASSERT_TRUE(s.TryPush(b, std::chrono::steady_clock::time_point::max()).ok());
  worker.join();  // would hang for a minute if a full batch did not wake the worker
  EXPECT_EQ(got, (std::vector<int>{1, 2}));
}

TEST(BatchSchedulerBlockingTest, CloseWakesEveryBlockedWorker) {
  BatchScheduler<Job> s(Options(4, 0));
  std::atomic<int> exited{0};
  std::vector<std::thread> workers;
  for (int i = 0; i < 3; ++i) {
    workers.emplace_back([&] {
      while (!s.WaitForBatch().closed) {
      }
      exited.fetch_add(1);
    });
  }
  s.Close();
  for (auto& w : workers) w.join();
  EXPECT_EQ(exited.load(), 3);
}

TEST(BatchSchedulerBlockingTest, ConcurrentProducersAndWorkersLoseNothing) {
  BatchScheduler<Job> s(Options(4, 0, 100000));
  constexpr int kProducers = 4, kPerProducer = 2000;
  std::atomic<int> consumed{0}, largest{0};
  std::vector<std::thread> workers;
  for (int i = 0; i < 2; ++i) {
    workers.emplace_back([&] {
      for (auto batch = s.WaitForBatch(); !batch.closed; batch = s.WaitForBatch()) {
        const int n = static_cast<int>(batch.ready.size());
        consumed.fetch_add(n);
        int prev = largest.load();
        while (n > prev && !largest.compare_exchange_weak(prev, n)) {
        }
      }
    });
  }
  std::vector<std::thread> producers;
  for (int p = 0; p < kProducers; ++p) {
    producers.emplace_back([&, p] {
      for (int i = 0; i < kPerProducer; ++i) {
        auto job = std::make_unique<Job>(Job{p * kPerProducer + i});
        ASSERT_TRUE(s.TryPush(job, std::chrono::steady_clock::time_point::max()).ok());
      }
    });
  }
  for (auto& p : producers) p.join();
  s.Close();
  for (auto& w : workers) w.join();
  EXPECT_EQ(consumed.load(), kProducers * kPerProducer);
  EXPECT_LE(largest.load(), 4);
}

}  // namespace
}  // namespace seam
