// What machine a benchmark ran on, so every published figure names its hardware.
#pragma once

#include <string>

namespace seam {

struct MachineInfo {
  std::string cpu_model;  // /proc/cpuinfo "model name"
  int hardware_threads = 0;
  std::string ToString() const;
};

MachineInfo ReadMachineInfo();

}  // namespace seam
