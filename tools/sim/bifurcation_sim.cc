#include "tools/sim/bifurcation_sim.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <utility>

namespace seam::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
Vec2 operator*(double s, Vec2 a) { return {s * a.x, s * a.y}; }
double Norm(Vec2 a) { return std::hypot(a.x, a.y); }
double Distance(Vec2 a, Vec2 b) { return Norm(a - b); }
Vec2 Normalized(Vec2 a) { return (1.0 / Norm(a)) * a; }
// Counter-clockwise perpendicular: "left" of a direction of travel in a y-up world.
Vec2 LeftOf(Vec2 u) { return {-u.y, u.x}; }

// Portable draws: std::uniform_real_distribution and std::normal_distribution differ
// between standard libraries, and the demonstrations must be reproducible anywhere.
double Uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }
double UniformSymmetric(std::mt19937_64& rng, double half_width) { return half_width * (2.0 * Uniform01(rng) - 1.0); }
double StandardNormal(std::mt19937_64& rng) {
  const double u1 = 1.0 - Uniform01(rng);  // (0, 1]: log stays finite
  const double u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}
int FairCoin(std::mt19937_64& rng) { return static_cast<int>(rng() >> 63); }

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// The planner's stream is derived from the episode seed but is a different stream from the
// Episode's start jitter, so the route coin is independent of where the episode starts.
uint64_t PlannerStreamSeed(uint64_t seed) { return SplitMix64(seed ^ 0x5ea3b1fc0a7d2e19ULL); }
uint64_t PerturbationStreamSeed(uint64_t seed) { return SplitMix64(seed ^ 0x9d1c4e7a3b5f6082ULL); }

double BoxSignedDistance(const Box& box, Vec2 p) {
  const double dx = std::max(box.min.x - p.x, p.x - box.max.x);
  const double dy = std::max(box.min.y - p.y, p.y - box.max.y);
  if (dx <= 0.0 && dy <= 0.0) return std::max(dx, dy);
  return std::hypot(std::max(dx, 0.0), std::max(dy, 0.0));
}

bool OutOfBounds(Vec2 p) { return std::abs(p.x) > 1.0 || std::abs(p.y) > 1.0; }

// A step is swept in sub-steps no longer than this, so no obstacle thinner than twice
// kContactRadius can be tunnelled through at kMaxStep.
constexpr double kSweepSpacing = 0.005;

// ---------------------------------------------------------------------------------------
// Planner
// ---------------------------------------------------------------------------------------

constexpr int kGripperRampSteps = 4;
constexpr double kGripperRampDelta = 1.0 / kGripperRampSteps;
// Moves start from and come to rest over this many steps (a trapezoidal speed profile), so
// the demonstrated actions have no velocity jumps at picks and places.
constexpr int kSpeedRampSteps = 5;
constexpr double kMinStopSpeedFraction = 0.15;
// Fraction of the tracking error fed back each step: noise perturbs the path without
// accumulating into a random walk.
constexpr double kTrackingGain = 0.25;
// Per-step correlation of the action noise (an AR(1) process with the requested std).
constexpr double kNoiseCorrelation = 0.8;
// Corners of the waypoint polyline are rounded by three passes of a moving average of
// this half-width (arc length), i.e. over ±3·kSmoothHalfWidth around each corner.
constexpr double kDenseSpacing = 0.004;
constexpr double kSmoothHalfWidth = 0.05;

enum class PhaseKind { kMove, kClose, kOpen };

struct Phase {
  PhaseKind kind = PhaseKind::kMove;
  std::vector<Vec2> waypoints;  // kMove: where to go, starting from the previous phase's end
  bool stop_at_end = true;      // kMove: decelerate to rest at the last waypoint
};

// Builds the waypoint plan of one demonstration. Obstacles are passed by waypoints at a
// jittered clearance from their boundary; each waypoint draws its own clearance.
class RouteBuilder {
 public:
  RouteBuilder(const PlannerOptions& options, std::mt19937_64* rng) : options_(options), rng_(rng) {}

  void MoveTo(Vec2 p) { CurrentMove().waypoints.push_back(p); }

