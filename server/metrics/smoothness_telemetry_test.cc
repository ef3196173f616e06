#include "server/metrics/smoothness_telemetry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

namespace seam {
namespace {

TEST(ComputeJoinTest, OneDimStepByHand) {
  // a_{t-1} = 0 | a_t = 1, a_{t+1} = 1: jerk |1 - 2 + 0| = 1, discontinuity |1 - 0| = 1.
  const float previous[] = {0.0f};
  const float head[] = {1.0f, 1.0f};
  const Result<JoinSample> join = ComputeJoin(previous, head, 1);
  ASSERT_TRUE(join.ok()) << join.status().ToString();
  EXPECT_DOUBLE_EQ(join->boundary_jerk, 1.0);
  EXPECT_DOUBLE_EQ(join->discontinuity, 1.0);
}

TEST(ComputeJoinTest, ContinuingStraightLineHasNoJerk) {
  // 0 | 1, 2: a constant velocity across the join is not jerky, but it moved by 1.
  const float previous[] = {0.0f};
  const float head[] = {1.0f, 2.0f};
  const JoinSample join = ComputeJoin(previous, head, 1).value();
  EXPECT_DOUBLE_EQ(join.boundary_jerk, 0.0);
  EXPECT_DOUBLE_EQ(join.discontinuity, 1.0);
}

TEST(ComputeJoinTest, TwoDimsUseTheEuclideanNorm) {
  // a_{t-1} = (1, 2), a_t = (4, 6), a_{t+1} = (4, 6):
  // a_t - a_{t-1} = (3, 4) -> 5;  a_{t+1} - 2a_t + a_{t-1} = (-3, -4) -> 5.
  const float previous[] = {1.0f, 2.0f};
  const float head[] = {4.0f, 6.0f, 4.0f, 6.0f};
  const JoinSample join = ComputeJoin(previous, head, 2).value();
  EXPECT_DOUBLE_EQ(join.boundary_jerk, 5.0);
  EXPECT_DOUBLE_EQ(join.discontinuity, 5.0);
}

TEST(ComputeJoinTest, RejectsBadInput) {
  const float previous[] = {0.0f};
  const float head[] = {1.0f, std::numeric_limits<float>::quiet_NaN()};
  EXPECT_EQ(ComputeJoin(previous, head, 1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(ComputeJoin(previous, head, 0).ok());
  EXPECT_FALSE(ComputeJoin(nullptr, head, 1).ok());
  EXPECT_FALSE(ComputeJoin(previous, nullptr, 1).ok());
}

TEST(SmoothnessTelemetryTest, RunningMeansPerMethodAndRenderedSeries) {
  MetricsRegistry registry;
  auto created = SmoothnessTelemetry::Create(&registry, {{0.5, 2.0}});
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  SmoothnessTelemetry& telemetry = *created.value();

  const float zero[] = {0.0f};
  const float step[] = {1.0f, 1.0f};  // jerk 1, discontinuity 1
  const float line[] = {1.0f, 2.0f};  // jerk 0, discontinuity 1
  const float big[] = {3.0f, 3.0f};   // jerk 3, discontinuity 3
  ASSERT_TRUE(telemetry.RecordJoin("baseline", zero, step, 1).ok());
  ASSERT_TRUE(telemetry.RecordJoin("baseline", zero, big, 1).ok());
  ASSERT_TRUE(telemetry.RecordJoin("seam", zero, line, 1).ok());
  EXPECT_FALSE(telemetry.RecordJoin("seam", zero, step, 0).ok());  // not recorded

  const auto baseline = telemetry.Summary("baseline");
  ASSERT_TRUE(baseline.has_value());
  EXPECT_EQ(baseline->joins, 2u);
  EXPECT_DOUBLE_EQ(baseline->mean_boundary_jerk, 2.0);
  EXPECT_DOUBLE_EQ(baseline->mean_discontinuity, 2.0);
  const auto seam = telemetry.Summary("seam");
  ASSERT_TRUE(seam.has_value());
  EXPECT_EQ(seam->joins, 1u);
  EXPECT_DOUBLE_EQ(seam->mean_boundary_jerk, 0.0);
  EXPECT_DOUBLE_EQ(seam->mean_discontinuity, 1.0);
  EXPECT_FALSE(telemetry.Summary("rtc").has_value());

  EXPECT_EQ(registry.RenderPrometheusText(),
            "# HELP seam_join_boundary_jerk Boundary jerk |a[t+1] - 2a[t] + a[t-1]| per chunk "
            "join, robot units.\n"
            "# TYPE seam_join_boundary_jerk histogram\n"
            "seam_join_boundary_jerk_count{method=\"baseline\"} 2\n"
            "seam_join_boundary_jerk_sum{method=\"baseline\"} 4\n"
            "seam_join_boundary_jerk_bucket{method=\"baseline\",le=\"0.5\"} 0\n"
            "seam_join_boundary_jerk_bucket{method=\"baseline\",le=\"2\"} 1\n"
            "seam_join_boundary_jerk_bucket{method=\"baseline\",le=\"+Inf\"} 2\n"
            "seam_join_boundary_jerk_count{method=\"seam\"} 1\n"
            "seam_join_boundary_jerk_sum{method=\"seam\"} 0\n"
            "seam_join_boundary_jerk_bucket{method=\"seam\",le=\"0.5\"} 1\n"
            "seam_join_boundary_jerk_bucket{method=\"seam\",le=\"2\"} 1\n"
            "seam_join_boundary_jerk_bucket{method=\"seam\",le=\"+Inf\"} 1\n"
            "# HELP seam_join_boundary_jerk_mean Mean boundary jerk |a[t+1] - 2a[t] + a[t-1]| "
            "over all joins since start (the paper's BJ), robot units.\n"
            "# TYPE seam_join_boundary_jerk_mean gauge\n"
            "seam_join_boundary_jerk_mean{method=\"baseline\"} 2\n"
            "seam_join_boundary_jerk_mean{method=\"seam\"} 0\n"
            "# HELP seam_join_discontinuity Chunk discontinuity |a[t] - a[t-1]| per chunk join, "
            "robot units.\n"
            "# TYPE seam_join_discontinuity histogram\n"
            "seam_join_discontinuity_count{method=\"baseline\"} 2\n"
            "seam_join_discontinuity_sum{method=\"baseline\"} 4\n"
            "seam_join_discontinuity_bucket{method=\"baseline\",le=\"0.5\"} 0\n"
            "seam_join_discontinuity_bucket{method=\"baseline\",le=\"2\"} 1\n"
            "seam_join_discontinuity_bucket{method=\"baseline\",le=\"+Inf\"} 2\n"
            "seam_join_discontinuity_count{method=\"seam\"} 1\n"
            "seam_join_discontinuity_sum{method=\"seam\"} 1\n"
            "seam_join_discontinuity_bucket{method=\"seam\",le=\"0.5\"} 0\n"
            "seam_join_discontinuity_bucket{method=\"seam\",le=\"2\"} 1\n"
            "seam_join_discontinuity_bucket{method=\"seam\",le=\"+Inf\"} 1\n"
            "# HELP seam_join_discontinuity_mean Mean chunk discontinuity |a[t] - a[t-1]| over "
            "all joins since start (the paper's CD), robot units.\n"
            "# TYPE seam_join_discontinuity_mean gauge\n"
            "seam_join_discontinuity_mean{method=\"baseline\"} 2\n"
            "seam_join_discontinuity_mean{method=\"seam\"} 1\n"
            "# HELP seam_joins_total Chunk joins recorded for smoothness telemetry.\n"
            "# TYPE seam_joins_total counter\n"
            "seam_joins_total{method=\"baseline\"} 2\n"
            "seam_joins_total{method=\"seam\"} 1\n");
}

TEST(SmoothnessTelemetryTest, NewHeadMayPointIntoAChunk) {
  // A chunk [4, 1] whose first row is skipped (inference delay d = 1): the join uses rows
  // 1 and 2. a_{t-1} = 0.5, a_t = 1, a_{t+1} = 2 -> jerk |2 - 2 + 0.5| = 0.5.
  MetricsRegistry registry;
  auto telemetry = SmoothnessTelemetry::Create(&registry).value();
  const float previous[] = {0.5f};
  const std::vector<float> chunk = {9.0f, 1.0f, 2.0f, 9.0f};
  const JoinSample join = telemetry->RecordJoin("seam", previous, chunk.data() + 1, 1).value();
  EXPECT_DOUBLE_EQ(join.boundary_jerk, 0.5);
  EXPECT_DOUBLE_EQ(join.discontinuity, 0.5);
}

TEST(SmoothnessTelemetryTest, RejectsTakenNamesAndBadBuckets) {
  MetricsRegistry registry;
  auto telemetry = SmoothnessTelemetry::Create(&registry).value();
  EXPECT_EQ(SmoothnessTelemetry::Create(&registry).status().code(), StatusCode::kAlreadyExists);
  EXPECT_FALSE(SmoothnessTelemetry::Create(nullptr).ok());
  MetricsRegistry other;
  EXPECT_FALSE(SmoothnessTelemetry::Create(&other, {{2.0, 1.0}}).ok());
}

TEST(SmoothnessTelemetryTest, ConcurrentJoinsKeepExactCountsAndMeans) {
  MetricsRegistry registry;
  auto telemetry = SmoothnessTelemetry::Create(&registry).value();
  constexpr int kThreads = 4;
  constexpr int kJoins = 5000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const float zero[] = {0.0f};
      const float step[] = {1.0f, 1.0f};  // jerk 1, discontinuity 1
      const float line[] = {1.0f, 2.0f};  // jerk 0, discontinuity 1
      const std::string method = t % 2 == 0 ? "even" : "odd";
      for (int i = 0; i < kJoins; ++i) {
        ASSERT_TRUE(telemetry->RecordJoin(method, zero, i % 2 == 0 ? step : line, 1).ok());
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const char* method : {"even", "odd"}) {
    const auto summary = telemetry->Summary(method);
    ASSERT_TRUE(summary.has_value());
    EXPECT_EQ(summary->joins, uint64_t{2 * kJoins});
    EXPECT_DOUBLE_EQ(summary->mean_boundary_jerk, 0.5);
    EXPECT_DOUBLE_EQ(summary->mean_discontinuity, 1.0);
  }
}

}  // namespace
}  // namespace seam
