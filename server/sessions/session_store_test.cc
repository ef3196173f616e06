#include "server/sessions/session_store.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>

namespace seam {
namespace {

using std::chrono::milliseconds;

struct FakeClock {
  SessionStore::Clock::time_point now{};
  void Advance(milliseconds ms) { now += ms; }
};

SessionStore::Options OptionsWith(FakeClock& clock, size_t max_sessions = 8) {
  SessionStore::Options o;
  o.max_sessions = max_sessions;
  o.idle_timeout = milliseconds(1000);
  o.now = [&clock] { return clock.now; };
  return o;
}

SessionChunk Chunk(uint64_t id) { return SessionChunk{id, 2, 1, {0.5f, 1.5f}, {5.f, 15.f}, "", 0}; }

TEST(SessionStoreTest, StartAcquireCommitRoundTrip) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  auto id = store.Start("robot-1");
  ASSERT_TRUE(id.ok());
  EXPECT_EQ(*id, "robot-1");
  {
    auto lease = store.Acquire("robot-1");
    ASSERT_TRUE(lease.ok());
    EXPECT_FALSE(lease->last_chunk().has_value());
    lease->Commit(Chunk(42));
  }
  auto again = store.Acquire("robot-1");
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE(again->last_chunk().has_value());
  EXPECT_EQ(again->last_chunk()->chunk_id, 42u);
  EXPECT_EQ(again->last_chunk()->actions, (std::vector<float>{0.5f, 1.5f}));
}

TEST(SessionStoreTest, PinnedModelIsTheVersionOfTheLastChunk) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  ASSERT_TRUE(store.Start("robot-1").ok());
  EXPECT_FALSE(store.PinnedModel("robot-1").has_value()) << "no chunk yet";
  EXPECT_FALSE(store.PinnedModel("robot-2").has_value()) << "unknown";
  {
    auto lease = store.Acquire("robot-1");
    ASSERT_TRUE(lease.ok());
    SessionChunk chunk = Chunk(7);
    chunk.model_name = "bifurcation";
    chunk.model_version = 13;
    lease->Commit(std::move(chunk));
    EXPECT_FALSE(store.PinnedModel("robot-1").has_value()) << "committed only at release";
  }
  auto pinned = store.PinnedModel("robot-1");
  ASSERT_TRUE(pinned.has_value());
  EXPECT_EQ(pinned->name, "bifurcation");
  EXPECT_EQ(pinned->version, 13);
  ASSERT_TRUE(store.End("robot-1").ok());
  EXPECT_FALSE(store.PinnedModel("robot-1").has_value());
}

TEST(SessionStoreTest, DrawnIdsAreUnique) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  auto a = store.Start("");
  auto b = store.Start("");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE(*a, *b);
}

TEST(SessionStoreTest, UnknownDuplicateAndConcurrentUseGetTheirCodes) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  EXPECT_EQ(store.Acquire("nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store.End("nope").code(), StatusCode::kNotFound);
  ASSERT_TRUE(store.Start("r").ok());
  EXPECT_EQ(store.Start("r").status().code(), StatusCode::kAlreadyExists);
  auto held = store.Acquire("r");
  ASSERT_TRUE(held.ok());
  auto second = store.Acquire("r");
  EXPECT_EQ(second.status().code(), StatusCode::kAborted);
  EXPECT_NE(second.status().message().find("in flight"), std::string::npos);
}

TEST(SessionStoreTest, IdleSessionsAreEvictedButNeverWhileLeased) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  ASSERT_TRUE(store.Start("idle").ok());
  ASSERT_TRUE(store.Start("busy").ok());
  auto lease = store.Acquire("busy");
  ASSERT_TRUE(lease.ok());
  clock.Advance(milliseconds(5000));
  EXPECT_EQ(store.EvictIdle(), 1u);
  EXPECT_EQ(store.size(), 1u);
  EXPECT_EQ(store.Acquire("idle").status().code(), StatusCode::kNotFound);
  lease->Commit(Chunk(7));
  { SessionLease released = std::move(lease).value(); }
  // Idle time restarts at release: still there right after.
  EXPECT_EQ(store.EvictIdle(), 0u);
  clock.Advance(milliseconds(1001));
  EXPECT_EQ(store.EvictIdle(), 1u);
}

