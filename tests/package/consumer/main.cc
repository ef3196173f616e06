// Builds against the installed headers and links the installed library; run with no
// server it must fail cleanly with UNAVAILABLE (or DEADLINE_EXCEEDED), not crash.
#include <cstdio>

#include "client/client_lib/policy_client.h"

int main() {
  seam::PolicyClientOptions options;
  options.targets = {"127.0.0.1:1"};
  options.default_deadline = std::chrono::milliseconds(300);
  auto client = seam::PolicyClient::Create(options);
  if (!client.ok()) return 2;
  auto metadata = (*client)->GetMetadata();
  std::printf("%s\n", metadata.status().ToString().c_str());
  return metadata.ok() ? 3 : 0;
}
