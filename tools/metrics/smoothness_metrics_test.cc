#include "tools/metrics/smoothness_metrics.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

ActionTrajectory Column(std::initializer_list<double> values) {
  ActionTrajectory a(static_cast<Eigen::Index>(values.size()), 1);
  Eigen::Index i = 0;
  for (double v : values) a(i++, 0) = v;
  return a;
}

TEST(SmoothnessMetricsTest, ConstantVelocityHasNoJerk) {
  SmoothnessAccumulator acc(2);
  acc.AddEpisode(Column({0, 1, 2, 3, 4, 5}));
  SmoothnessMetrics m = acc.Summary();
  EXPECT_DOUBLE_EQ(m.boundary_jerk, 0.0);
  EXPECT_DOUBLE_EQ(m.interior_jerk, 0.0);
  EXPECT_DOUBLE_EQ(m.chunk_discontinuity, 1.0);  // every step moves by 1
  EXPECT_EQ(m.boundary_count, 2);                // t = 2, 4
  EXPECT_EQ(m.interior_count, 2);                // t = 1, 3
}

TEST(SmoothnessMetricsTest, JumpAtBoundaryIsCountedAsBoundaryJerk) {
  // K = 3: executed 0 0 0 | 1 1 1 | 1. Centres t = 1..5; boundaries t = 3.
  SmoothnessAccumulator acc(3);
  acc.AddEpisode(Column({0, 0, 0, 1, 1, 1, 1}));
  SmoothnessMetrics m = acc.Summary();
  // j_3 = |a4 − 2a3 + a2| = |1 − 2 + 0| = 1; CD = |a3 − a2| = 1.
  EXPECT_DOUBLE_EQ(m.boundary_jerk, 1.0);
  EXPECT_DOUBLE_EQ(m.chunk_discontinuity, 1.0);
  EXPECT_DOUBLE_EQ(m.boundary_accel_variance, 0.0);
  // Interior: j_1 = 0, j_2 = |1 − 0 + 0| = 1, j_4 = 0, j_5 = 0 -> mean 0.25.
  EXPECT_DOUBLE_EQ(m.interior_jerk, 0.25);
}

TEST(SmoothnessMetricsTest, VarianceAndNormAcrossDims) {
  // Two boundary jerks of 5 (3-4-5 triangle) and 0 -> mean 2.5, variance 6.25.
  ActionTrajectory a(6, 2);
  a << 0, 0, 0, 0, 3, 4, 3, 4, 3, 4, 3, 4;
  SmoothnessAccumulator acc(2);
  acc.AddEpisode(a);
  SmoothnessMetrics m = acc.Summary();
  // t = 2: a3 − 2a2 + a1 = (3,4) − (6,8) + 0 = (−3,−4) -> 5; t = 4: 0.
  EXPECT_DOUBLE_EQ(m.boundary_jerk, 2.5);
  EXPECT_DOUBLE_EQ(m.boundary_accel_variance, 6.25);
}

TEST(SmoothnessMetricsTest, ShortEpisodeIsUnmeasuredNotSmooth) {
  SmoothnessAccumulator acc(10);
  acc.AddEpisode(Column({0, 1, 2}));
  SmoothnessMetrics m = acc.Summary();
  EXPECT_EQ(m.boundary_count, 0);
  EXPECT_EQ(m.interior_count, 1);
}

TEST(SmoothnessMetricsTest, TasksAreAveragedWithEqualWeight) {
  SmoothnessMetrics a, b;
  a.boundary_jerk = 1.0;
  b.boundary_jerk = 3.0;
  a.boundary_count = 10;
  b.boundary_count = 1;
  EXPECT_DOUBLE_EQ(AverageOverTasks({a, b}).boundary_jerk, 2.0);
  EXPECT_EQ(AverageOverTasks({a, b}).boundary_count, 11);
}

}  // namespace
}  // namespace seam