TEST(SessionStoreTest, FullTableEvictsIdleFirstThenRefuses) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock, 2));
  ASSERT_TRUE(store.Start("a").ok());
  ASSERT_TRUE(store.Start("b").ok());
  EXPECT_EQ(store.Start("c").status().code(), StatusCode::kResourceExhausted);
  clock.Advance(milliseconds(2000));
  EXPECT_TRUE(store.Start("c").ok());
}

// The table is bounded even when every session is past the idle timeout: a leased one
// counts as live, so Start refuses rather than pull state from under a running request,
// and the lease's chunk is committed intact afterwards.
TEST(SessionStoreTest, FullTableNeverEvictsALeasedSession) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock, 2));
  ASSERT_TRUE(store.Start("busy").ok());
  ASSERT_TRUE(store.Start("idle").ok());
  auto lease = store.Acquire("busy");
  ASSERT_TRUE(lease.ok());
  clock.Advance(milliseconds(5000));
  ASSERT_TRUE(store.Start("new").ok()) << "\"idle\" is evicted to make room";
  EXPECT_EQ(store.Acquire("idle").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store.size(), 2u);
  clock.Advance(milliseconds(5000));
  // "new" is idle past the timeout now and goes; "busy" stays although it is older.
  ASSERT_TRUE(store.Start("newer").ok());
  EXPECT_EQ(store.Acquire("new").status().code(), StatusCode::kNotFound);
  const auto full = store.Start("one-too-many");
  EXPECT_EQ(full.status().code(), StatusCode::kResourceExhausted) << "busy is leased, newer is fresh";
  EXPECT_EQ(store.EvictIdle(), 0u);
  lease->Commit(Chunk(9));
  { SessionLease released = std::move(lease).value(); }
  auto again = store.Acquire("busy");
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE(again->last_chunk().has_value());
  EXPECT_EQ(again->last_chunk()->chunk_id, 9u);
}

// Acquire also evicts lazily; it must not take the session being acquired, nor another
// one that is leased.
TEST(SessionStoreTest, LazyEvictionInAcquireSparesLeasedSessions) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  ASSERT_TRUE(store.Start("a").ok());
  ASSERT_TRUE(store.Start("b").ok());
  ASSERT_TRUE(store.Start("c").ok());
  auto a = store.Acquire("a");
  ASSERT_TRUE(a.ok());
  clock.Advance(milliseconds(3000));
  EXPECT_EQ(store.Acquire("b").status().code(), StatusCode::kNotFound) << "b idled past the timeout";
  EXPECT_EQ(store.size(), 1u) << "c went too; a is leased and stays";
  EXPECT_EQ(store.Acquire("a").status().code(), StatusCode::kAborted);
}

TEST(SessionStoreTest, EndWhileLeasedRemovesAtRelease) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  ASSERT_TRUE(store.Start("r").ok());
  {
    auto lease = store.Acquire("r");
    ASSERT_TRUE(lease.ok());
    EXPECT_TRUE(store.End("r").ok());
    EXPECT_EQ(store.Acquire("r").status().code(), StatusCode::kNotFound);
  }
  EXPECT_EQ(store.size(), 0u);
}

TEST(SessionStoreTest, ConcurrentAcquiresGrantExactlyOneLease) {
  FakeClock clock;
  SessionStore store(OptionsWith(clock));
  ASSERT_TRUE(store.Start("r").ok());
  for (int round = 0; round < 50; ++round) {
    std::atomic<int> granted{0}, aborted{0};
    std::vector<std::thread> threads;
    std::vector<std::optional<SessionLease>> leases(4);
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back([&, t] {
        auto lease = store.Acquire("r");
        if (lease.ok()) {
          ++granted;
          leases[static_cast<size_t>(t)].emplace(std::move(lease).value());
        } else if (lease.status().code() == StatusCode::kAborted) {
          ++aborted;
        }
      });
    }
    for (auto& t : threads) t.join();
    EXPECT_EQ(granted.load(), 1);
    EXPECT_EQ(aborted.load(), 3);
  }
}

}  // namespace
}  // namespace seam
