#include "tools/sim/bifurcation_sim.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam::sim {
namespace {

constexpr int kSeedsPerTask = 200;

int Decisions(const TaskSpec& task) { return task.num_routes == 4 ? 2 : 1; }

double Distance(Vec2 a, Vec2 b) { return std::hypot(a.x - b.x, a.y - b.y); }
Vec2 PositionOf(const State& state) { return {state[0], state[1]}; }

// A task with no obstacles for exercising the episode rules directly.
TaskSpec OpenTask(TaskKind kind) {
  TaskSpec task;
  task.name = "open";
  task.kind = kind;
  task.start = {0.0, 0.0};
  task.object = {0.2, 0.0};
  task.goal = {0.2, 0.3};
  task.max_steps = 100;
  return task;
}

// Moves the effector by `delta` in steps of at most kMaxStep; returns the last status.
EpisodeStatus MoveBy(Episode& episode, Vec2 delta) {
  const double length = std::hypot(delta.x, delta.y);
  const int steps = static_cast<int>(std::ceil(length / kMaxStep));
  EpisodeStatus status = episode.status();
  for (int i = 0; i < steps; ++i) {
    status = episode.Step({static_cast<float>(delta.x / steps), static_cast<float>(delta.y / steps), 0.0f});
  }
  return status;
}

TEST(SimTaskSuiteTest, TenNamedTasksWithTwoOrMoreRoutesAndPickPlaceAmongThem) {
  const auto& suite = TaskSuite();
  ASSERT_GE(suite.size(), 10u);
  std::set<std::string> names;
  int pick_place = 0;
  for (size_t i = 0; i < suite.size(); ++i) {
    const TaskSpec& task = suite[i];
    EXPECT_EQ(task.index, static_cast<int>(i));
    EXPECT_TRUE(names.insert(task.name).second) << task.name;
    EXPECT_TRUE(std::all_of(task.name.begin(), task.name.end(), [](char c) {
      return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
    })) << task.name;
    EXPECT_FALSE(task.prompt.empty());
    EXPECT_GE(task.num_routes, 2);
    EXPECT_GT(task.max_steps, 0);
    EXPECT_LE(task.max_steps, 250) << task.name;
    EXPECT_FALSE(task.pillars.empty() && task.walls.empty()) << task.name;
    EXPECT_GE(ObstacleClearance(task, task.start), 0.3) << task.name;
    EXPECT_GE(ObstacleClearance(task, task.goal), kPlaceRadius) << task.name;
    pick_place += task.kind == TaskKind::kPickPlace;
  }
  EXPECT_GE(pick_place, 5);
}

TEST(SimTaskSuiteTest, FindTaskByNameLabelOrNumber) {
  const auto& suite = TaskSuite();
  Result<const TaskSpec*> by_label = FindTask("T3");
  ASSERT_TRUE(by_label.ok());
  EXPECT_EQ(*by_label, &suite[2]);
  Result<const TaskSpec*> by_number = FindTask("10");
  ASSERT_TRUE(by_number.ok());
  EXPECT_EQ(*by_number, &suite[9]);
  Result<const TaskSpec*> by_name = FindTask(suite[4].name);
  ASSERT_TRUE(by_name.ok());
  EXPECT_EQ(*by_name, &suite[4]);

  for (const char* unknown : {"T0", "T11", "nope", ""}) {
    Result<const TaskSpec*> missing = FindTask(unknown);
    ASSERT_FALSE(missing.ok()) << unknown;
    EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
    EXPECT_NE(missing.status().message().find(suite[0].name), std::string::npos);
  }
}

TEST(SimEpisodeTest, StatusNamesAreTheEvaluationSpellings) {
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kRunning), "running");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kSuccess), "success");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kCollision), "collision");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kOutOfBounds), "out_of_bounds");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kDropped), "dropped");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kTimeout), "timeout");
  EXPECT_STREQ(EpisodeStatusName(EpisodeStatus::kInvalidAction), "invalid_action");
}

TEST(SimEpisodeTest, StartIsJitteredBySeedOnly) {
  const TaskSpec& task = TaskSuite()[0];
  std::set<std::pair<float, float>> starts;
  for (uint64_t seed = 0; seed < 50; ++seed) {
    const Episode episode(task, seed);
    const State state = episode.state();
    EXPECT_LE(std::abs(state[0] - task.start.x), kStartJitter + 1e-6);
    EXPECT_LE(std::abs(state[1] - task.start.y), kStartJitter + 1e-6);
    EXPECT_EQ(state[2], 0.0f);
    EXPECT_EQ(state[3], 0.0f);
    EXPECT_EQ(episode.status(), EpisodeStatus::kRunning);
    starts.insert({state[0], state[1]});
    const State again = Episode(task, seed).state();
    EXPECT_EQ(again, state);
  }
  EXPECT_EQ(starts.size(), 50u);
}

