// `seam-bench load`: the command line of the load tester (load_generator.h) and its
// outputs (load_report.h).
//
// Contract
// - AddLoadCommand registers the subcommand and its flags on `app`, writing into `flags`;
//   RunLoadCommand runs it after parsing.
// - Flow: parse --concurrency, --mix, --version-mix, --mode and --protocol (bad values, or
//   --protocol openpi without --openpi-target: exit 2 with the reason); make a PolicyClient
//   for every --target (repeated or comma-separated: one round-robin channel); GetMetadata,
//   over gRPC whatever the protocol, for the model and version the requests name, or for
//   every version of --version-mix (failure, e.g. an unreachable server or a version it
//   does not serve: exit 1 naming the targets and the gRPC error); check the options
//   against the model, and that the mix's versions take the same requests (exit 2); then run every
//   level with a progress line on stderr (unless --quiet), print the Markdown table on
//   stdout and write --json / --csv (a file that cannot be written: exit 1, found before
//   the run).
// - The token: $SEAM_AUTH_TOKEN, when set, goes to gRPC as the bearer token and to openpi as
//   the Api-Key (never a flag's value, which `ps` would show).
// - Defaults: images at the model's image_size and its first example prompt
//   (ModelMetadata.example_prompts; DefaultPrompt), so a run with no flags but --target
//   sends what the model accepts.
// - Failed requests: after the table, stderr gets each level's status codes with the first
//   message of each ("INVALID_ARGUMENT (2100 requests): observation.prompt needs ...").
// - Exit codes: 0 done (even if some requests failed: they are counted by status code and
//   their first messages printed), 1 the server could not be reached, a level could not
//   run, an output not written, or not one request of the run succeeded, 2 bad usage.
// Thread-safety: one call per process, from main.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace seam::load {

struct LoadFlags {
  std::vector<std::string> targets;
  std::string concurrency = "1";
  double duration_s = 10.0;
  int64_t requests = 0;
  int warmup = 2;
  std::string json_path;
  std::string csv_path;
  double control_hz = 0.0;
  int execute_steps = 0;
  std::string mix = "seam=1";
  std::string mode = "tail";
  int deadline_ms = 30000;
  int retries = 0;
  uint64_t seed = 0;
  int image_size = 0;  // 0 = the model's image_size
  std::string prompt;  // "" = the model's first example prompt
  std::string protocol = "grpc";
  std::string openpi_target;
  int openpi_batch = 1;
  bool quiet = false;
  std::string model_name;
  int64_t model_version = 0;
  std::string version_mix;
};

CLI::App* AddLoadCommand(CLI::App& app, LoadFlags& flags);
int RunLoadCommand(const LoadFlags& flags);

}  // namespace seam::load
