// A small SVG drawing of one task's geometry and demonstration paths, for the README and
// for checking a task by eye.
//
// Contract
// - The square [−1, 1]² maps to `size_px` × `size_px` pixels, y up. Pillars and walls are
//   grey, the goal a green disc of the success radius, the object an orange square, the
//   nominal start a black dot; each path is a polyline of the effector's positions (every other step),
//   coloured by its route (the routes' bits read as a binary number).
// - RenderSuiteSvg lays several tasks out in a grid, `columns` wide, each drawn with the
//   demonstrations whose `task` is its index.
// - Returns the whole document as text.
// Thread-safety: a pure function.
#pragma once

#include <string>
#include <vector>

#include "tools/sim/bifurcation_sim.h"

namespace seam::sim {

std::string RenderTaskSvg(const TaskSpec& task, const std::vector<Demonstration>& demos, int size_px = 400);
std::string RenderSuiteSvg(const std::vector<const TaskSpec*>& tasks, const std::vector<Demonstration>& demos,
                           int columns = 5, int size_px = 240);

}  // namespace seam::sim