TEST(SimEpisodeTest, PositionStepIsClippedToMaxStepAndGripperToUnitRange) {
  const TaskSpec task = OpenTask(TaskKind::kReach);
  Episode episode(task, 3);
  const Vec2 before = episode.position();
  ASSERT_EQ(episode.Step({0.3f, -0.4f, 7.0f}), EpisodeStatus::kRunning);
  const Vec2 after = episode.position();
  EXPECT_NEAR(Distance(before, after), kMaxStep, 1e-9);
  EXPECT_NEAR((after.x - before.x) / kMaxStep, 0.6, 1e-6);  // direction kept
  EXPECT_NEAR((after.y - before.y) / kMaxStep, -0.8, 1e-6);
  EXPECT_EQ(episode.state()[2], 1.0f);
  ASSERT_EQ(episode.Step({0.0f, 0.01f, -3.0f}), EpisodeStatus::kRunning);
  EXPECT_EQ(episode.state()[2], 0.0f);
  EXPECT_NEAR(episode.position().y - after.y, 0.01, 1e-7);  // under the limit: unchanged
}

TEST(SimEpisodeTest, DrivingIntoThePillarIsACollisionAtItsBoundary) {
  const TaskSpec& task = *FindTask("reach_pillar").value();
  Episode episode(task, 1);
  EpisodeStatus status = EpisodeStatus::kRunning;
  while (status == EpisodeStatus::kRunning) status = episode.Step({0.0f, 0.03f, 0.0f});
  EXPECT_EQ(status, EpisodeStatus::kCollision);
  const double clearance = ObstacleClearance(task, episode.position());
  EXPECT_LT(clearance, kContactRadius);
  EXPECT_GT(clearance, kContactRadius - 0.006);  // stopped where contact began
  const Vec2 stopped = episode.position();
  EXPECT_EQ(episode.Step({0.0f, -0.03f, 0.0f}), EpisodeStatus::kCollision);  // finished
  EXPECT_EQ(episode.position().y, stopped.y);
}

TEST(SimEpisodeTest, AStepCannotTunnelThroughAThinWall) {
  TaskSpec task = OpenTask(TaskKind::kReach);
  task.walls = {{{-0.5, 0.05}, {0.5, 0.052}}};
  Episode episode(task, 0);
  // From y <= 0.03, steps of 0.03 would land on either side of the wall's contact band.
  EXPECT_EQ(MoveBy(episode, {0.0, 0.2}), EpisodeStatus::kCollision);
  EXPECT_LT(episode.position().y, 0.052);
}

TEST(SimEpisodeTest, ACarriedObjectThatTouchesAnObstacleIsACollision) {
  TaskSpec task = OpenTask(TaskKind::kPickPlace);
  task.object = {0.0, 0.05};  // grasped from a 0.05 offset
  task.pillars = {{{0.4, 0.2}, 0.1}};
  Episode episode(task, 0);
  MoveBy(episode, {-episode.position().x, -episode.position().y});
  for (int i = 0; i < 4; ++i) episode.Step({0.0f, 0.0f, 0.25f});
  ASSERT_TRUE(episode.holding());
  const Vec2 offset{episode.object_position().x - episode.position().x,
                    episode.object_position().y - episode.position().y};
  // Move so that the object, not the effector, runs into the pillar's side.
  ASSERT_EQ(MoveBy(episode, {0.0, 0.2 - offset.y - episode.position().y}), EpisodeStatus::kRunning);
  EXPECT_EQ(MoveBy(episode, {0.3, 0.0}), EpisodeStatus::kCollision);
  EXPECT_LT(ObstacleClearance(task, episode.object_position()), kContactRadius);
  EXPECT_GT(ObstacleClearance(task, episode.position()), kContactRadius);
}

TEST(SimEpisodeTest, LeavingTheSquareIsOutOfBounds) {
  const TaskSpec& task = *FindTask("reach_box").value();  // starts at x = -0.9
  Episode episode(task, 5);
  EpisodeStatus status = EpisodeStatus::kRunning;
  while (status == EpisodeStatus::kRunning) status = episode.Step({-0.03f, 0.0f, 0.0f});
  EXPECT_EQ(status, EpisodeStatus::kOutOfBounds);
  EXPECT_GT(std::abs(episode.position().x), 1.0);
  EXPECT_LT(episode.steps(), 10);
}

