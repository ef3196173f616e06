// What machine a benchmark ran on, and when, so every published figure names its hardware
// and date.
#pragma once

#include <string>

namespace seam {

struct MachineInfo {
  std::string cpu_model;  // /proc/cpuinfo "model name"
  int hardware_threads = 0;
  std::string ToString() const;
};

MachineInfo ReadMachineInfo();

// The current UTC time as ISO 8601 to the second ("2026-12-13T21:35:01Z"), the date every
// benchmark and evaluation JSON carries.
std::string UtcNowIso8601();

}  // namespace seam