  // Three waypoints on the circle of radius r + clearance around the pillar: diagonally
  // before it, beside it and diagonally after it, on the chosen side of the travel axis.
  void PassCircle(const Circle& pillar, Vec2 travel, int side) {
    MarkDecision();
    const Vec2 u = Normalized(travel);
    const Vec2 n = side == 0 ? LeftOf(u) : -1.0 * LeftOf(u);
    for (double angle : {-kPi / 4.0, 0.0, kPi / 4.0}) {
      const double radius = pillar.radius + Clearance();
      MoveTo(pillar.center + radius * (std::cos(angle) * n + std::sin(angle) * u));
    }
  }

  // Two waypoints beside the box's face on the chosen side, just before its front face and
  // just after its back face. `travel` must be axis-aligned.
  void PassBox(const Box& box, Vec2 travel, int side) {
    MarkDecision();
    const Vec2 u = Normalized(travel);
    const Vec2 n = side == 0 ? LeftOf(u) : -1.0 * LeftOf(u);
    const Vec2 center = 0.5 * (box.min + box.max);
    const Vec2 half = 0.5 * (box.max - box.min);
    const double half_along = std::abs(u.x) * half.x + std::abs(u.y) * half.y;
    const double half_across = std::abs(n.x) * half.x + std::abs(n.y) * half.y;
    const double before = Clearance();
    MoveTo(center + (half_across + before) * n - (half_along + 0.5 * before) * u);
    const double after = Clearance();
    MoveTo(center + (half_across + after) * n + (half_along + 0.5 * after) * u);
  }

  // Straight through a gap of a wall of half-thickness `half_depth` centred on
  // `gap_center`, entering and leaving at a clearance from the wall's faces.
  void ThroughGap(Vec2 gap_center, Vec2 travel, double half_depth) {
    MarkDecision();
    const Vec2 u = Normalized(travel);
    MoveTo(gap_center - (half_depth + Clearance()) * u);
    MoveTo(gap_center + (half_depth + Clearance()) * u);
  }

  // The first decision: the move phase it is in (-1 while there is none) and the waypoint
  // it is taken at, the last one before the first obstacle is passed (none when the phase
  // passes it from its start).
  int decision_phase() const { return decision_phase_; }
  std::optional<Vec2> decision_point() const { return decision_point_; }

  void CloseGripper() { phases_.push_back({PhaseKind::kClose, {}, true}); }
  void OpenGripper() { phases_.push_back({PhaseKind::kOpen, {}, true}); }

  // The plan; a final move (a reach) runs through its goal instead of stopping, since the
  // episode succeeds on arrival.
  std::vector<Phase> Take() {
    if (!phases_.empty() && phases_.back().kind == PhaseKind::kMove) {
      phases_.back().stop_at_end = false;
    }
    return std::move(phases_);
  }

 private:
  Phase& CurrentMove() {
    if (phases_.empty() || phases_.back().kind != PhaseKind::kMove) {
      phases_.push_back({PhaseKind::kMove, {}, true});
    }
    return phases_.back();
  }
  double Clearance() { return options_.clearance + UniformSymmetric(*rng_, options_.clearance_jitter); }
  void MarkDecision() {
    if (decision_phase_ >= 0) return;
    const Phase& move = CurrentMove();
    decision_phase_ = static_cast<int>(phases_.size()) - 1;
    if (!move.waypoints.empty()) decision_point_ = move.waypoints.back();
  }

  const PlannerOptions& options_;
  std::mt19937_64* rng_;
  std::vector<Phase> phases_;
  int decision_phase_ = -1;
  std::optional<Vec2> decision_point_;
};

using PlanFunction = void (*)(const TaskSpec& task, const std::vector<int>& routes, RouteBuilder& plan);