TEST(SimEpisodeTest, GraspCarryAndReleaseOnTheGoalSucceeds) {
  const TaskSpec task = OpenTask(TaskKind::kPickPlace);
  Episode episode(task, 2);
  ASSERT_EQ(MoveBy(episode, {task.object.x - episode.position().x, task.object.y - episode.position().y}),
            EpisodeStatus::kRunning);
  // g: 0.25, 0.5 (not yet above one half), then 0.75 grasps.
  episode.Step({0.0f, 0.0f, 0.25f});
  episode.Step({0.0f, 0.0f, 0.25f});
  EXPECT_FALSE(episode.holding());
  episode.Step({0.0f, 0.0f, 0.25f});
  EXPECT_TRUE(episode.holding());
  EXPECT_EQ(episode.state()[3], 1.0f);
  const Vec2 object_before = episode.object_position();
  ASSERT_EQ(MoveBy(episode, {0.0, 0.3}), EpisodeStatus::kRunning);
  EXPECT_NEAR(episode.object_position().y - object_before.y, 0.3, 1e-6);
  EXPECT_EQ(episode.Step({0.0f, 0.0f, 0.25f}), EpisodeStatus::kRunning);  // g = 1
  EXPECT_EQ(episode.Step({0.0f, 0.0f, -0.25f}), EpisodeStatus::kRunning);
  EXPECT_EQ(episode.Step({0.0f, 0.0f, -0.25f}), EpisodeStatus::kRunning);  // g = 0.5: held
  EXPECT_EQ(episode.Step({0.0f, 0.0f, -0.25f}), EpisodeStatus::kSuccess);
  EXPECT_FALSE(episode.holding());
}

TEST(SimEpisodeTest, ReleasingAwayFromTheGoalDropsAndClosingAwayFromTheObjectGraspsNothing) {
  const TaskSpec task = OpenTask(TaskKind::kPickPlace);
  Episode far(task, 2);
  MoveBy(far, {-0.2, 0.0});
  for (int i = 0; i < 4; ++i) far.Step({0.0f, 0.0f, 0.25f});
  EXPECT_FALSE(far.holding());
  for (int i = 0; i < 4; ++i) EXPECT_EQ(far.Step({0.0f, 0.0f, -0.25f}), EpisodeStatus::kRunning);

  Episode dropper(task, 2);
  MoveBy(dropper, {task.object.x - dropper.position().x, task.object.y - dropper.position().y});
  for (int i = 0; i < 4; ++i) dropper.Step({0.0f, 0.0f, 0.25f});
  ASSERT_TRUE(dropper.holding());
  MoveBy(dropper, {0.0, -0.2});
  EpisodeStatus status = EpisodeStatus::kRunning;
  for (int i = 0; i < 4 && status == EpisodeStatus::kRunning; ++i) {
    status = dropper.Step({0.0f, 0.0f, -0.25f});
  }
  EXPECT_EQ(status, EpisodeStatus::kDropped);
}

TEST(SimEpisodeTest, ReachSucceedsWithinTheReachRadius) {
  const TaskSpec task = OpenTask(TaskKind::kReach);
  Episode episode(task, 4);
  EpisodeStatus status = EpisodeStatus::kRunning;
  while (status == EpisodeStatus::kRunning) {
    const Vec2 p = episode.position();
    const double dx = task.goal.x - p.x;
    const double dy = task.goal.y - p.y;
    const double scale = 0.01 / std::hypot(dx, dy);
    status = episode.Step({static_cast<float>(dx * scale), static_cast<float>(dy * scale), 0.0f});
  }
  EXPECT_EQ(status, EpisodeStatus::kSuccess);
  EXPECT_LE(Distance(episode.position(), task.goal), kReachRadius);
  EXPECT_GT(Distance(episode.position(), task.goal), kReachRadius - 0.011);
}

TEST(SimEpisodeTest, TimesOutAfterMaxStepsAndThenIgnoresSteps) {
  const TaskSpec& task = TaskSuite()[0];
  Episode episode(task, 9);
  for (int i = 1; i < task.max_steps; ++i) {
    ASSERT_EQ(episode.Step({0.0f, 0.0f, 0.0f}), EpisodeStatus::kRunning) << i;
  }
  EXPECT_EQ(episode.Step({0.0f, 0.0f, 0.0f}), EpisodeStatus::kTimeout);
  EXPECT_EQ(episode.steps(), task.max_steps);
  const State frozen = episode.state();
  EXPECT_EQ(episode.Step({0.02f, 0.0f, 0.5f}), EpisodeStatus::kTimeout);
  EXPECT_EQ(episode.state(), frozen);
  EXPECT_EQ(episode.steps(), task.max_steps);
}

