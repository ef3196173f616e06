#include "tools/sim/top_view.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace seam::sim {
namespace {

double CircleDistance(double x, double y, const Circle& c) {
  return std::hypot(x - c.center.x, y - c.center.y) - c.radius;
}

double BoxDistance(double x, double y, const Box& b) {
  // Exact signed distance: positive outside, negative inside.
  const double cx = 0.5 * (b.min.x + b.max.x);
  const double cy = 0.5 * (b.min.y + b.max.y);
  const double qx = std::abs(x - cx) - 0.5 * (b.max.x - b.min.x);
  const double qy = std::abs(y - cy) - 0.5 * (b.max.y - b.min.y);
  const double outside = std::hypot(std::max(qx, 0.0), std::max(qy, 0.0));
  return outside + std::min(std::max(qx, qy), 0.0);
}

// Fraction of a pixel of width `pixel` covered by a shape at signed distance d.
double Coverage(double d, double pixel) { return std::clamp(0.5 - d / pixel, 0.0, 1.0); }

uint8_t ToByte(double v) { return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0, 1.0) * 255.0)); }

}  // namespace

void RenderTopView(const TaskSpec& task, const State& state, int size, uint8_t* rgb_hwc) {
  const double pixel = 2.0 / size;
  const double ex = state[0];
  const double ey = state[1];
  const double closure = std::clamp(static_cast<double>(state[2]), 0.0, 1.0);
  const bool holding = state[3] > 0.5f;
  const bool pick_place = task.kind == TaskKind::kPickPlace;
  const double goal_radius = pick_place ? kPlaceRadius : kReachRadius;
  const Circle goal{task.goal, goal_radius};
  const Circle object{holding ? Vec2{ex, ey} : task.object, 0.5 * kGraspRadius};
  const double ring_radius = 2.0 * kEffectorSigma;
  const double inv_two_var = 1.0 / (2.0 * kEffectorSigma * kEffectorSigma);

  for (int r = 0; r < size; ++r) {
    const double y = 1.0 - (r + 0.5) * pixel;
    for (int c = 0; c < size; ++c) {
      const double x = -1.0 + (c + 0.5) * pixel;
      const double d2 = (x - ex) * (x - ex) + (y - ey) * (y - ey);
      const double red = std::exp(-d2 * inv_two_var);

      double green = (160.0 / 255.0) * Coverage(CircleDistance(x, y, goal), pixel);
      if (pick_place) green = std::max(green, Coverage(CircleDistance(x, y, object), pixel));

      double blue = 0.0;
      for (const Circle& p : task.pillars) blue = std::max(blue, Coverage(CircleDistance(x, y, p), pixel));
      for (const Box& w : task.walls) blue = std::max(blue, Coverage(BoxDistance(x, y, w), pixel));
      // A one-pixel ring whose brightness is the gripper's closure.
      const double ring = Coverage(std::abs(std::sqrt(d2) - ring_radius) - 0.5 * pixel, pixel);
      blue = std::max(blue, closure * ring);

      uint8_t* px = rgb_hwc + (static_cast<size_t>(r) * size + c) * 3;
      px[0] = ToByte(red);
      px[1] = ToByte(green);
      px[2] = ToByte(blue);
    }
  }
}

Result<std::vector<uint8_t>> RenderTopView(const TaskSpec& task, const State& state, int size) {
  if (size < kMinTopViewSize || size > kMaxTopViewSize) {
    return InvalidArgumentError("top view size " + std::to_string(size) + " is outside [" +
                                std::to_string(kMinTopViewSize) + ", " + std::to_string(kMaxTopViewSize) + "]");
  }
  std::vector<uint8_t> rgb(static_cast<size_t>(size) * size * 3);
  RenderTopView(task, state, size, rgb.data());
  return rgb;
}

}  // namespace seam::sim