// Points every kDenseSpacing along the polyline (its end point included).
std::vector<Vec2> ResamplePolyline(const std::vector<Vec2>& polyline) {
  std::vector<Vec2> dense{polyline.front()};
  double carried = 0.0;  // arc length walked since the last emitted point
  for (size_t i = 1; i < polyline.size(); ++i) {
    const Vec2 a = polyline[i - 1];
    const Vec2 b = polyline[i];
    const double length = Distance(a, b);
    if (length <= 0.0) continue;
    double s = kDenseSpacing - carried;
    while (s <= length) {
      dense.push_back(a + (s / length) * (b - a));
      s += kDenseSpacing;
    }
    carried = length - (s - kDenseSpacing);
  }
  if (Distance(dense.back(), polyline.back()) > 1e-9) dense.push_back(polyline.back());
  return dense;
}

// Moving averages with point-reflected ends: a straight first or last segment stays
// straight and its end point stays exactly where it was.
std::vector<Vec2> SmoothPath(const std::vector<Vec2>& dense) {
  const int n = static_cast<int>(dense.size());
  const int half = std::max(1, static_cast<int>(std::lround(kSmoothHalfWidth / kDenseSpacing)));
  std::vector<Vec2> current = dense;
  std::vector<Vec2> next(dense.size());
  auto at = [&](int i) -> Vec2 {
    if (i < 0) return 2.0 * current.front() - current[std::min(-i, n - 1)];
    if (i >= n) return 2.0 * current.back() - current[std::max(2 * (n - 1) - i, 0)];
    return current[i];
  };
  for (int pass = 0; pass < 3; ++pass) {
    for (int i = 0; i < n; ++i) {
      Vec2 sum;
      for (int k = -half; k <= half; ++k) sum = sum + at(i + k);
      next[i] = (1.0 / (2 * half + 1)) * sum;
    }
    std::swap(current, next);
  }
  return current;
}

// Positions after each step along the path at `speed` per step, ramping up from rest and,
// if `stop`, back down to rest at the end.
std::vector<Vec2> SampleAlongPath(const std::vector<Vec2>& path, double speed, bool stop) {
  if (path.size() < 2) return {};
  std::vector<double> arc(path.size(), 0.0);
  double total = 0.0;
  for (size_t i = 1; i < path.size(); ++i) {
    total += Distance(path[i - 1], path[i]);
    arc[i] = total;
  }
  const double deceleration = speed / kSpeedRampSteps;
  std::vector<Vec2> samples;
  double s = 0.0;
  size_t segment = 1;
  for (int k = 0; s < total; ++k) {
    double v = speed * std::min(1.0, static_cast<double>(k + 1) / kSpeedRampSteps);
    if (stop) {
      // The fastest v from which steps v, v − a, v − 2a, … (a = deceleration) still fit
      // in the remaining distance d: v (v + a) / (2a) = d.
      const double a = deceleration;
      const double braking = 0.5 * (-a + std::sqrt(a * a + 8.0 * a * (total - s)));
      v = std::min(v, std::max(kMinStopSpeedFraction * speed, braking));
    }
    s = std::min(total, s + v);
    while (segment + 1 < path.size() && arc[segment] < s) ++segment;
    const double length = arc[segment] - arc[segment - 1];
    const double f = length > 0.0 ? (s - arc[segment - 1]) / length : 1.0;
    samples.push_back(path[segment - 1] + f * (path[segment] - path[segment - 1]));
  }
  return samples;
}

// ---------------------------------------------------------------------------------------
// The ten tasks. Coordinates are y-up; every task starts on the symmetry axis of its first
// obstacle. The decision point (the first MoveTo) lies 0.6–0.7 along the axis, and corner
// rounding reaches 0.15 back from it, so the two sides share 0.45–0.55 of straight approach
// (22–28 steps at the nominal speed; the tasks that pick first add the pick on the axis).
// ---------------------------------------------------------------------------------------

struct TaskDefinition {
  TaskSpec spec;
  int decisions = 1;
  PlanFunction plan = nullptr;
};

TaskSpec MakeSpec(std::string name, std::string prompt, TaskKind kind, Vec2 start, Vec2 object, Vec2 goal,
                  std::vector<Circle> pillars, std::vector<Box> walls, int max_steps) {
  TaskSpec spec;
  spec.name = std::move(name);
  spec.prompt = std::move(prompt);
  spec.kind = kind;
  spec.start = start;
  spec.object = object;
  spec.goal = goal;
  spec.pillars = std::move(pillars);
  spec.walls = std::move(walls);
  spec.max_steps = max_steps;
  return spec;
}

