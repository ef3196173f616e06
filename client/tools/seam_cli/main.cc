// seam-cli: talks to a running SEAM Server.
//   seam-cli metadata --target HOST:PORT               the model's metadata, as JSON
//   seam-cli health   --target HOST:PORT               exit 0 when SERVING, 1 otherwise
//   seam-cli infer    --target HOST:PORT --observation FILE.json [--method baseline|seam]
//                     [--seed N] [--tail FILE.json [--executed K]] ...
// Results go to stdout as JSON; errors to stderr as "seam-cli: CODE: message".
// Exit codes: 0 success, 1 not SERVING (health), 2 bad usage or input, 3 the RPC failed.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "client/client_lib/policy_client.h"
#include "client/tools/seam_cli/cli_json.h"

namespace seam {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitNotServing = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitRpcFailed = 3;

constexpr char kObservationHelp[] = R"(Observation file (JSON, robot units):
  {"prompt": "pick up the cube",
   "state": [0.1, -0.2, 0.3],
   "images": [
     {"camera": "base_0_rgb", "file": "img.png"},
     {"camera": "left_wrist_0_rgb", "width": 224, "height": 224, "rgb_base64": "..."}]}
  "file": a PNG or JPEG (relative to the observation file), sent as-is for the server to
  decode. "rgb_base64": width*height*3 raw RGB bytes, base64. Cameras left out are masked;
  `seam-cli metadata` lists the camera names and the state size.
Tail file: [[a0, a1, ...], ...] (rows of the previous chunk, robot units) or the JSON that
  `seam-cli infer` printed; --executed K drops its first K rows (the executed ones).)";

struct CommonFlags {
  std::vector<std::string> targets;
  int deadline_ms = 10000;
  int retries = 3;
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key, token_file;
};

struct InferFlags {
  std::string observation;
  std::string method = "default";
  std::optional<uint64_t> seed;
  std::string tail;
  int executed = 0;
  std::optional<double> lambda;
  std::optional<int> window;
  std::string dims;
  std::optional<int> steps;
  std::string request_id = "seam-cli";
};

void PrintJson(const nlohmann::json& value) {
  std::cout << value.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
}

int Fail(const Status& status, int exit_code) {
  std::fprintf(stderr, "seam-cli: %s\n", status.ToString().c_str());
  return exit_code;
}

// A file named by a flag; errors say which flag.
Result<std::string> ReadFlagFile(const std::string& path, const char* flag) {
  Result<std::string> bytes = ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status().WithContext(flag);
  return bytes;
}

// TLS and the bearer token, from files (and $SEAM_AUTH_TOKEN): never from a flag's value,
// so no secret shows in `ps`.
Status ApplyAccessFlags(const CommonFlags& flags, PolicyClientOptions& options) {
  options.tls = flags.tls || !flags.tls_ca.empty() || !flags.tls_cert.empty();
  if (!flags.tls_ca.empty()) {
    SEAM_ASSIGN_OR_RETURN(options.tls_root_certs, ReadFlagFile(flags.tls_ca, "--tls-ca"));
  }
  if (!flags.tls_cert.empty()) {
    SEAM_ASSIGN_OR_RETURN(options.tls_client_cert, ReadFlagFile(flags.tls_cert, "--tls-cert"));
  }
  if (!flags.tls_key.empty()) {
    SEAM_ASSIGN_OR_RETURN(options.tls_client_key, ReadFlagFile(flags.tls_key, "--tls-key"));
  }
  std::string token;
  if (!flags.token_file.empty()) {
    SEAM_ASSIGN_OR_RETURN(token, ReadFlagFile(flags.token_file, "--token-file"));
  } else if (const char* env = std::getenv("SEAM_AUTH_TOKEN")) {
    token = env;
  }
  const size_t first = token.find_first_not_of(" \t\r\n");
  options.auth_token = first == std::string::npos ? "" : token.substr(first, token.find_last_not_of(" \t\r\n") - first + 1);
  return Status::Ok();
}