TEST(SimEpisodeTest, NonFiniteActionsAreInvalid) {
  const TaskSpec& task = TaskSuite()[0];
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    for (int dim = 0; dim < kActionDim; ++dim) {
      Episode episode(task, 1);
      const State before = episode.state();
      Action action{0.01f, 0.0f, 0.0f};
      action[dim] = bad;
      EXPECT_EQ(episode.Step(action), EpisodeStatus::kInvalidAction);
      EXPECT_EQ(episode.state(), before);
    }
  }
}

TEST(SimPlannerTest, DemonstrationsAreDeterministicPerSeed) {
  for (const TaskSpec& task : TaskSuite()) {
    const Demonstration a = PlanDemonstration(task, 77);
    const Demonstration b = PlanDemonstration(task, 77);
    EXPECT_EQ(a.routes, b.routes);
    EXPECT_EQ(a.states, b.states);
    EXPECT_EQ(a.actions, b.actions);
    EXPECT_EQ(a.outcome, b.outcome);
    const Demonstration c = PlanDemonstration(task, 78);
    EXPECT_NE(a.actions, c.actions) << task.name;
  }
}

TEST(SimPlannerTest, ReplayingTheActionsReproducesTheStatesAndOutcome) {
  for (const TaskSpec& task : TaskSuite()) {
    const Demonstration demo = PlanDemonstration(task, 1234);
    ASSERT_EQ(demo.task, task.index);
    ASSERT_EQ(demo.states.size(), demo.actions.size());
    ASSERT_FALSE(demo.states.empty());
    Episode episode(task, demo.seed);
    for (size_t t = 0; t < demo.actions.size(); ++t) {
      ASSERT_EQ(episode.state(), demo.states[t]) << task.name << " t=" << t;
      EXPECT_LE(std::hypot(demo.actions[t][0], demo.actions[t][1]), kMaxStep + 1e-7);
      episode.Step(demo.actions[t]);
    }
    EXPECT_EQ(episode.status(), demo.outcome);
  }
}

// The distance from p to the nearest of the path's states (a polyline of dense samples).
double DistanceToPath(const Demonstration& path, double x, double y) {
  double best = std::numeric_limits<double>::infinity();
  for (const State& s : path.states) best = std::min(best, std::hypot(s[0] - x, s[1] - y));
  return best;
}

TEST(SimPlannerTest, DisturbedDemonstrationsReplayAndRecordTheCorrections) {
  PlannerOptions disturbed;
  disturbed.perturbation = 0.006;
  for (const TaskSpec& task : TaskSuite()) {
    const Demonstration plain = PlanDemonstration(task, 4321);
    const Demonstration demo = PlanDemonstration(task, 4321, disturbed);
    EXPECT_TRUE(plain.perturbations.empty());
    ASSERT_EQ(demo.perturbations.size(), demo.actions.size()) << task.name;
    // Its own random stream: the sides and the recorded noise's plan are the seed's.
    EXPECT_EQ(demo.routes, plain.routes) << task.name;
    // actions + perturbations is what ran, so it replays to the recorded states.
    Episode episode(task, demo.seed);
    double pushed = 0.0;
    for (size_t t = 0; t < demo.actions.size(); ++t) {
      ASSERT_EQ(episode.state(), demo.states[t]) << task.name << " t=" << t;
      const Action& p = demo.perturbations[t];
      EXPECT_EQ(p[2], 0.0f);
      pushed += std::hypot(p[0], p[1]);
      const Action executed = ExecutedMove(demo, t);
      EXPECT_EQ(executed[0], demo.actions[t][0] + p[0]);
      episode.Step(executed);
    }
    EXPECT_EQ(episode.status(), demo.outcome) << task.name;
    EXPECT_GT(pushed / demo.actions.size(), 0.002) << task.name;
  }
}

