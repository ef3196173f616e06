// RunCommand: runs a shell command line for end-to-end tests of the command-line tools and
// captures what it printed.
//
// Contract
// - `command` goes to /bin/sh via popen with "2>&1" appended, so `output` holds stdout and
//   stderr interleaved as the tool wrote them. Blocks until the command exits.
// - `exit_code` is the command's exit status, or −1 if it could not be started or was
//   killed by a signal.
// Thread-safety: safe to call concurrently (no shared state), though tests call it from one.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace seam::testing {

struct CommandRun {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

inline CommandRun RunCommand(const std::string& command) {
  CommandRun run;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return run;
  std::array<char, 4096> buffer;
  size_t n = 0;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) run.output.append(buffer.data(), n);
  const int status = pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

}  // namespace seam::testing
