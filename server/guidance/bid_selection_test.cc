#include "server/guidance/bid_selection.h"

#include <set>

#include <gtest/gtest.h>

namespace seam {
namespace {

// H = 4, D = 3 (2 real dims + 1 padded), tail of 3 rows.
constexpr ChunkGeometry kGeometry{4, 3, 2};
const std::vector<float> kTail = {0, 0, 1, 1, 2, 2};

std::unique_ptr<BidSelector> MakeBid(PrefixSchedule schedule, std::vector<int> dims = {}, int delay = 0) {
  BidOptions o;
  o.num_candidates = 3;
  o.schedule = schedule;
  o.dims = std::move(dims);
  o.inference_delay = delay;
  auto bid = BidSelector::Create(o, kGeometry, kTail, 3);
  EXPECT_TRUE(bid.ok()) << bid.status().ToString();
  return bid.ok() ? std::move(bid).value() : nullptr;
}

// A candidate equal to the tail on rows 0..2 (padded dim and row 3 set to `junk`).
std::vector<float> TailLike(float junk) { return {0, 0, junk, 1, 1, junk, 2, 2, junk, junk, junk, junk}; }

TEST(BidSelectorTest, BackwardCoherenceMatchesHandComputation) {
  auto bid = MakeBid(PrefixSchedule::kOnes);  // W = 1, 1, 1, 0
  std::vector<float> a = TailLike(7.0f);
  a[0] = 3;  // row 0 off by (3, 4): norm 5
  a[1] = 4;
  a[6] = 1;  // row 2 off by (−1, 0): norm 1
  EXPECT_DOUBLE_EQ(bid->BackwardCoherence(a.data(), 3), 6.0);
  EXPECT_DOUBLE_EQ(bid->BackwardCoherence(TailLike(100.0f).data(), 3), 0.0)
      << "padded dims and rows past the tail do not count";
}

TEST(BidSelectorTest, PicksTheMostCoherentCandidateUnderThePrefixWeights) {
  // exp weights fall along the chunk: the same deviation costs more early than late.
  auto bid = MakeBid(PrefixSchedule::kExp);
  std::vector<float> early = TailLike(0), late = TailLike(0), far = TailLike(0);
  early[0] += 0.5f;  // row 0, the heaviest weight
  late[6] += 0.5f;   // row 2, the lightest nonzero weight
  for (float& x : far) x += 3.0f;
  std::vector<float> all;
  for (const auto* c : {&early, &far, &late}) all.insert(all.end(), c->begin(), c->end());
  BidChoice choice = bid->Choose(all.data(), 3, 3);
  ASSERT_EQ(choice.scores.size(), 3u);
  EXPECT_EQ(choice.index, 2);
  EXPECT_LT(choice.scores[2], choice.scores[0]);
  EXPECT_LT(choice.scores[0], choice.scores[1]);
  EXPECT_NEAR(choice.scores[0], 0.5 * bid->weights()[0], 1e-7);
  EXPECT_NEAR(choice.scores[2], 0.5 * bid->weights()[2], 1e-7);
}

TEST(BidSelectorTest, IgnoresRowsPastTheTailAndUnscoredDims) {
  auto bid = MakeBid(PrefixSchedule::kLinear, /*dims=*/{0});
  std::vector<float> exact_but_wild = TailLike(50.0f);
  exact_but_wild[1] = 40.0f;  // dim 1 is not scored
  std::vector<float> close = TailLike(0.0f);
  close[3] += 0.01f;
  std::vector<float> all = close;
  all.insert(all.end(), exact_but_wild.begin(), exact_but_wild.end());
  EXPECT_EQ(bid->Choose(all.data(), 2, 3).index, 1);
}

TEST(BidSelectorTest, TiesGoToTheFirstCandidate) {
  auto bid = MakeBid(PrefixSchedule::kExp);
  std::vector<float> all = TailLike(1.0f);
  const std::vector<float> same = TailLike(-1.0f);
  all.insert(all.end(), same.begin(), same.end());
  EXPECT_EQ(bid->Choose(all.data(), 2, 3).index, 0);
}

TEST(BidSelectorTest, DelayGivesTheFirstRowsFullWeight) {
  auto bid = MakeBid(PrefixSchedule::kZeros, {}, /*delay=*/2);
  EXPECT_EQ(bid->weights(), (std::vector<float>{1, 1, 0, 0}));
}

TEST(BidSelectorTest, CandidateSeedsAreReproducibleAndDistinct) {
  EXPECT_EQ(BidSelector::CandidateSeed(1234, 0), 1234u) << "candidate 0 is the request's own sample";
  std::set<uint64_t> seen;
  for (uint64_t seed : {0ull, 1ull, 2ull, 1234ull}) {
    for (int j = 0; j < BidSelector::kMaxCandidates; ++j) {
      EXPECT_EQ(BidSelector::CandidateSeed(seed, j), BidSelector::CandidateSeed(seed, j));
      seen.insert(BidSelector::CandidateSeed(seed, j));
    }
  }
  EXPECT_EQ(seen.size(), 4u * BidSelector::kMaxCandidates) << "consecutive request seeds share no candidate";
}

TEST(BidSelectorTest, RejectsCandidateCountsOutsideOneToSixtyFour) {
  for (int n : {0, 65}) {
    BidOptions o;
    o.num_candidates = n;
    auto bid = BidSelector::Create(o, kGeometry, kTail, 3);
    ASSERT_FALSE(bid.ok());
    EXPECT_NE(bid.status().message().find("guidance.num_candidates"), std::string::npos);
  }
  BidOptions o;
  o.inference_delay = 4;
  auto bid = BidSelector::Create(o, kGeometry, kTail, 3);
  ASSERT_FALSE(bid.ok());
  EXPECT_NE(bid.status().message().find("inference_delay"), std::string::npos);
}

}  // namespace
}  // namespace seam