TEST(SimPlannerTest, DisturbedDemonstrationsLeaveThePathAndSteerBackToIt) {
  const TaskSpec& task = TaskSuite()[0];
  PlannerOptions quiet;
  quiet.action_noise = 0.0;
  PlannerOptions disturbed = quiet;
  disturbed.perturbation = 0.006;
  double farthest = 0.0;
  int corrections = 0, pushes = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const Demonstration path = PlanDemonstration(task, seed, quiet);
    const Demonstration demo = PlanDemonstration(task, seed, disturbed);
    for (size_t t = 0; t + 1 < demo.states.size() && t < 60; ++t) {
      const double off = DistanceToPath(path, demo.states[t][0], demo.states[t][1]);
      farthest = std::max(farthest, off);
      if (off < 0.01) continue;
      ++pushes;
      // The recorded move alone would bring the effector closer to the path.
      const double next =
          DistanceToPath(path, demo.states[t][0] + demo.actions[t][0], demo.states[t][1] + demo.actions[t][1]);
      corrections += next < off;
    }
  }
  // Off by several times the undisturbed planner's spread, and recorded correcting back.
  EXPECT_GT(farthest, 0.02);
  ASSERT_GT(pushes, 50);
  EXPECT_GT(static_cast<double>(corrections) / pushes, 0.8);
}

// The step at which a demonstration's kick starts (its first pushed step).
size_t KickStart(const Demonstration& demo) {
  size_t t = 0;
  while (t < demo.perturbations.size() && demo.perturbations[t][0] == 0.0f && demo.perturbations[t][1] == 0.0f) ++t;
  return t;
}

TEST(SimPlannerTest, AKickIsOnePushOverKickStepsMovesAndTheRestIsUndisturbed) {
  PlannerOptions kicked;
  kicked.kick = 0.04;
  for (const TaskSpec& task : TaskSuite()) {
    for (uint64_t seed = 7; seed < 10; ++seed) {
      const Demonstration plain = PlanDemonstration(task, seed);
      const Demonstration demo = PlanDemonstration(task, seed, kicked);
      ASSERT_EQ(demo.perturbations.size(), demo.actions.size()) << task.name;
      EXPECT_EQ(demo.routes, plain.routes) << task.name;
      std::vector<size_t> pushed;
      for (size_t t = 0; t < demo.perturbations.size(); ++t) {
        const Action& p = demo.perturbations[t];
        EXPECT_EQ(p[2], 0.0f);
        if (p[0] != 0.0f || p[1] != 0.0f) pushed.push_back(t);
      }
      // kKickSteps consecutive steps, one push vector, all of them moves (dg = 0).
      ASSERT_EQ(static_cast<int>(pushed.size()), kKickSteps) << task.name << " seed " << seed;
      for (size_t i = 0; i < pushed.size(); ++i) {
        EXPECT_EQ(pushed[i], pushed[0] + i) << task.name;
        EXPECT_EQ(demo.perturbations[pushed[i]], demo.perturbations[pushed[0]]) << task.name;
        EXPECT_EQ(demo.actions[pushed[i]][2], 0.0f) << task.name;
      }
      // Before the kick nothing differs from the undisturbed plan, step for step.
      for (size_t t = 0; t <= pushed[0]; ++t) {
        ASSERT_EQ(demo.states[t], plain.states[t]) << task.name << " t=" << t;
        ASSERT_EQ(demo.actions[t], plain.actions[t]) << task.name << " t=" << t;
      }
      // It replays: actions + perturbations is what ran.
      Episode episode(task, demo.seed);
      for (size_t t = 0; t < demo.actions.size(); ++t) {
        ASSERT_EQ(episode.state(), demo.states[t]) << task.name << " t=" << t;
        episode.Step(ExecutedMove(demo, t));
      }
      EXPECT_EQ(episode.status(), demo.outcome) << task.name;
    }
  }
}

TEST(SimPlannerTest, KicksLandAcrossTheWholePlanAndTheRecordedMovesSteerBack) {
  const TaskSpec& task = TaskSuite()[7];  // carry_around_box: a pick, then a long carry
  PlannerOptions quiet;
  quiet.action_noise = 0.0;
  PlannerOptions kicked = quiet;
  kicked.kick = 0.04;
  double earliest = 1.0, latest = 0.0, mean_size = 0.0;
  int recovered = 0;
  const int seeds = 60;
  for (uint64_t seed = 1; seed <= seeds; ++seed) {
    const Demonstration path = PlanDemonstration(task, seed, quiet);
    const Demonstration demo = PlanDemonstration(task, seed, kicked);
    const size_t start = KickStart(demo);
    ASSERT_LT(start, demo.perturbations.size());
    const double where = static_cast<double>(start) / demo.actions.size();
    earliest = std::min(earliest, where);
    latest = std::max(latest, where);
    const size_t after = start + kKickSteps;
    mean_size += kKickSteps * std::hypot(demo.perturbations[start][0], demo.perturbations[start][1]);
    if (after + 12 >= demo.states.size()) continue;
    // A dozen undisturbed steps later the tracking controller has brought it back.
    const double off = DistanceToPath(path, demo.states[after][0], demo.states[after][1]);
    const double later = DistanceToPath(path, demo.states[after + 12][0], demo.states[after + 12][1]);
    recovered += off < 0.005 || later < 0.25 * off;
  }
  EXPECT_LT(earliest, 0.2);
  EXPECT_GT(latest, 0.6);
  // |N(0, σ² I₂)| has mean σ·sqrt(π/2) ≈ 1.25σ.
  EXPECT_NEAR(mean_size / seeds, 1.25 * kicked.kick, 0.35 * kicked.kick);
  EXPECT_GT(recovered, seeds * 3 / 4);
}

