#include "common/micros.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(MicrosTest, TruncatesTowardZero) {
  EXPECT_EQ(Micros(std::chrono::nanoseconds(1999)), 1);
  EXPECT_EQ(Micros(std::chrono::nanoseconds(999)), 0);
  EXPECT_EQ(Micros(std::chrono::milliseconds(3)), 3000);
  EXPECT_EQ(Micros(std::chrono::nanoseconds(-1999)), -1);
}

TEST(MicrosTest, BetweenIsEndMinusStart) {
  const SteadyClock::time_point start{};
  const SteadyClock::time_point end = start + std::chrono::microseconds(250);
  EXPECT_EQ(MicrosBetween(start, end), 250);
  EXPECT_EQ(MicrosBetween(end, start), -250);
}

TEST(MicrosTest, SinceIsNonNegativeAndGrows) {
  const SteadyClock::time_point start = SteadyClock::now();
  const int64_t first = MicrosSince(start);
  EXPECT_GE(first, 0);
  EXPECT_GE(MicrosSince(start), first);
  EXPECT_GE(MicrosSince(start - std::chrono::seconds(1)), 1000000);
}

}  // namespace
}  // namespace seam
