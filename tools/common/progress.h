// ProgressLine: a single, rewritten status line on stderr with done/total and an ETA,
// for long-running tools (benchmarks, evaluations, load tests).
// Thread-safety: not synchronized; one owner thread.
#pragma once

#include <chrono>
#include <string>

namespace seam {

class ProgressLine {
 public:
  ProgressLine(std::string label, int total);
  // Reports `done` of `total` units finished, with an optional note ("seam 12.3 ms").
  void Update(int done, const std::string& note = "");
  // Ends the line with the elapsed time.
  void Finish();

 private:
  std::string label_;
  int total_;
  std::chrono::steady_clock::time_point start_;
  bool interactive_;
};

// "1m05s", "12.3s".
std::string FormatDuration(double seconds);

}  // namespace seam