TEST(SimPlannerTest, KicksAfterTheDecisionLandOnlyFromTheFirstDecisionPointOn) {
  PlannerOptions anywhere;
  anywhere.kick = 0.04;
  PlannerOptions after = anywhere;
  after.kick_after_decision = true;
  // T1 decides at (0, -0.2) on its straight approach from y = -0.9; T8 after its pick, at
  // (0, -0.2) too, on the way from the object at y = -0.55.
  for (int index : {0, 7}) {
    const TaskSpec& task = TaskSuite()[index];
    double lowest_after = 1.0, lowest_anywhere = 1.0;
    for (uint64_t seed = 1; seed <= 40; ++seed) {
      const Demonstration a = PlanDemonstration(task, seed, after);
      const Demonstration b = PlanDemonstration(task, seed, anywhere);
      const size_t ta = KickStart(a), tb = KickStart(b);
      ASSERT_LT(ta, a.states.size()) << task.name;
      ASSERT_LT(tb, b.states.size()) << task.name;
      lowest_after = std::min(lowest_after, static_cast<double>(a.states[ta][1]));
      lowest_anywhere = std::min(lowest_anywhere, static_cast<double>(b.states[tb][1]));
      if (task.kind == TaskKind::kPickPlace) {
        EXPECT_EQ(a.states[ta][3], 1.0f) << "kicked before the pick";
      }
    }
    // Corner rounding starts the turn a little before the waypoint, so allow 0.05.
    EXPECT_GT(lowest_after, -0.25) << task.name;
    EXPECT_LT(lowest_anywhere, -0.4) << task.name;
  }
}

TEST(SimPlannerTest, PlannedDemonstrationsSucceedAndUseEverySideEvenly) {
  for (const TaskSpec& task : TaskSuite()) {
    int successes = 0;
    int longest = 0;
    std::vector<int> right(Decisions(task), 0);
    std::vector<int> combination(task.num_routes, 0);
    for (uint64_t seed = 0; seed < kSeedsPerTask; ++seed) {
      const Demonstration demo = PlanDemonstration(task, seed + 1000 * task.index);
      successes += demo.outcome == EpisodeStatus::kSuccess;
      longest = std::max(longest, static_cast<int>(demo.states.size()));
      ASSERT_EQ(static_cast<int>(demo.routes.size()), Decisions(task));
      int code = 0;
      for (int d = 0; d < Decisions(task); ++d) {
        right[d] += demo.routes[d];
        code |= demo.routes[d] << d;
      }
      ++combination[code];
    }
    EXPECT_GE(successes, kSeedsPerTask * 99 / 100) << task.name;
    EXPECT_LT(longest, task.max_steps) << task.name;
    for (int d = 0; d < Decisions(task); ++d) {
      const double share = static_cast<double>(right[d]) / kSeedsPerTask;
      EXPECT_GE(share, 0.4) << task.name << " decision " << d;
      EXPECT_LE(share, 0.6) << task.name << " decision " << d;
    }
    for (int route = 0; route < task.num_routes; ++route) {
      EXPECT_GE(combination[route], kSeedsPerTask / task.num_routes / 2) << task.name << " route " << route;
    }
  }
}

