#include "tools/seam_eval/eval_summary.h"

#include <cmath>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

namespace seam::eval {
namespace {

// An episode whose actions are (dx, dy, 0) per step.
EpisodeRecord Episode(int task, int episode, sim::EpisodeStatus outcome,
                      const std::vector<std::pair<float, float>>& deltas) {
  EpisodeRecord record;
  record.job.task = task;
  record.job.episode = episode;
  record.outcome = outcome;
  record.steps = static_cast<int>(deltas.size());
  for (const auto& [dx, dy] : deltas) record.actions.push_back({dx, dy, 0.0f});
  return record;
}

QueryRecord Query(int64_t denoise_us, int64_t guidance_us, seam::v1::GuidanceMethod applied,
                  const std::string& skipped = "") {
  QueryRecord q;
  q.denoise_us = denoise_us;
  q.guidance_us = guidance_us;
  q.num_steps = 10;
  q.applied = applied;
  q.skipped_reason = skipped;
  return q;
}

// K = 2, so the boundaries of a 5-step episode are t = 2 only; interior centres t = 1, 3.
TEST(EvalSummaryTest, PoolsEpisodesPerTaskThenAveragesTasks) {
  using sim::EpisodeStatus;
  const std::vector<EpisodeRecord> episodes = {
      // Task 0: jerks j1, j2, j3 = 1, 1, 0 and 0, 0, 2; steps at t = 2: 1 and 0.
      Episode(0, 0, EpisodeStatus::kSuccess, {{0, 0}, {0, 0}, {1, 0}, {1, 0}, {1, 0}}),
      Episode(0, 1, EpisodeStatus::kCollision, {{0, 0}, {0, 0}, {0, 0}, {0, 0}, {2, 0}}),
      // Task 1: a zig-zag on both axes: every jerk 2·√2, the step at t = 2 is √2.
      Episode(1, 0, EpisodeStatus::kTimeout, {{0, 0}, {1, 1}, {0, 0}, {1, 1}, {0, 0}}),
  };
  std::vector<const EpisodeRecord*> pointers;
  for (const EpisodeRecord& e : episodes) pointers.push_back(&e);
  const MethodSummary s = SummarizeMethod("m", seam::v1::GUIDANCE_METHOD_NONE, pointers, {0, 1}, /*execute_steps=*/2);

  ASSERT_EQ(s.per_task.size(), 2u);
  const TaskSummary& t0 = s.per_task[0];
  EXPECT_EQ(t0.episodes, 2);
  EXPECT_EQ(t0.successes, 1);
  EXPECT_DOUBLE_EQ(t0.success_pct, 50.0);
  EXPECT_EQ(t0.failures.at("collision"), 1);
  EXPECT_DOUBLE_EQ(t0.mean_steps, 5.0);
  EXPECT_DOUBLE_EQ(t0.smoothness.boundary_jerk, 0.5);             // (1 + 0) / 2
  EXPECT_DOUBLE_EQ(t0.smoothness.interior_jerk, 0.75);            // (1 + 0 + 0 + 2) / 4
  EXPECT_DOUBLE_EQ(t0.smoothness.chunk_discontinuity, 0.5);       // (1 + 0) / 2
  EXPECT_DOUBLE_EQ(t0.smoothness.boundary_accel_variance, 0.25);  // var(1, 0)
  EXPECT_EQ(t0.smoothness.boundary_count, 2);

  const double root2 = std::sqrt(2.0);
  const TaskSummary& t1 = s.per_task[1];
  EXPECT_DOUBLE_EQ(t1.success_pct, 0.0);
  EXPECT_EQ(t1.failures.at("timeout"), 1);
  EXPECT_NEAR(t1.smoothness.boundary_jerk, 2 * root2, 1e-12);
  EXPECT_NEAR(t1.smoothness.interior_jerk, 2 * root2, 1e-12);
  EXPECT_NEAR(t1.smoothness.chunk_discontinuity, root2, 1e-12);

  // Tasks weigh equally, whatever their episode counts.
  EXPECT_EQ(s.episodes, 3);
  EXPECT_DOUBLE_EQ(s.success_pct, 25.0);
  EXPECT_NEAR(s.smoothness.boundary_jerk, (0.5 + 2 * root2) / 2, 1e-12);
  EXPECT_NEAR(s.smoothness.interior_jerk, (0.75 + 2 * root2) / 2, 1e-12);
  EXPECT_NEAR(s.smoothness.chunk_discontinuity, (0.5 + root2) / 2, 1e-12);
  EXPECT_NEAR(s.smoothness.boundary_accel_variance, 0.125, 1e-12);
  EXPECT_EQ(s.failures.at("collision"), 1);
  EXPECT_EQ(s.failures.at("timeout"), 1);
  EXPECT_EQ(s.failures.count("success"), 0u);
}

TEST(EvalSummaryTest, ATaskWithoutEpisodesIsAZeroRow) {
  const EpisodeRecord e = Episode(0, 0, sim::EpisodeStatus::kSuccess, {{0, 0}, {1, 0}, {0, 0}, {1, 0}});
  const MethodSummary s = SummarizeMethod("m", seam::v1::GUIDANCE_METHOD_NONE, {&e}, {0, 4}, 2);
  ASSERT_EQ(s.per_task.size(), 2u);
  EXPECT_EQ(s.per_task[1].task, 4);
  EXPECT_EQ(s.per_task[1].episodes, 0);
  EXPECT_EQ(s.per_task[1].smoothness.boundary_count, 0);
  EXPECT_DOUBLE_EQ(s.success_pct, 50.0);
}

TEST(EvalSummaryTest, TimingUsesGuidedQueriesAndComparesToTheBaseline) {
  const auto kSeam = seam::v1::GUIDANCE_METHOD_SEAM;
  const auto kNone = seam::v1::GUIDANCE_METHOD_NONE;
  EpisodeRecord seam = Episode(0, 0, sim::EpisodeStatus::kSuccess, {{0, 0}, {0, 0}, {0, 0}, {0, 0}});
  seam.queries = {Query(100, 0, kNone, "no previous tail"), Query(1000, 20, kSeam), Query(3000, 40, kSeam),
                  Query(2000, 30, kSeam)};
  EpisodeRecord base = Episode(0, 0, sim::EpisodeStatus::kSuccess, {{0, 0}, {0, 0}, {0, 0}, {0, 0}});
  base.queries = {Query(1000, 0, kNone), Query(1200, 0, kNone)};

  std::vector<MethodSummary> summaries = {SummarizeMethod("baseline", kNone, {&base}, {0}, 2),
                                          SummarizeMethod("seam", kSeam, {&seam}, {0}, 2)};
  const TimingSummary& s = summaries[1].timing;
  EXPECT_EQ(s.queries, 4);
  EXPECT_EQ(s.guided_queries, 3);
  EXPECT_EQ(s.skipped.at("no previous tail"), 1);
  EXPECT_DOUBLE_EQ(s.chunk_ms, 2.0);  // the skipped query's 0.1 ms is left out
  EXPECT_DOUBLE_EQ(s.step_ms, 0.2);
  EXPECT_DOUBLE_EQ(s.guidance_ms_per_step, 0.003);
  EXPECT_EQ(s.num_steps, 10);
  EXPECT_DOUBLE_EQ(s.queries_per_step, 1.0);                 // 4 queries, 4 steps
  EXPECT_DOUBLE_EQ(s.denoise_ms_per_control_step, 6.1 / 4);  // every query's loop counts
  EXPECT_FALSE(s.d_cost.has_value());

  FillRelativeTiming(summaries, 0);
  EXPECT_DOUBLE_EQ(*summaries[0].timing.extra_ms_per_step, 0.0);
  EXPECT_DOUBLE_EQ(*summaries[0].timing.d_cost, 1.0);
  EXPECT_DOUBLE_EQ(summaries[0].timing.chunk_ms, 1.1);
  EXPECT_NEAR(*summaries[1].timing.extra_ms_per_step, 0.2 - 0.11, 1e-12);
  EXPECT_NEAR(*summaries[1].timing.d_cost, 2.0 / 1.1, 1e-12);

  const std::string table = FormatMainTable(summaries);
  EXPECT_NE(table.find("seam"), std::string::npos);
  EXPECT_NE(table.find("1.82x"), std::string::npos) << table;
}

TEST(EvalSummaryTest, EachVersionIsTimedAgainstItsOwnBaselineAndCountsWhoAnswered) {
  const auto kSeam = seam::v1::GUIDANCE_METHOD_SEAM;
  const auto kNone = seam::v1::GUIDANCE_METHOD_NONE;
  // v12's loop takes 1 ms (baseline) and 2 ms (SEAM); v13's, a bigger checkpoint, 4 and 6.
  const auto episode = [&](int64_t denoise_us, seam::v1::GuidanceMethod applied, int64_t version) {
    EpisodeRecord e = Episode(0, 0, sim::EpisodeStatus::kSuccess, {{0, 0}, {0, 0}});
    e.queries = {Query(denoise_us, 0, applied), Query(denoise_us, 0, applied)};
    for (QueryRecord& q : e.queries) q.model_version = version;
    return e;
  };
  const EpisodeRecord b12 = episode(1000, kNone, 12), s12 = episode(2000, kSeam, 12);
  const EpisodeRecord b13 = episode(4000, kNone, 13), s13 = episode(6000, kSeam, 13);
  EvalPlan plan;
  for (const auto& [key, kind, version] :
       std::vector<std::tuple<std::string, MethodKind, int64_t>>{{"baseline@v12", MethodKind::kBaseline, 12},
                                                                 {"seam@v12", MethodKind::kSeam, 12},
                                                                 {"baseline@v13", MethodKind::kBaseline, 13},
                                                                 {"seam@v13", MethodKind::kSeam, 13}}) {
    PlannedMethod m;
    m.spec.key = key;
    m.spec.kind = kind;
    m.model_version = version;
    plan.methods.push_back(m);
  }
  std::vector<MethodSummary> summaries = {
      SummarizeMethod("baseline@v12", kNone, {&b12}, {0}, 2), SummarizeMethod("seam@v12", kSeam, {&s12}, {0}, 2),
      SummarizeMethod("baseline@v13", kNone, {&b13}, {0}, 2), SummarizeMethod("seam@v13", kSeam, {&s13}, {0}, 2)};
  EXPECT_EQ(summaries[3].answered_versions, (std::map<int64_t, int64_t>{{13, 2}}));
  FillRelativeTimingPerVersion(summaries, plan);
  EXPECT_DOUBLE_EQ(*summaries[0].timing.d_cost, 1.0);
  EXPECT_DOUBLE_EQ(*summaries[1].timing.d_cost, 2.0);
  EXPECT_DOUBLE_EQ(*summaries[2].timing.d_cost, 1.0);  // v13's own baseline, not v12's
  EXPECT_DOUBLE_EQ(*summaries[3].timing.d_cost, 1.5);
  EXPECT_DOUBLE_EQ(*summaries[3].timing.extra_ms_per_step, 0.6 - 0.4);

  // Without pinned versions: every row against the first baseline, as FillRelativeTiming.
  for (PlannedMethod& m : plan.methods) m.model_version = 0;
  for (MethodSummary& s : summaries) s.timing.d_cost.reset();
  FillRelativeTimingPerVersion(summaries, plan);
  EXPECT_DOUBLE_EQ(*summaries[2].timing.d_cost, 4.0);
  EXPECT_DOUBLE_EQ(*summaries[3].timing.d_cost, 6.0);
  // A version with no baseline row gets no relative timing.
  plan.methods[0].model_version = 12;
  plan.methods[1].model_version = 12;
  plan.methods[2].spec.kind = MethodKind::kSeam;
  for (MethodSummary& s : summaries) s.timing.d_cost.reset();
  FillRelativeTimingPerVersion(summaries, plan);
  EXPECT_TRUE(summaries[1].timing.d_cost.has_value());
  EXPECT_FALSE(summaries[3].timing.d_cost.has_value());
}

TEST(EvalSummaryTest, PerTaskTableHasARowPerTaskAndTheOverall) {
  const EpisodeRecord a = Episode(0, 0, sim::EpisodeStatus::kSuccess, {{0, 0}});
  const EpisodeRecord b = Episode(2, 0, sim::EpisodeStatus::kDropped, {{0, 0}});
  const std::vector<MethodSummary> summaries = {
      SummarizeMethod("baseline", seam::v1::GUIDANCE_METHOD_NONE, {&a, &b}, {0, 2}, 10)};
  const std::string table = FormatPerTaskTable(summaries);
  EXPECT_NE(table.find("T1 "), std::string::npos) << table;
  EXPECT_NE(table.find("T3 "), std::string::npos) << table;
  EXPECT_EQ(table.find("T2 "), std::string::npos) << table;
  EXPECT_NE(table.find("overall"), std::string::npos) << table;
  EXPECT_NE(table.find("50.0"), std::string::npos) << table;
}

}  // namespace
}  // namespace seam::eval
