#include "server/guidance/prefix_weights.h"

#include <cmath>

#include <gtest/gtest.h>

namespace seam {
namespace {

std::vector<float> Weights(int horizon, int delay, int end, PrefixSchedule schedule) {
  auto w = PrefixWeights(horizon, delay, end, schedule);
  EXPECT_TRUE(w.ok()) << w.status().ToString();
  return w.ok() ? *w : std::vector<float>();
}

TEST(PrefixWeightsTest, ExpScheduleMatchesTheReferenceNotesWorkedExample) {
  // H = 50, d = 4, K = 25 (guided end 25): 1, 1, 1, 1, .887, .784, .689, ..., .001, then 0.
  const std::vector<float> w = Weights(50, 4, 25, PrefixSchedule::kExp);
  ASSERT_EQ(w.size(), 50u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(w[static_cast<size_t>(i)], 1.0f) << i;
  EXPECT_NEAR(w[4], 0.887, 5e-4);
  EXPECT_NEAR(w[5], 0.784, 5e-4);
  EXPECT_NEAR(w[6], 0.689, 5e-4);
  EXPECT_NEAR(w[24], 0.001, 5e-4);
  EXPECT_GT(w[24], 0.0f);
  for (int i = 25; i < 50; ++i) EXPECT_EQ(w[static_cast<size_t>(i)], 0.0f) << i;
  for (int i = 4; i < 24; ++i) EXPECT_GT(w[static_cast<size_t>(i)], w[static_cast<size_t>(i + 1)]) << i;
}

TEST(PrefixWeightsTest, LinearOnesAndZerosSchedules) {
  // H = 6, d = 1, end = 4: c_i = (4 − i)/4 for 1 <= i < 4.
  EXPECT_EQ(Weights(6, 1, 4, PrefixSchedule::kLinear), (std::vector<float>{1, 0.75f, 0.5f, 0.25f, 0, 0}));
  EXPECT_EQ(Weights(6, 1, 4, PrefixSchedule::kOnes), (std::vector<float>{1, 1, 1, 1, 0, 0}));
  EXPECT_EQ(Weights(6, 2, 4, PrefixSchedule::kZeros), (std::vector<float>{1, 1, 0, 0, 0, 0}));
}

TEST(PrefixWeightsTest, DelayEqualToTheTailFreezesEveryTailRow) {
  EXPECT_EQ(Weights(5, 3, 3, PrefixSchedule::kExp), (std::vector<float>{1, 1, 1, 0, 0}));
}

TEST(PrefixWeightsTest, RejectsDelayPastTheGuidedEnd) {
  auto w = PrefixWeights(10, 6, 5, PrefixSchedule::kExp);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("inference_delay"), std::string::npos);
  EXPECT_FALSE(PrefixWeights(10, -1, 5, PrefixSchedule::kExp).ok());
  EXPECT_FALSE(PrefixWeights(10, 0, 11, PrefixSchedule::kExp).ok());
}

TEST(RtcGuidanceWeightTest, IsBetaAtTimeOne) {
  EXPECT_EQ(RtcGuidanceWeight(1.0, 5.0), 5.0);
  EXPECT_EQ(RtcGuidanceWeight(1.0, 0.25), 0.25);
}

TEST(RtcGuidanceWeightTest, FollowsInverseR2ClippedAtBeta) {
  // t = 0.5: (0.25 + 0.25) / 0.25 = 2, below β = 5.
  EXPECT_DOUBLE_EQ(RtcGuidanceWeight(0.5, 5.0), 2.0);
  EXPECT_DOUBLE_EQ(RtcGuidanceWeight(0.5, 1.5), 1.5);
  // t = 0.9: (0.81 + 0.01) / 0.09 = 9.11, clipped to β.
  EXPECT_DOUBLE_EQ(RtcGuidanceWeight(0.9, 5.0), 5.0);
  EXPECT_NEAR(RtcGuidanceWeight(0.9, 20.0), 0.82 / 0.09, 1e-12);
  // Symmetric in t <-> 1 − t.
  EXPECT_NEAR(RtcGuidanceWeight(0.3, 50.0), RtcGuidanceWeight(0.7, 50.0), 1e-12);
  EXPECT_EQ(RtcGuidanceWeight(0.0, 5.0), 5.0);
}

TEST(ShiftedTargetTest, KeepsTheTailAndPadsWithZeros) {
  EXPECT_EQ(ShiftedTarget({1, 2, 3, 4}, 2, 2, 4), (std::vector<float>{1, 2, 3, 4, 0, 0, 0, 0}));
}

TEST(PrefixScheduleTest, ParsesEveryNameAndRejectsOthers) {
  for (PrefixSchedule s :
       {PrefixSchedule::kExp, PrefixSchedule::kLinear, PrefixSchedule::kOnes, PrefixSchedule::kZeros}) {
    auto parsed = ParsePrefixSchedule(PrefixScheduleName(s));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, s);
  }
  auto bad = ParsePrefixSchedule("cosine");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("guidance.schedule 'cosine'"), std::string::npos);
}

}  // namespace
}  // namespace seam
