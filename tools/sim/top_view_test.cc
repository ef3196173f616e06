#include "tools/sim/top_view.h"

#include <gtest/gtest.h>

#include <cmath>
#include <utility>

namespace seam::sim {
namespace {

constexpr int kSize = 64;

uint8_t At(const std::vector<uint8_t>& rgb, int row, int col, int channel) {
  return rgb[(static_cast<size_t>(row) * kSize + col) * 3 + channel];
}

// Pixel (row, col) containing the world point (x, y), per the contract's sampling grid.
std::pair<int, int> PixelOf(double x, double y) {
  const double pixel = 2.0 / kSize;
  return {static_cast<int>(std::floor((1.0 - y) / pixel)), static_cast<int>(std::floor((x + 1.0) / pixel))};
}

// Intensity-weighted centroid of one channel, in world units.
std::pair<double, double> Centroid(const std::vector<uint8_t>& rgb, int channel) {
  const double pixel = 2.0 / kSize;
  double sum = 0.0, sx = 0.0, sy = 0.0;
  for (int r = 0; r < kSize; ++r) {
    for (int c = 0; c < kSize; ++c) {
      const double v = At(rgb, r, c, channel);
      sum += v;
      sx += v * (-1.0 + (c + 0.5) * pixel);
      sy += v * (1.0 - (r + 0.5) * pixel);
    }
  }
  return {sx / sum, sy / sum};
}

std::vector<uint8_t> Render(const TaskSpec& task, const State& state) {
  Result<std::vector<uint8_t>> rgb = RenderTopView(task, state, kSize);
  EXPECT_TRUE(rgb.ok()) << rgb.status().ToString();
  return rgb.ok() ? std::move(rgb).value() : std::vector<uint8_t>(kSize * kSize * 3);
}

TEST(TopViewTest, EffectorPeaksAtItsPositionAndItsCentroidTracksSubPixelMotion) {
  const TaskSpec& task = TaskSuite()[0];
  const std::vector<uint8_t> a = Render(task, {0.1f, -0.5f, 0.0f, 0.0f});
  const auto [row, col] = PixelOf(0.1, -0.5);
  // The pixel centre is at most half a pixel diagonal away from the effector.
  EXPECT_GE(At(a, row, col, 0), 190);
  EXPECT_LE(At(a, PixelOf(0.4, -0.5).first, PixelOf(0.4, -0.5).second, 0), 1);
  const auto [x0, y0] = Centroid(a, 0);
  EXPECT_NEAR(x0, 0.1, 0.004);
  EXPECT_NEAR(y0, -0.5, 0.004);
  // A quarter of a pixel to the right moves the centroid by about that much: the camera
  // resolves position below its pixel pitch, which the prompt's bins cannot.
  const double quarter = 0.25 * 2.0 / kSize;
  const auto [x1, y1] = Centroid(Render(task, {static_cast<float>(0.1 + quarter), -0.5f, 0.0f, 0.0f}), 0);
  EXPECT_NEAR(x1 - x0, quarter, 0.25 * quarter);
  EXPECT_NEAR(y1, y0, 1e-3);
}

TEST(TopViewTest, ObstaclesAreBlueAndTheGoalGreen) {
  const TaskSpec& task = TaskSuite()[0];  // one pillar at (0, 0.12), goal at (0, 0.82)
  const std::vector<uint8_t> rgb = Render(task, {0.0f, -0.9f, 0.0f, 0.0f});
  const auto pillar = PixelOf(task.pillars[0].center.x, task.pillars[0].center.y);
  EXPECT_EQ(At(rgb, pillar.first, pillar.second, 2), 255);
  EXPECT_EQ(At(rgb, pillar.first, pillar.second, 1), 0);
  const auto goal = PixelOf(task.goal.x, task.goal.y);
  EXPECT_EQ(At(rgb, goal.first, goal.second, 1), 160);
  EXPECT_EQ(At(rgb, goal.first, goal.second, 2), 0);
  // Far from everything: black.
  const auto empty = PixelOf(-0.8, 0.5);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(At(rgb, empty.first, empty.second, ch), 0);
  // Walls too.
  const TaskSpec& gap = TaskSuite()[1];
  const Box& wall = gap.walls[1];
  const auto w = PixelOf(0.5 * (wall.min.x + wall.max.x), 0.5 * (wall.min.y + wall.max.y));
  EXPECT_EQ(At(Render(gap, {0.0f, -0.9f, 0.0f, 0.0f}), w.first, w.second, 2), 255);
}

TEST(TopViewTest, TheObjectRidesWithTheEffectorOnlyWhileHeld) {
  const TaskSpec* task = nullptr;
  for (const TaskSpec& t : TaskSuite()) {
    if (t.kind == TaskKind::kPickPlace) {
      task = &t;
      break;
    }
  }
  ASSERT_NE(task, nullptr);
  const State free_state{0.5f, 0.5f, 0.0f, 0.0f};
  const State held_state{0.5f, 0.5f, 1.0f, 1.0f};
  const auto object = PixelOf(task->object.x, task->object.y);
  const auto effector = PixelOf(0.5, 0.5);
  const std::vector<uint8_t> free_view = Render(*task, free_state);
  const std::vector<uint8_t> held_view = Render(*task, held_state);
  // The disc (radius about one pixel) covers most of the pixel holding its centre.
  EXPECT_GE(At(free_view, object.first, object.second, 1), 180);
  EXPECT_EQ(At(free_view, effector.first, effector.second, 1), 0);
  EXPECT_EQ(At(held_view, object.first, object.second, 1), 0);
  EXPECT_GE(At(held_view, effector.first, effector.second, 1), 180);
}

TEST(TopViewTest, TheGripperRingBrightensAsItCloses) {
  const TaskSpec& task = TaskSuite()[0];
  // A pixel on the ring: 2σ to the right of the effector, away from any obstacle.
  const auto ring = PixelOf(-0.5 + 2.0 * kEffectorSigma, -0.5);
  const std::vector<uint8_t> open = Render(task, {-0.5f, -0.5f, 0.0f, 0.0f});
  const std::vector<uint8_t> half = Render(task, {-0.5f, -0.5f, 0.5f, 0.0f});
  const std::vector<uint8_t> closed = Render(task, {-0.5f, -0.5f, 1.0f, 0.0f});
  EXPECT_EQ(At(open, ring.first, ring.second, 2), 0);
  EXPECT_GT(At(half, ring.first, ring.second, 2), 0);
  EXPECT_GT(At(closed, ring.first, ring.second, 2), At(half, ring.first, ring.second, 2));
}

TEST(TopViewTest, IsDeterministicAndRefusesBadSizes) {
  const TaskSpec& task = TaskSuite()[3];
  EXPECT_EQ(Render(task, {0.2f, 0.1f, 0.3f, 0.0f}), Render(task, {0.2f, 0.1f, 0.3f, 0.0f}));
  EXPECT_EQ(RenderTopView(task, {}, kMinTopViewSize - 1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RenderTopView(task, {}, kMaxTopViewSize + 1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(RenderTopView(task, {}, kMinTopViewSize).ok());
}

}  // namespace
}  // namespace seam::sim