TEST(SimPlannerTest, ForcedRoutesAreFollowedAndPassOnTheNamedSide) {
  for (const TaskSpec& task : TaskSuite()) {
    for (int route = 0; route < task.num_routes; ++route) {
      std::vector<int> sides;
      for (int d = 0; d < Decisions(task); ++d) sides.push_back((route >> d) & 1);
      const Demonstration demo = PlanDemonstrationForRoutes(task, 5, sides);
      EXPECT_EQ(demo.routes, sides);
      EXPECT_EQ(demo.outcome, EpisodeStatus::kSuccess) << task.name << " route " << route;
    }
    // Side 0 is the left of the initial direction of travel: the path's first swerve has a
    // positive cross product with the start-to-first-obstacle direction.
    const Demonstration left = PlanDemonstrationForRoutes(task, 5, std::vector<int>(Decisions(task), 0));
    const Demonstration right = PlanDemonstrationForRoutes(task, 5, std::vector<int>(Decisions(task), 1));
    const Vec2 start = PositionOf(left.states.front());
    const Vec2 early = PositionOf(left.states[20]);
    const Vec2 heading{early.x - start.x, early.y - start.y};
    auto lateral = [&](const Demonstration& demo) {
      double extreme = 0.0;
      for (size_t t = 20; t < 70 && t < demo.states.size(); ++t) {
        const Vec2 p = PositionOf(demo.states[t]);
        const double cross = heading.x * (p.y - start.y) - heading.y * (p.x - start.x);
        if (std::abs(cross) > std::abs(extreme)) extreme = cross;
      }
      return extreme;
    };
    EXPECT_GT(lateral(left), 0.0) << task.name;
    EXPECT_LT(lateral(right), 0.0) << task.name;
  }
}

// The step budget is about 1.6× the nominal demonstration (no jitter, no noise, the
// longest route), and every route's nominal demonstration keeps well clear of obstacles.
TEST(SimPlannerTest, MaxStepsIsAboutOnePointSixTimesTheNominalDemonstration) {
  PlannerOptions nominal;
  nominal.speed_jitter = 0.0;
  nominal.clearance_jitter = 0.0;
  nominal.action_noise = 0.0;
  for (const TaskSpec& task : TaskSuite()) {
    int longest = 0;
    for (int route = 0; route < task.num_routes; ++route) {
      std::vector<int> sides;
      for (int d = 0; d < Decisions(task); ++d) sides.push_back((route >> d) & 1);
      const Demonstration demo = PlanDemonstrationForRoutes(task, 0, sides, nominal);
      ASSERT_EQ(demo.outcome, EpisodeStatus::kSuccess) << task.name;
      longest = std::max(longest, static_cast<int>(demo.states.size()));
      for (const State& state : demo.states) {
        ASSERT_GT(ObstacleClearance(task, PositionOf(state)), 0.07) << task.name;
        ASSERT_LT(std::max(std::abs(state[0]), std::abs(state[1])), 0.95) << task.name;
      }
    }
    const double ratio = static_cast<double>(task.max_steps) / longest;
    EXPECT_GE(ratio, 1.5) << task.name << " nominal length " << longest;
    EXPECT_LE(ratio, 1.7) << task.name << " nominal length " << longest;
  }
}

// Bifurcation needs the route to be invisible in the state for a while: demonstrations of
// the two sides of the first obstacle agree on their first 20 states (bit-for-bit for one
// seed; in distribution across seeds), then separate widely.
TEST(SimPlannerTest, TheFirstRouteChoiceIsAmbiguousForTwentyStepsThenSeparates) {
  constexpr size_t kAmbiguousSteps = 20;
  for (const TaskSpec& task : TaskSuite()) {
    for (uint64_t seed : {3u, 4u}) {
      std::vector<int> left(Decisions(task), 0);
      std::vector<int> right = left;
      right[0] = 1;
      const Demonstration a = PlanDemonstrationForRoutes(task, seed, left);
      const Demonstration b = PlanDemonstrationForRoutes(task, seed, right);
      for (size_t t = 0; t < kAmbiguousSteps; ++t) {
        ASSERT_EQ(a.states[t], b.states[t]) << task.name << " t=" << t;
        ASSERT_EQ(a.actions[t], b.actions[t]) << task.name << " t=" << t;
      }
    }

    std::vector<Vec2> sum[2];
    std::vector<int> count[2];
    for (auto& s : sum) s.assign(task.max_steps, {});
    for (auto& c : count) c.assign(task.max_steps, 0);
    for (uint64_t seed = 0; seed < kSeedsPerTask; ++seed) {
      const Demonstration demo = PlanDemonstration(task, seed);
      const int side = demo.routes[0];
      for (size_t t = 0; t < demo.states.size(); ++t) {
        sum[side][t].x += demo.states[t][0];
        sum[side][t].y += demo.states[t][1];
        ++count[side][t];
      }
    }
    double separation = 0.0;
    for (int t = 0; t < task.max_steps; ++t) {
      if (count[0][t] < 20 || count[1][t] < 20) break;
      const Vec2 mean0{sum[0][t].x / count[0][t], sum[0][t].y / count[0][t]};
      const Vec2 mean1{sum[1][t].x / count[1][t], sum[1][t].y / count[1][t]};
      if (t < static_cast<int>(kAmbiguousSteps)) {
        EXPECT_LT(Distance(mean0, mean1), 0.01) << task.name << " t=" << t;
      }
      separation = std::max(separation, Distance(mean0, mean1));
    }
    EXPECT_GT(separation, 0.3) << task.name;
  }
}

