#include "tools/sim/demo_svg.h"

#include <algorithm>
#include <cstdio>
#include <string>

namespace seam::sim {
namespace {

// Colour-blind-safe palette (Okabe–Ito), one per route.
constexpr const char* kRouteColors[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7"};

class SvgCanvas {
 public:
  explicit SvgCanvas(int size_px) : scale_(size_px / 2.0) {}

  double X(double x) const { return (x + 1.0) * scale_; }
  double Y(double y) const { return (1.0 - y) * scale_; }
  double Length(double length) const { return length * scale_; }

 private:
  double scale_;
};

template <typename... Numbers>
std::string Format(const char* pattern, Numbers... numbers) {
  char text[256];
  std::snprintf(text, sizeof(text), pattern, static_cast<double>(numbers)...);
  return text;
}

// One task's drawing at (x0, y0) of the enclosing document, `size_px` square.
void AppendTask(std::string& svg, const TaskSpec& task, const std::vector<Demonstration>& demos, int size_px, int x0,
                int y0) {
  const SvgCanvas canvas(size_px);
  svg += "<g transform=\"translate(" + std::to_string(x0) + "," + std::to_string(y0) + ")\">\n";
  svg += "<rect x=\"0\" y=\"0\" width=\"" + std::to_string(size_px) + "\" height=\"" + std::to_string(size_px) +
         "\" fill=\"white\" stroke=\"black\"/>\n";
  for (const Box& wall : task.walls) {
    svg += Format("<rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" height=\"%.2f\" fill=\"#999\"/>\n", canvas.X(wall.min.x),
                  canvas.Y(wall.max.y), canvas.Length(wall.max.x - wall.min.x), canvas.Length(wall.max.y - wall.min.y));
  }
  for (const Circle& pillar : task.pillars) {
    svg += Format("<circle cx=\"%.2f\" cy=\"%.2f\" r=\"%.2f\" fill=\"#999\"/>\n", canvas.X(pillar.center.x),
                  canvas.Y(pillar.center.y), canvas.Length(pillar.radius));
  }
  const double goal_radius = task.kind == TaskKind::kReach ? kReachRadius : kPlaceRadius;
  svg += Format("<circle cx=\"%.2f\" cy=\"%.2f\" r=\"%.2f\" fill=\"#7c7\" opacity=\"0.6\"/>\n", canvas.X(task.goal.x),
                canvas.Y(task.goal.y), canvas.Length(goal_radius));
  if (task.kind == TaskKind::kPickPlace) {
    const double half = canvas.Length(0.03);
    svg += Format("<rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" height=\"%.2f\" fill=\"#E69F00\"/>\n",
                  canvas.X(task.object.x) - half, canvas.Y(task.object.y) - half, 2 * half, 2 * half);
  }
  for (const Demonstration& demo : demos) {
    int route = 0;
    for (size_t i = 0; i < demo.routes.size(); ++i) route |= demo.routes[i] << i;
    svg += "<polyline fill=\"none\" stroke-width=\"1\" opacity=\"0.7\" stroke=\"";
    svg += kRouteColors[route % 4];
    svg += "\" points=\"";
    // Every other step is plenty at a step of ~0.02 and keeps a 10-task figure small.
    for (size_t t = 0; t < demo.states.size(); t += 2) {
      svg += Format("%.1f,%.1f ", canvas.X(demo.states[t][0]), canvas.Y(demo.states[t][1]));
    }
    if (!demo.states.empty()) {
      svg += Format("%.1f,%.1f", canvas.X(demo.states.back()[0]), canvas.Y(demo.states.back()[1]));
    }
    svg += "\"/>\n";
  }
  svg += Format("<circle cx=\"%.2f\" cy=\"%.2f\" r=\"3\" fill=\"black\"/>\n", canvas.X(task.start.x),
                canvas.Y(task.start.y));
  svg += "<text x=\"6\" y=\"16\" font-family=\"sans-serif\" font-size=\"12\">T" + std::to_string(task.index + 1) + " " +
         task.name + "</text>\n</g>\n";
}

std::string Header(int width, int height) {
  const std::string w = std::to_string(width);
  const std::string h = std::to_string(height);
  return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + w + "\" height=\"" + h + "\" viewBox=\"0 0 " + w + " " +
         h + "\">\n";
}

}  // namespace

std::string RenderTaskSvg(const TaskSpec& task, const std::vector<Demonstration>& demos, int size_px) {
  std::string svg = Header(size_px, size_px);
  AppendTask(svg, task, demos, size_px, 0, 0);
  return svg + "</svg>\n";
}

std::string RenderSuiteSvg(const std::vector<const TaskSpec*>& tasks, const std::vector<Demonstration>& demos,
                           int columns, int size_px) {
  columns = std::max(1, columns);
  const int count = static_cast<int>(tasks.size());
  const int rows = std::max(1, (count + columns - 1) / columns);
  std::string svg = Header(std::min(count, columns) * size_px, rows * size_px);
  for (int i = 0; i < count; ++i) {
    std::vector<Demonstration> own;
    for (const Demonstration& demo : demos) {
      if (demo.task == tasks[i]->index) own.push_back(demo);
    }
    AppendTask(svg, *tasks[i], own, size_px, (i % columns) * size_px, (i / columns) * size_px);
  }
  return svg + "</svg>\n";
}

}  // namespace seam::sim