Result<std::unique_ptr<PolicyClient>> MakeClient(const CommonFlags& flags) {
  PolicyClientOptions options;
  SEAM_RETURN_IF_ERROR(ApplyAccessFlags(flags, options));
  options.targets = flags.targets;
  options.default_deadline = std::chrono::milliseconds(flags.deadline_ms);
  options.retry.max_retries = flags.retries;
  return PolicyClient::Create(options);
}

int RunMetadata(const CommonFlags& flags) {
  Result<std::unique_ptr<PolicyClient>> client = MakeClient(flags);
  if (!client.ok()) return Fail(client.status(), kExitBadInput);
  Result<seam::v1::ModelMetadata> metadata = (*client)->GetMetadata();
  if (!metadata.ok()) return Fail(metadata.status(), kExitRpcFailed);
  Result<nlohmann::json> json = MetadataToJson(*metadata);
  if (!json.ok()) return Fail(json.status(), kExitRpcFailed);
  PrintJson(*json);
  return kExitOk;
}

int RunHealth(const CommonFlags& flags, const std::string& service) {
  PolicyClientOptions options;
  options.targets = flags.targets;
  options.default_deadline = std::chrono::milliseconds(flags.deadline_ms);
  options.health_service_name = service;
  if (Status access = ApplyAccessFlags(flags, options); !access.ok()) return Fail(access, kExitBadInput);
  Result<std::unique_ptr<PolicyClient>> client = PolicyClient::Create(options);
  if (!client.ok()) return Fail(client.status(), kExitBadInput);
  const std::vector<TargetHealth> targets = (*client)->CheckTargets();
  nlohmann::json out = nlohmann::json::array();
  bool all_serving = true;
  for (const TargetHealth& t : targets) {
    nlohmann::json entry = {{"target", t.target}, {"service", service}};
    if (t.rpc_status.ok()) {
      entry["status"] = std::string(HealthStateName(t.state));
    } else {
      entry["status"] = "UNREACHABLE";
      entry["error"] = t.rpc_status.ToString();
    }
    all_serving = all_serving && t.rpc_status.ok() && t.state == HealthState::kServing;
    out.push_back(std::move(entry));
  }
  PrintJson(targets.size() == 1 ? out.front() : out);
  return all_serving ? kExitOk : kExitNotServing;
}

Result<seam::v1::InferRequest> BuildInferRequest(const InferFlags& flags) {
  SEAM_ASSIGN_OR_RETURN(const nlohmann::json observation_json,
                        ReadJsonFile(flags.observation));
  const std::string base_dir = std::filesystem::path(flags.observation).parent_path().string();
  seam::v1::InferRequest request;
  SEAM_ASSIGN_OR_RETURN(*request.mutable_observation(),
                        ObservationFromJson(observation_json, base_dir));
  if (!flags.tail.empty()) {
    SEAM_ASSIGN_OR_RETURN(const nlohmann::json tail_json, ReadJsonFile(flags.tail));
    SEAM_ASSIGN_OR_RETURN(*request.mutable_previous_tail(),
                          TailFromJson(tail_json, flags.executed));
  }
  SEAM_ASSIGN_OR_RETURN(const seam::v1::GuidanceMethod method,
                        ParseGuidanceMethod(flags.method));
  seam::v1::GuidanceParams* guidance = request.mutable_guidance();
  guidance->set_method(method);
  if (flags.lambda) guidance->set_lambda(*flags.lambda);
  if (flags.window) guidance->set_window(*flags.window);
  guidance->set_dims(flags.dims);
  if (flags.seed) request.set_seed(*flags.seed);
  if (flags.steps) request.set_num_steps(*flags.steps);
  request.set_request_id(flags.request_id);
  return request;
}

