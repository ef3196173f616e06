#include "tools/common/machine_info.h"

#include <ctime>
#include <fstream>
#include <thread>

namespace seam {

std::string MachineInfo::ToString() const {
  return cpu_model + " (" + std::to_string(hardware_threads) + " hardware threads)";
}

MachineInfo ReadMachineInfo() {
  MachineInfo info;
  info.hardware_threads = static_cast<int>(std::thread::hardware_concurrency());
  std::ifstream cpuinfo("/proc/cpuinfo");
  std::string line;
  while (std::getline(cpuinfo, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) info.cpu_model = line.substr(colon + 2);
      break;
    }
  }
  if (info.cpu_model.empty()) info.cpu_model = "unknown CPU";
  return info;
}

std::string UtcNowIso8601() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

}  // namespace seam
