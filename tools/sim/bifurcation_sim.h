// The bifurcation suite: a small 2-D simulator whose tasks can each be solved by at least
// two routes, so that independently sampled action chunks disagree. The demonstration
// generator (scripted planner) and the closed-loop evaluator share this one implementation.
//
// Contract
// - World: the square [−1, 1]². A point end-effector at p = (x, y) with a gripper opening
//   g in [0, 1] (0 open, 1 closed). Obstacles are circles ("pillars") and axis-aligned
//   boxes ("walls"); touching one (the effector, or a carried object, within kContactRadius
//   of its boundary) is a collision. Leaving the square is out of bounds.
// - State (the observation the policy sees, kStateDim = 4 floats):
//     [x, y, g, holding]   holding is 1.0 while the object is grasped, else 0.0.
//   Task geometry is fixed per task (the prompt names it); only the start is jittered.
// - Action (kActionDim = 3 floats, per-step deltas): [dx, dy, dg]. The position step is
//   clipped to a norm of kMaxStep, g + dg is clipped to [0, 1]. Non-finite actions end
//   the episode with kInvalidAction.
// - Grasp: when g crosses above 0.5 within kGraspRadius of the object, the object is
//   held and moves with the effector. Release: when g crosses below 0.5 while holding, the
//   object is dropped where it is; inside the goal's kPlaceRadius that is success,
//   elsewhere kDropped. Reach tasks succeed when p comes within kReachRadius of the goal.
// - An episode ends at the first of: success, a failure, or task.max_steps steps
//   (kTimeout). Step() on a finished episode changes nothing and returns its status.
// - Determinism: Episode(task, seed) and PlanDemonstration(task, seed) depend only on
//   their arguments (std::mt19937_64 seeded explicitly; no global state).
// Thread-safety: TaskSuite() is immutable and safe to share; an Episode is a value type,
// one per thread.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace seam::sim {

inline constexpr int kStateDim = 4;   // x, y, g, holding
inline constexpr int kActionDim = 3;  // dx, dy, dg
inline constexpr double kMaxStep = 0.03;
inline constexpr double kContactRadius = 0.015;
inline constexpr double kGraspRadius = 0.06;
inline constexpr double kPlaceRadius = 0.08;
inline constexpr double kReachRadius = 0.05;
inline constexpr double kStartJitter = 0.03;  // per axis, uniform ±, drawn by Episode

using State = std::array<float, kStateDim>;
using Action = std::array<float, kActionDim>;

struct Vec2 {
  double x = 0.0;
  double y = 0.0;
};

struct Circle {
  Vec2 center;
  double radius = 0.0;
};

struct Box {
  Vec2 min;  // lower-left corner
  Vec2 max;  // upper-right corner
};

enum class TaskKind { kReach, kPickPlace };

enum class EpisodeStatus {
  kRunning,
  kSuccess,
  kCollision,
  kOutOfBounds,
  kDropped,  // released the object outside the goal
  kTimeout,
  kInvalidAction,  // a non-finite action
};

// "running", "success", "collision", "out_of_bounds", "dropped", "timeout",
// "invalid_action": the spellings used in evaluation JSON.
const char* EpisodeStatusName(EpisodeStatus status);

struct TaskSpec {
  int index = 0;       // 0-based position in TaskSuite(); reports call it T{index + 1}
  std::string name;    // e.g. "reach_pillar"; unique, [a-z0-9_]
  std::string prompt;  // the instruction sent to the policy
  TaskKind kind = TaskKind::kReach;
  Vec2 start;   // nominal start; episodes jitter it (see Episode)
  Vec2 object;  // pick-place only
  Vec2 goal;
  std::vector<Circle> pillars;
  std::vector<Box> walls;
  int max_steps = 0;   // step budget
  int num_routes = 2;  // distinct obstacle-free routes the planner chooses among
};

// The ten tasks, in the fixed order T1..T10.
const std::vector<TaskSpec>& TaskSuite();

// By name, or by "T3" / "3" (1-based). NOT_FOUND listing the names otherwise.
Result<const TaskSpec*> FindTask(std::string_view name_or_label);

class Episode {
 public:
  // The start is task.start plus a seeded jitter (at most 0.03 per axis), gripper open,
  // nothing held.
  Episode(const TaskSpec& task, uint64_t seed);