int RunInfer(const CommonFlags& common, const InferFlags& flags) {
  Result<seam::v1::InferRequest> request = BuildInferRequest(flags);
  if (!request.ok()) return Fail(request.status(), kExitBadInput);
  Result<std::unique_ptr<PolicyClient>> client = MakeClient(common);
  if (!client.ok()) return Fail(client.status(), kExitBadInput);
  const auto start = std::chrono::steady_clock::now();
  Result<seam::v1::InferResponse> response = (*client)->Infer(*request);
  const int64_t round_trip_us = std::chrono::duration_cast<std::chrono::microseconds>(
                                    std::chrono::steady_clock::now() - start)
                                    .count();
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  Result<nlohmann::json> json = ResponseToJson(*response, round_trip_us);
  if (!json.ok()) return Fail(json.status(), kExitRpcFailed);
  PrintJson(*json);
  return kExitOk;
}

void AddCommonFlags(CLI::App* sub, CommonFlags* flags) {
  sub->add_option("--target", flags->targets,
                  "server address HOST:PORT (repeat for several replicas, round-robin)")
      ->required();
  sub->add_option("--deadline-ms", flags->deadline_ms, "deadline of each call, in ms")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  sub->add_option("--retries", flags->retries,
                  "retries on UNAVAILABLE (for infer only with --seed: an unseeded call may "
                  "have run)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("--tls", flags->tls, "connect with TLS, verified against the system's roots (or --tls-ca)");
  sub->add_option("--tls-ca", flags->tls_ca, "PEM CA bundle that signed the server's certificate (implies --tls)");
  sub->add_option("--tls-cert", flags->tls_cert, "PEM client certificate for mutual TLS (with --tls-key)");
  sub->add_option("--tls-key", flags->tls_key, "PEM private key of --tls-cert");
  sub->add_option("--token-file", flags->token_file,
                  "file holding the server's bearer token (default: $SEAM_AUTH_TOKEN, if set)");
}

int Main(int argc, char** argv) {
  CLI::App app{"seam-cli: query a SEAM Server (metadata, health, one Infer call)"};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 success, 1 not SERVING (health), 2 bad usage or input, "
             "3 the RPC failed.");

  CommonFlags metadata_flags;
  CLI::App* metadata = app.add_subcommand("metadata", "print the model's metadata as JSON");
  AddCommonFlags(metadata, &metadata_flags);

  CommonFlags health_flags;
  std::string health_service;
  CLI::App* health = app.add_subcommand(
      "health", "grpc.health.v1 status; exit 0 when every target is SERVING, 1 otherwise");
  AddCommonFlags(health, &health_flags);
  health->add_option("--service", health_service, "health service name (\"\" = the server)");

  CommonFlags infer_common;
  InferFlags infer_flags;
  CLI::App* infer = app.add_subcommand("infer", "one Infer call; prints the chunk as JSON");
  AddCommonFlags(infer, &infer_common);
  infer->add_option("--observation", infer_flags.observation, "observation JSON file")
      ->required()
      ->check(CLI::ExistingFile);
  infer->add_option("--method", infer_flags.method, "guidance: baseline, seam or default")
      ->capture_default_str()
      ->check(CLI::IsMember({"baseline", "seam", "default"}));
  infer->add_option("--seed", infer_flags.seed,
                    "noise seed (default: the server draws one, and a call lost with its "
                    "replica is not retried)");
  infer->add_option("--tail", infer_flags.tail, "previous chunk's tail, JSON file")
      ->check(CLI::ExistingFile);
  infer->add_option("--executed", infer_flags.executed,
                    "rows of the --tail file already executed (dropped)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  infer->add_option("--lambda", infer_flags.lambda, "SEAM strength in [0, 0.5]");
  infer->add_option("--window", infer_flags.window, "SEAM window M");
  infer->add_option("--dims", infer_flags.dims, "guided dims: all, a dim group, or 0,1,2");
  infer->add_option("--steps", infer_flags.steps, "Euler steps N");
  infer->add_option("--request-id", infer_flags.request_id, "echoed back and logged")
      ->capture_default_str();
  infer->footer(kObservationHelp);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitBadInput;
  }
  if (metadata->parsed()) return RunMetadata(metadata_flags);
  if (health->parsed()) return RunHealth(health_flags, health_service);
  if (infer->parsed()) return RunInfer(infer_common, infer_flags);
  return kExitBadInput;
}

}  // namespace
}  // namespace seam

int main(int argc, char** argv) { return seam::Main(argc, argv); }