// No instantaneous corners: without noise, consecutive position actions differ by no more
// than the speed ramps allow (0.2 × speed per step), where a sharp 45° turn would be 0.77 ×.
TEST(SimPlannerTest, SwervesAreSmooth) {
  PlannerOptions quiet;
  quiet.action_noise = 0.0;
  for (const TaskSpec& task : TaskSuite()) {
    for (uint64_t seed = 0; seed < 20; ++seed) {
      const Demonstration demo = PlanDemonstration(task, seed, quiet);
      double largest = 0.0;
      for (size_t t = 1; t < demo.actions.size(); ++t) {
        const double change =
            std::hypot(demo.actions[t][0] - demo.actions[t - 1][0], demo.actions[t][1] - demo.actions[t - 1][1]);
        largest = std::max(largest, change);
      }
      EXPECT_LT(largest, 0.3 * quiet.speed * (1.0 + quiet.speed_jitter)) << task.name << " seed " << seed;
    }
  }
}

TEST(SimPlannerTest, GripperRampsInQuarterStepsWhileMotionPauses) {
  for (const TaskSpec& task : TaskSuite()) {
    const Demonstration demo = PlanDemonstration(task, 21);
    int closing = 0;
    int opening = 0;
    for (const Action& action : demo.actions) {
      if (action[2] == 0.0f) continue;
      EXPECT_EQ(std::abs(action[2]), 0.25f);
      EXPECT_EQ(action[0], 0.0f);
      EXPECT_EQ(action[1], 0.0f);
      (action[2] > 0.0f ? closing : opening) += 1;
    }
    if (task.kind == TaskKind::kReach) {
      EXPECT_EQ(closing + opening, 0) << task.name;
    } else {
      EXPECT_EQ(closing, 4) << task.name;
      EXPECT_EQ(opening, 3) << task.name;  // the release at g < 0.5 ends the episode
      EXPECT_EQ(demo.states.back()[3], 1.0f);
    }
  }
}

TEST(SimPlannerTest, OptionsShapeSpeedAndNoise) {
  const TaskSpec& task = TaskSuite()[0];
  auto cruise_speed = [](const Demonstration& demo) { return std::hypot(demo.actions[15][0], demo.actions[15][1]); };
  PlannerOptions exact;
  exact.speed = 0.015;
  exact.speed_jitter = 0.0;
  exact.action_noise = 0.0;
  EXPECT_NEAR(cruise_speed(PlanDemonstration(task, 8, exact)), 0.015, 1e-6);

  PlannerOptions jittered;
  jittered.action_noise = 0.0;
  double slowest = 1.0;
  double fastest = 0.0;
  for (uint64_t seed = 0; seed < 100; ++seed) {
    const double speed = cruise_speed(PlanDemonstration(task, seed, jittered));
    slowest = std::min(slowest, speed);
    fastest = std::max(fastest, speed);
  }
  EXPECT_GE(slowest, 0.02 * 0.85 - 1e-6);
  EXPECT_LE(fastest, 0.02 * 1.15 + 1e-6);
  EXPECT_GT(fastest - slowest, 0.02 * 0.2);

  // The same seed with and without noise: same plan, perturbed by about action_noise.
  PlannerOptions noisy = jittered;
  noisy.action_noise = 0.002;
  const Demonstration clean = PlanDemonstration(task, 8, jittered);
  const Demonstration perturbed = PlanDemonstration(task, 8, noisy);
  double squared = 0.0;
  for (int t = 5; t < 25; ++t) {
    squared += std::pow(clean.actions[t][0] - perturbed.actions[t][0], 2) +
               std::pow(clean.actions[t][1] - perturbed.actions[t][1], 2);
  }
  const double rms_per_axis = std::sqrt(squared / 40.0);
  EXPECT_GT(rms_per_axis, 0.0005);
  EXPECT_LT(rms_per_axis, 0.006);
}

}  // namespace
}  // namespace seam::sim