  const TaskSpec& task() const { return *task_; }
  State state() const;
  EpisodeStatus Step(const Action& action);
  EpisodeStatus status() const { return status_; }
  int steps() const { return steps_; }
  Vec2 position() const { return position_; }
  Vec2 object_position() const { return object_; }
  bool holding() const { return holding_; }

 private:
  const TaskSpec* task_;
  Vec2 position_;
  double gripper_ = 0.0;
  Vec2 object_;
  bool holding_ = false;
  int steps_ = 0;
  EpisodeStatus status_ = EpisodeStatus::kRunning;
};

struct PlannerOptions {
  double speed = 0.02;             // nominal distance per step
  double speed_jitter = 0.15;      // per-demo speed scale drawn from [1 − j, 1 + j]
  double clearance = 0.10;         // distance kept from obstacles' boundaries
  double clearance_jitter = 0.03;  // per-waypoint clearance noise, uniform ±
  double action_noise = 0.002;     // std of the (smoothed) per-step action noise
  // DART-style disturbance (Laskey et al., 2017): a smoothed per-step push with this
  // stationary std is added to the executed move but not to the recorded action, so the
  // demonstration visits states off its nominal path and records the tracking controller's
  // correction from each of them. 0 (the default) records exactly what was executed.
  double perturbation = 0.0;
  // A single kick per episode (0 = none): a displacement drawn with this std per axis is
  // pushed in, spread evenly over kKickSteps consecutive moves of one phase (the first
  // drawn uniformly from the plan's moves that allow it), and recorded like the
  // disturbance above. Unlike the smoothed push, nothing else disturbs the episode, so
  // every chunk that starts after the kick (or ends before it) is the planner's
  // undisturbed answer to its first state: from just after the kick, the recovery back
  // onto the path.
  double kick = 0.0;
  // Kick only at or after the plan's first decision (the waypoint from which the first
  // obstacle is passed). Before it, a state's offset from the axis says nothing of the side
  // the plan will take, so a kick there teaches that an offset does not tell the side.
  bool kick_after_decision = false;
};

// Moves over which one PlannerOptions::kick is spread.
inline constexpr int kKickSteps = 4;

struct Demonstration {
  int task = 0;  // TaskSpec::index
  uint64_t seed = 0;
  std::vector<int> routes;      // the side chosen at each decision, 0 or 1
  std::vector<State> states;    // states[t] is observed before actions[t]
  std::vector<Action> actions;  // the planner's commands (the labels a policy learns)
  // Empty when options.perturbation and options.kick are 0; else one per action, and the
  // executed move t was actions[t] + perturbations[t] (dg always 0), so the two replay to
  // the states.
  std::vector<Action> perturbations;
  EpisodeStatus outcome = EpisodeStatus::kRunning;  // replayed through Episode
};

// The move that was executed at step t: actions[t], plus perturbations[t] where the demo was
// disturbed. Replaying these through Episode(task, seed) reproduces the states. t < size.
Action ExecutedMove(const Demonstration& demo, size_t t);

// A scripted, noisy demonstration: goes straight toward the first obstacle (so the route
// stays ambiguous from the state for a while), picks a side with probability 1/2 at each
// decision, and is replayed through Episode so that its outcome is the simulator's. With
// options.perturbation > 0 or options.kick > 0 the executed moves are disturbed (see
// PlannerOptions); the disturbances have their own random stream, so the plan (sides,
// speed, clearances, recorded noise) of a seed is the same with and without them. The
// episode's start jitter uses the same seed as Episode(task, seed). `task` must be one of
// TaskSuite() (its index selects the plan); another index gives an empty demonstration.
Demonstration PlanDemonstration(const TaskSpec& task, uint64_t seed, const PlannerOptions& options = {});

// The same planner with the sides forced (routes[i] for decision i, nonzero meaning 1;
// decisions past routes.size() are drawn as usual) instead of drawn; speed, clearances and
// noise are drawn exactly as PlanDemonstration draws them for this seed, so the two sides
// of one seed differ only after the swerve. For tests, reference paths and plots.
// Decision i is the i-th obstacle on the way: 0 passes it on the left of the direction of
// travel (counter-clockwise around it), 1 on the right.
Demonstration PlanDemonstrationForRoutes(const TaskSpec& task, uint64_t seed, const std::vector<int>& routes,
                                         const PlannerOptions& options = {});

// Signed distance from p to the nearest obstacle boundary of the task (negative inside
// one); a step collides where this falls below kContactRadius.
double ObstacleClearance(const TaskSpec& task, Vec2 p);

}  // namespace seam::sim
