#include "common/median.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(MedianTest, OddAndEvenCounts) {
  EXPECT_DOUBLE_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_DOUBLE_EQ(Median({4.0, 1.0, 3.0, 2.0}), 2.5);
  EXPECT_DOUBLE_EQ(Median({7.5}), 7.5);
  EXPECT_DOUBLE_EQ(Median({2.0, 1.0}), 1.5);
}

TEST(MedianTest, EmptyIsZero) { EXPECT_DOUBLE_EQ(Median({}), 0.0); }

TEST(MedianTest, RepeatedValuesAndNegatives) {
  EXPECT_DOUBLE_EQ(Median({5.0, 5.0, 1.0, 5.0}), 5.0);
  EXPECT_DOUBLE_EQ(Median({-3.0, -1.0, -2.0, -4.0}), -2.5);
}

TEST(MedianTest, NanAnywhereGivesNan) {
  EXPECT_TRUE(std::isnan(Median({1.0, std::numeric_limits<double>::quiet_NaN(), 3.0})));
}

TEST(MedianTest, InfinitiesAreOrdered) {
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_DOUBLE_EQ(Median({inf, 1.0, -inf}), 1.0);
}

TEST(MedianTest, DoesNotReorderTheCallersVector) {
  const std::vector<double> values = {9.0, 1.0, 5.0, 3.0};
  const std::vector<double> copy = values;  // NOLINT(performance-unnecessary-copy-initialization): the before-image
  EXPECT_DOUBLE_EQ(Median(values), 4.0);
  EXPECT_EQ(values, copy);
}

// The linear-time selection against the sort-based definition on random samples.
TEST(MedianTest, MatchesTheSortedDefinition) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> value(-100.0, 100.0);
  for (size_t n = 1; n <= 40; ++n) {
    std::vector<double> values(n);
    for (double& v : values) v = std::round(value(rng));  // ties happen
    std::vector<double> sorted = values;
    std::sort(sorted.begin(), sorted.end());
    const double expected = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
    EXPECT_DOUBLE_EQ(Median(values), expected) << "n = " << n;
  }
}

}  // namespace
}  // namespace seam