Vec2 GapCenter(const Box& lower_side, const Box& upper_side, bool horizontal_wall) {
  if (horizontal_wall) {
    return {0.5 * (lower_side.max.x + upper_side.min.x), 0.5 * (lower_side.min.y + lower_side.max.y)};
  }
  return {0.5 * (lower_side.min.x + lower_side.max.x), 0.5 * (lower_side.max.y + upper_side.min.y)};
}

constexpr Vec2 kUp{0.0, 1.0};
constexpr Vec2 kRight{1.0, 0.0};

std::vector<TaskDefinition> MakeDefinitions() {
  std::vector<TaskDefinition> defs;
  auto add = [&](TaskSpec spec, int decisions, PlanFunction plan) {
    spec.index = static_cast<int>(defs.size());
    spec.num_routes = 1 << decisions;
    defs.push_back({std::move(spec), decisions, plan});
  };

  // T1: one pillar between start and goal.
  add(MakeSpec("reach_pillar", "reach past pillar", TaskKind::kReach, {0.0, -0.9}, {}, {0.0, 0.82},
               {{{0.0, 0.12}, 0.16}}, {}, 150),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({0.0, -0.2});
        b.PassCircle(t.pillars[0], kUp, r[0]);
        b.MoveTo(t.goal);
      });

  // T2: a wall across the square with two gaps; the start faces the wall between them.
  add(MakeSpec("reach_wall_gap", "reach through wall gap", TaskKind::kReach, {0.0, -0.9}, {}, {0.0, 0.82}, {},
               {{{-1.0, 0.15}, {-0.48, 0.27}}, {{-0.22, 0.15}, {0.22, 0.27}}, {{0.48, 0.15}, {1.0, 0.27}}}, 160),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({0.0, -0.25});
        const Vec2 gap = r[0] == 0 ? GapCenter(t.walls[0], t.walls[1], true) : GapCenter(t.walls[1], t.walls[2], true);
        b.ThroughGap(gap, kUp, 0.5 * (t.walls[1].max.y - t.walls[1].min.y));
        b.MoveTo(t.goal);
      });

  // T3: two pillars in a row along the diagonal: four routes.
  add(MakeSpec("reach_two_pillars", "reach past two pillars", TaskKind::kReach, {-0.82, -0.82}, {}, {0.74, 0.74},
               {{{-0.15, -0.15}, 0.12}, {{0.38, 0.38}, 0.12}}, {}, 200),
      2, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        const Vec2 u = Normalized({1.0, 1.0});
        b.MoveTo(t.pillars[0].center - 0.32 * u);
        b.PassCircle(t.pillars[0], u, r[0]);
        // Between the pillars the path stays on the first pillar's side (so the second
        // choice is not yet visible) but only half as far out, which keeps the turns gentle.
        const double first_side = r[0] == 0 ? 1.0 : -1.0;
        b.MoveTo(0.5 * (t.pillars[0].center + t.pillars[1].center) + (0.08 * first_side) * LeftOf(u));
        b.PassCircle(t.pillars[1], u, r[1]);
        b.MoveTo(t.goal);
      });

  // T4: a block across a left-to-right reach.
  add(MakeSpec("reach_box", "reach past block", TaskKind::kReach, {-0.9, 0.0}, {}, {0.85, 0.0}, {},
               {{{0.0, -0.15}, {0.24, 0.15}}}, 150),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({-0.25, 0.0});
        b.PassBox(t.walls[0], kRight, r[0]);
        b.MoveTo(t.goal);
      });

  // T5: the object stands behind a pillar; the place leg is clear.
  add(MakeSpec("pick_behind_pillar", "pick behind pillar", TaskKind::kPickPlace, {0.0, -0.92}, {0.0, 0.45},
               {-0.6, 0.78}, {{{0.0, 0.02}, 0.14}}, {}, 200),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({0.0, -0.28});
        b.PassCircle(t.pillars[0], kUp, r[0]);
        b.MoveTo(t.object);
        b.CloseGripper();
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  // T6: a clear pick, then a carry around a pillar.
  add(MakeSpec("carry_around_pillar", "carry past pillar", TaskKind::kPickPlace, {-0.92, -0.3}, {-0.55, -0.3},
               {0.7, -0.3}, {{{0.15, -0.3}, 0.14}}, {}, 160),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo(t.object);
        b.CloseGripper();
        b.MoveTo({-0.15, -0.3});
        b.PassCircle(t.pillars[0], kRight, r[0]);
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  // T7: a pillar on each leg: four routes.
  add(MakeSpec("pick_place_two_pillars", "pick place two pillars", TaskKind::kPickPlace, {-0.55, -0.92}, {-0.55, 0.4},
               {0.6, 0.4}, {{{-0.55, -0.05}, 0.13}, {{0.05, 0.4}, 0.13}}, {}, 240),
      2, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({-0.55, -0.3});
        b.PassCircle(t.pillars[0], kUp, r[0]);
        b.MoveTo(t.object);
        b.CloseGripper();
        b.MoveTo({-0.25, 0.4});
        b.PassCircle(t.pillars[1], kRight, r[1]);
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  // T8: a clear pick, then a carry around a block.
  add(MakeSpec("carry_around_box", "carry past block", TaskKind::kPickPlace, {0.0, -0.92}, {0.0, -0.55}, {0.0, 0.75},
               {}, {{{-0.15, 0.05}, {0.15, 0.3}}}, 170),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo(t.object);
        b.CloseGripper();
        b.MoveTo({0.0, -0.2});
        b.PassBox(t.walls[0], kUp, r[0]);
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  // T9: a clear pick, then a carry through one of two gaps in an upright wall.
  add(MakeSpec("carry_through_gap", "carry through gap", TaskKind::kPickPlace, {-0.92, 0.0}, {-0.6, 0.0}, {0.8, 0.0},
               {}, {{{0.2, -1.0}, {0.32, -0.48}}, {{0.2, -0.22}, {0.32, 0.22}}, {{0.2, 0.48}, {0.32, 1.0}}}, 180),
      1, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo(t.object);
        b.CloseGripper();
        b.MoveTo({-0.2, 0.0});
        // Travelling +x, the left side is +y: route 0 takes the upper gap.
        const Vec2 gap =
            r[0] == 0 ? GapCenter(t.walls[1], t.walls[2], false) : GapCenter(t.walls[0], t.walls[1], false);
        b.ThroughGap(gap, kRight, 0.5 * (t.walls[1].max.x - t.walls[1].min.x));
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  // T10: the object behind a block, placed diagonally across past a pillar: four routes.
  add(MakeSpec("pick_box_place_pillar", "pick box place pillar", TaskKind::kPickPlace, {0.55, -0.9}, {0.55, 0.38},
               {-0.55, -0.25}, {{{0.0, 0.065}, 0.12}}, {{{0.43, -0.1}, {0.67, 0.1}}}, 250),
      2, [](const TaskSpec& t, const std::vector<int>& r, RouteBuilder& b) {
        b.MoveTo({0.55, -0.3});
        b.PassBox(t.walls[0], kUp, r[0]);
        b.MoveTo(t.object);
        b.CloseGripper();
        const Vec2 u = Normalized(t.goal - t.object);
        b.MoveTo(t.pillars[0].center - 0.3 * u);
        b.PassCircle(t.pillars[0], u, r[1]);
        b.MoveTo(t.goal);
        b.OpenGripper();
      });

  return defs;
}

const std::vector<TaskDefinition>& Definitions() {
  static const std::vector<TaskDefinition> definitions = MakeDefinitions();
  return definitions;
}

// Every move phase's targets, chained from `start`: they depend on the plan only, so a
// kick's step can be drawn over all the moves before any is executed. kick_starts are the
// (0-based, over all moves) moves a kick may start at: those followed by kKickSteps - 1
// more moves of their own phase, so a kick is never split by a gripper ramp, and with
// `after_decision` none before the target nearest the first decision point.
struct MovePlan {
  std::vector<std::vector<Vec2>> targets;  // per phase; empty for a gripper phase
  std::vector<int> kick_starts;
};

MovePlan PlanMoves(const std::vector<Phase>& phases, Vec2 start, double speed, bool after_decision, int decision_phase,
                   const std::optional<Vec2>& decision_point) {
  MovePlan plan;
  plan.targets.resize(phases.size());
  Vec2 from = start;
  int moves = 0;
  for (size_t p = 0; p < phases.size(); ++p) {
    if (phases[p].kind != PhaseKind::kMove) continue;
    std::vector<Vec2> polyline{from};
    polyline.insert(polyline.end(), phases[p].waypoints.begin(), phases[p].waypoints.end());
    const std::vector<Vec2>& targets = plan.targets[p] =
        SampleAlongPath(SmoothPath(ResamplePolyline(polyline)), speed, phases[p].stop_at_end);
    const int n = static_cast<int>(targets.size());
    int first = 0;
    if (after_decision) {
      const int phase = static_cast<int>(p);
      if (phase < decision_phase) {
        first = n;
      } else if (phase == decision_phase && decision_point.has_value()) {
        double best = std::numeric_limits<double>::infinity();
        for (int k = 0; k < n; ++k) {
          const double d = Distance(targets[k], *decision_point);
          if (d < best) {
            best = d;
            first = k;
          }
        }
      }
    }
    for (int k = first; k + kKickSteps <= n; ++k) plan.kick_starts.push_back(moves + k);
    moves += n;
    if (n > 0) from = targets.back();
  }
  return plan;
}

Demonstration RunPlanner(const TaskSpec& task, uint64_t seed, const std::vector<int>* forced_routes,
                         const PlannerOptions& options) {
  Demonstration demo;
  demo.task = task.index;
  demo.seed = seed;
  const auto& definitions = Definitions();
  assert(task.index >= 0 && task.index < static_cast<int>(definitions.size()));
  if (task.index < 0 || task.index >= static_cast<int>(definitions.size())) return demo;
  const TaskDefinition& definition = definitions[task.index];

  std::mt19937_64 rng(PlannerStreamSeed(seed));
  const double speed = options.speed * (1.0 + UniformSymmetric(rng, options.speed_jitter));
  for (int d = 0; d < definition.decisions; ++d) {
    const int coin = FairCoin(rng);  // drawn even when forced, so the later draws match
    const bool forced = forced_routes != nullptr && d < static_cast<int>(forced_routes->size());
    demo.routes.push_back(forced ? ((*forced_routes)[d] != 0 ? 1 : 0) : coin);
  }
  RouteBuilder builder(options, &rng);
  definition.plan(task, demo.routes, builder);
  const int decision_phase = builder.decision_phase();
  const std::optional<Vec2> decision_point = builder.decision_point();
  const std::vector<Phase> phases = builder.Take();

  Episode episode(task, seed);
  const double innovation_scale = std::sqrt(1.0 - kNoiseCorrelation * kNoiseCorrelation);
  const double noise_innovation = options.action_noise * innovation_scale;
  Vec2 noise;
  const MovePlan moves =
      PlanMoves(phases, episode.position(), speed, options.kick_after_decision, decision_phase, decision_point);
  const std::vector<int>& kick_starts = moves.kick_starts;

  // The disturbances have their own stream so that they leave the plan's draws untouched.
  std::mt19937_64 perturbation_rng(PerturbationStreamSeed(seed));
  const bool smoothed_push = options.perturbation > 0.0;
  const bool kicked = options.kick > 0.0 && !kick_starts.empty();
  const bool perturbed = smoothed_push || kicked;
  const double perturbation_innovation = options.perturbation * innovation_scale;
  int kick_start = -1;
  Vec2 kick_step;
  if (kicked) {
    const auto pick = static_cast<size_t>(Uniform01(perturbation_rng) * kick_starts.size());
    kick_start = kick_starts[std::min(pick, kick_starts.size() - 1)];
    kick_step = (options.kick / kKickSteps) * Vec2{StandardNormal(perturbation_rng), StandardNormal(perturbation_rng)};
  }
  int moves_done = 0;
  Vec2 push;
  // Only moves are disturbed: a gripper ramp or the final hold has no tracking term to
  // correct a push, so one there would only teach drift.
  auto step = [&](Action action, bool move = false) {
    demo.states.push_back(episode.state());
    demo.actions.push_back(action);
    if (perturbed) {
      Vec2 total;
      if (move && smoothed_push) {
        push.x = kNoiseCorrelation * push.x + perturbation_innovation * StandardNormal(perturbation_rng);
        push.y = kNoiseCorrelation * push.y + perturbation_innovation * StandardNormal(perturbation_rng);
        total = push;
      } else {
        push = Vec2{};
      }
      if (move && kicked && moves_done >= kick_start && moves_done < kick_start + kKickSteps) {
        total = total + kick_step;
      }
      demo.perturbations.push_back({static_cast<float>(total.x), static_cast<float>(total.y), 0.0f});
    }
    if (move) ++moves_done;
    return episode.Step(ExecutedMove(demo, demo.actions.size() - 1)) == EpisodeStatus::kRunning;
  };

  Vec2 reference = episode.position();
  bool running = true;
  for (size_t p = 0; p < phases.size(); ++p) {
    const Phase& phase = phases[p];
    if (!running) break;
    if (phase.kind != PhaseKind::kMove) {
      const float delta = static_cast<float>(phase.kind == PhaseKind::kClose ? kGripperRampDelta : -kGripperRampDelta);
      for (int k = 0; k < kGripperRampSteps && running; ++k) running = step({0.0f, 0.0f, delta});
      continue;
    }
    for (const Vec2& target : moves.targets[p]) {
      noise.x = kNoiseCorrelation * noise.x + noise_innovation * StandardNormal(rng);
      noise.y = kNoiseCorrelation * noise.y + noise_innovation * StandardNormal(rng);
      Vec2 command = (target - reference) + kTrackingGain * (reference - episode.position()) + noise;
      const double norm = Norm(command);
      if (norm > kMaxStep) command = (kMaxStep / norm) * command;
      reference = target;
      running = step({static_cast<float>(command.x), static_cast<float>(command.y), 0.0f}, true);
      if (!running) break;
    }
  }
  // A plan that ends short of success holds still, so the outcome is the simulator's own.
  while (running) running = step({0.0f, 0.0f, 0.0f});
  demo.outcome = episode.status();
  return demo;
}

}  // namespace

const char* EpisodeStatusName(EpisodeStatus status) {
  switch (status) {
    case EpisodeStatus::kRunning: return "running";
    case EpisodeStatus::kSuccess: return "success";
    case EpisodeStatus::kCollision: return "collision";
    case EpisodeStatus::kOutOfBounds: return "out_of_bounds";
    case EpisodeStatus::kDropped: return "dropped";
    case EpisodeStatus::kTimeout: return "timeout";
    case EpisodeStatus::kInvalidAction: return "invalid_action";
  }
  return "unknown";
}

const std::vector<TaskSpec>& TaskSuite() {
  static const std::vector<TaskSpec> suite = [] {
    std::vector<TaskSpec> specs;
    for (const TaskDefinition& definition : Definitions()) specs.push_back(definition.spec);
    return specs;
  }();
  return suite;
}

Result<const TaskSpec*> FindTask(std::string_view name_or_label) {
  const auto& suite = TaskSuite();
  std::string_view number = name_or_label;
  if (!number.empty() && (number.front() == 'T' || number.front() == 't')) number.remove_prefix(1);
  if (!number.empty() && number.size() <= 3 &&
      std::all_of(number.begin(), number.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    const int label = std::stoi(std::string(number));
    if (label >= 1 && label <= static_cast<int>(suite.size())) return &suite[label - 1];
  }
  for (const TaskSpec& task : suite) {
    if (task.name == name_or_label) return &task;
  }
  std::string names;
  for (const TaskSpec& task : suite) {
    if (!names.empty()) names += ", ";
    names += task.name;
  }
  return Status(StatusCode::kNotFound, "no task '" + std::string(name_or_label) + "'; tasks are T1..T" +
                                           std::to_string(suite.size()) + " or by name: " + names);
}

double ObstacleClearance(const TaskSpec& task, Vec2 p) {
  double clearance = std::numeric_limits<double>::infinity();
  for (const Circle& pillar : task.pillars) {
    clearance = std::min(clearance, Distance(p, pillar.center) - pillar.radius);
  }
  for (const Box& wall : task.walls) clearance = std::min(clearance, BoxSignedDistance(wall, p));
  return clearance;
}

Episode::Episode(const TaskSpec& task, uint64_t seed) : task_(&task), object_(task.object) {
  std::mt19937_64 rng(seed);
  const double jitter_x = UniformSymmetric(rng, kStartJitter);
  const double jitter_y = UniformSymmetric(rng, kStartJitter);
  position_ = {task.start.x + jitter_x, task.start.y + jitter_y};
}

State Episode::state() const {
  return {static_cast<float>(position_.x), static_cast<float>(position_.y), static_cast<float>(gripper_),
          holding_ ? 1.0f : 0.0f};
}

EpisodeStatus Episode::Step(const Action& action) {
  if (status_ != EpisodeStatus::kRunning) return status_;
  ++steps_;
  if (!std::all_of(action.begin(), action.end(), [](float a) { return std::isfinite(a); })) {
    status_ = EpisodeStatus::kInvalidAction;
    return status_;
  }
  Vec2 delta{action[0], action[1]};
  const double length = Norm(delta);
  if (length > kMaxStep) delta = (kMaxStep / length) * delta;

  // Sweep the step so that contact anywhere along it counts, for the carried object too
  // (it keeps its offset from the effector).
  const Vec2 from = position_;
  const Vec2 object_from = object_;
  const int substeps = std::max(1, static_cast<int>(std::ceil(std::min(length, kMaxStep) / kSweepSpacing)));
  for (int i = 1; i <= substeps; ++i) {
    const Vec2 moved = (static_cast<double>(i) / substeps) * delta;
    const Vec2 p = from + moved;
    const bool object_hits = holding_ && ObstacleClearance(*task_, object_from + moved) < kContactRadius;
    if (OutOfBounds(p) || ObstacleClearance(*task_, p) < kContactRadius || object_hits) {
      position_ = p;
      if (holding_) object_ = object_from + moved;
      status_ = OutOfBounds(p) ? EpisodeStatus::kOutOfBounds : EpisodeStatus::kCollision;
      return status_;
    }
  }
  position_ = from + delta;
  if (holding_) object_ = object_from + delta;

  const double previous_gripper = gripper_;
  gripper_ = std::clamp(gripper_ + static_cast<double>(action[2]), 0.0, 1.0);
  if (task_->kind == TaskKind::kPickPlace) {
    if (!holding_ && previous_gripper <= 0.5 && gripper_ > 0.5 && Distance(position_, object_) <= kGraspRadius) {
      holding_ = true;
    } else if (holding_ && previous_gripper >= 0.5 && gripper_ < 0.5) {
      holding_ = false;
      status_ = Distance(object_, task_->goal) <= kPlaceRadius ? EpisodeStatus::kSuccess : EpisodeStatus::kDropped;
    }
  } else if (Distance(position_, task_->goal) <= kReachRadius) {
    status_ = EpisodeStatus::kSuccess;
  }
  if (status_ == EpisodeStatus::kRunning && steps_ >= task_->max_steps) {
    status_ = EpisodeStatus::kTimeout;
  }
  return status_;
}

Action ExecutedMove(const Demonstration& demo, size_t t) {
  const Action& a = demo.actions[t];
  if (demo.perturbations.empty()) return a;
  const Action& p = demo.perturbations[t];
  return {a[0] + p[0], a[1] + p[1], a[2] + p[2]};
}

Demonstration PlanDemonstration(const TaskSpec& task, uint64_t seed, const PlannerOptions& options) {
  return RunPlanner(task, seed, nullptr, options);
}

Demonstration PlanDemonstrationForRoutes(const TaskSpec& task, uint64_t seed, const std::vector<int>& routes,
                                         const PlannerOptions& options) {
  return RunPlanner(task, seed, &routes, options);
}

}  // namespace seam::sim
