// TopViewCamera: the bifurcation suite's one camera, a top-down RGB picture of the world,
// rendered from a task and a state alone (so the trainer can draw any demonstration step
// and the evaluator any live step, with the same pixels; Python reaches it through the C
// API).
//
// Contract
// - Output: uint8 RGB, HWC row-major, size×size×3 bytes. Pixel (row r, column c) samples
//   the world point x = −1 + (c + ½)·2/size, y = 1 − (r + ½)·2/size: the square [−1, 1]²,
//   +y up.
// - Channels, each an independent layer so that no object hides another:
//     R  the end-effector, a Gaussian blob (σ = kEffectorSigma world units, peak 255), so its
//        position is readable to a fraction of a pixel;
//     G  the goal disc (kPlaceRadius for pick-place, kReachRadius for reach tasks) at 160,
//        plus the object disc (kGraspRadius/2) at 255 where it is: at task.object until
//        grasped, then at the effector while state.holding is set;
//     B  the obstacles (pillars and walls) at 255; the gripper's closure g is drawn as a ring
//        of radius 2σ around the effector at g·255.
//   Shape edges are anti-aliased over one pixel (coverage from the signed distance), so the
//   picture moves smoothly with the state.
// - Deterministic: the same (task, state, size) gives the same bytes on every platform with
//   IEEE double arithmetic.
// - size must be in [8, 512]; the two-argument form returns INVALID_ARGUMENT otherwise.
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "tools/sim/bifurcation_sim.h"
#include "common/status.h"

namespace seam::sim {

inline constexpr double kEffectorSigma = 0.03;  // world units (about 1 pixel at 64 px)
inline constexpr int kMinTopViewSize = 8;
inline constexpr int kMaxTopViewSize = 512;

// Writes size·size·3 bytes to `rgb_hwc`. Precondition: size in range, rgb_hwc not null.
void RenderTopView(const TaskSpec& task, const State& state, int size, uint8_t* rgb_hwc);

Result<std::vector<uint8_t>> RenderTopView(const TaskSpec& task, const State& state, int size);

}  // namespace seam::sim
