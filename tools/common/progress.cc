#include "tools/common/progress.h"

#include <unistd.h>

#include <cstdio>

namespace seam {

std::string FormatDuration(double seconds) {
  char text[32];
  if (seconds < 60) {
    std::snprintf(text, sizeof(text), "%.1fs", seconds);
  } else {
    const int whole = static_cast<int>(seconds + 0.5);
    std::snprintf(text, sizeof(text), "%dm%02ds", whole / 60, whole % 60);
  }
  return text;
}

ProgressLine::ProgressLine(std::string label, int total)
    : label_(std::move(label)),
      total_(total),
      start_(std::chrono::steady_clock::now()),
      interactive_(::isatty(STDERR_FILENO) != 0) {}

void ProgressLine::Update(int done, const std::string& note) {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double eta = done > 0 ? elapsed / done * (total_ - done) : 0.0;
  std::fprintf(stderr, "%s[%s] %d/%d  elapsed %s  eta %s  %s%s", interactive_ ? "\r\033[K" : "", label_.c_str(), done,
               total_, FormatDuration(elapsed).c_str(), done > 0 ? FormatDuration(eta).c_str() : "?", note.c_str(),
               interactive_ ? "" : "\n");
  std::fflush(stderr);
}

void ProgressLine::Finish() {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  std::fprintf(stderr, "%s[%s] done in %s\n", interactive_ ? "\r\033[K" : "", label_.c_str(),
               FormatDuration(elapsed).c_str());
}

}  // namespace seam
