// seam-cli: talks to a running SEAM Server.
//   seam-cli metadata --target HOST:PORT               the model's metadata, as JSON
//   seam-cli health   --target HOST:PORT               exit 0 when SERVING, 1 otherwise
//   seam-cli infer    --target HOST:PORT [--observation FILE.json] [--prompt TEXT]
//                     [--method baseline|seam] [--seed N] [--tail FILE.json [--executed K]] ...
//                     (without --observation: a synthetic one built from the model's metadata)
//   (metadata and infer take --model-name, --model-version or --version-label)
//   seam-cli models list|load|unload|label|reload --target HOST:PORT ...
//                     the server's model repository, over seam.v1.ModelControl
// Results go to stdout as JSON; errors to stderr as "seam-cli: CODE: message".
// Exit codes: 0 success, 1 not SERVING (health), 2 bad usage or input, 3 the RPC failed
// (for `models load --wait-s`, also: the version FAILED or was not READY in time).
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <thread>

#include <CLI/CLI.hpp>
#include <grpcpp/client_context.h>
#include <nlohmann/json.hpp>

#include "client/client_lib/default_observation.h"
#include "client/client_lib/model_selector.h"
#include "client/client_lib/policy_client.h"
#include "client/seam_cli/cli_json.h"
#include "proto/grpc_status.h"
#include "seam/v1/model_control.grpc.pb.h"

namespace seam {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitNotServing = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitRpcFailed = 3;

constexpr char kObservationHelp[] = R"(Without --observation, infer sends a synthetic observation built from the model's
  metadata: a fixed-pattern RGB image per camera at the model's image_size, a zero state of
  its state_dim, and its first example prompt (ModelMetadata.example_prompts; "do the
  task" when it lists none). It checks the server end to end; the actions mean nothing.
  --prompt replaces the prompt of either observation.
Observation file (JSON, robot units):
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

// `seam-cli models ...`: one set for all five, since only one of them runs.
struct ModelsFlags {
  CommonFlags common;
  std::string model_name;  // list: the --model filter; the others: NAME
  std::string label;
  int64_t version = 0;
  double wait_s = 0.0;
};

struct InferFlags {
  ModelSelector model;
  std::string observation;  // "" = a synthetic observation from the model's metadata
  std::optional<std::string> prompt;
  std::string method = "default";
  std::optional<uint64_t> seed;
  std::string tail;
  int executed = 0;
  std::optional<double> lambda;
  std::optional<int> window;
  std::string dims;
  std::optional<int> window_start;  // SEAM's schedules; unset = the server's defaults
  std::string profile;
  std::optional<double> taper;
  std::string schedule;
  std::optional<int> late_steps;
  std::optional<double> gate;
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
  options.auth_token =
      first == std::string::npos ? "" : token.substr(first, token.find_last_not_of(" \t\r\n") - first + 1);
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

int RunMetadata(const CommonFlags& flags, const ModelSelector& model) {
  if (Status valid = ValidateModelSelector(model); !valid.ok()) return Fail(valid, kExitBadInput);
  Result<std::unique_ptr<PolicyClient>> client = MakeClient(flags);
  if (!client.ok()) return Fail(client.status(), kExitBadInput);
  Result<seam::v1::ModelMetadata> metadata = (*client)->GetMetadataFor(model);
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

// The observation: the --observation file, or without one a synthetic observation from the
// model's metadata (fetched for the model the request names).
Result<seam::v1::Observation> InferObservation(const InferFlags& flags, PolicyClient& client) {
  seam::v1::Observation observation;
  if (flags.observation.empty()) {
    Result<seam::v1::ModelMetadata> metadata = client.GetMetadataFor(flags.model);
    if (!metadata.ok()) return metadata.status().WithContext("GetMetadata for the synthetic observation");
    SEAM_ASSIGN_OR_RETURN(observation, SyntheticObservation(*metadata));
  } else {
    SEAM_ASSIGN_OR_RETURN(const nlohmann::json observation_json, ReadJsonFile(flags.observation));
    const std::string base_dir = std::filesystem::path(flags.observation).parent_path().string();
    SEAM_ASSIGN_OR_RETURN(observation, ObservationFromJson(observation_json, base_dir));
  }
  if (flags.prompt) observation.set_prompt(*flags.prompt);
  return observation;
}

Result<seam::v1::InferRequest> BuildInferRequest(const InferFlags& flags, seam::v1::Observation observation) {
  SEAM_RETURN_IF_ERROR(ValidateModelSelector(flags.model));
  seam::v1::InferRequest request;
  *request.mutable_observation() = std::move(observation);
  if (!flags.tail.empty()) {
    SEAM_ASSIGN_OR_RETURN(const nlohmann::json tail_json, ReadJsonFile(flags.tail));
    SEAM_ASSIGN_OR_RETURN(*request.mutable_previous_tail(), TailFromJson(tail_json, flags.executed));
  }
  SEAM_ASSIGN_OR_RETURN(const seam::v1::GuidanceMethod method, ParseGuidanceMethod(flags.method));
  seam::v1::GuidanceParams* guidance = request.mutable_guidance();
  guidance->set_method(method);
  if (flags.lambda) guidance->set_lambda(*flags.lambda);
  if (flags.window) guidance->set_window(*flags.window);
  guidance->set_dims(flags.dims);
  if (flags.window_start) guidance->set_window_start(*flags.window_start);
  guidance->set_row_profile(flags.profile);
  if (flags.taper) guidance->set_taper(*flags.taper);
  guidance->set_schedule(flags.schedule);
  if (flags.late_steps) guidance->set_late_steps(*flags.late_steps);
  if (flags.gate) guidance->set_gate(*flags.gate);
  if (flags.seed) request.set_seed(*flags.seed);
  if (flags.steps) request.set_num_steps(*flags.steps);
  request.set_request_id(flags.request_id);
  ApplyModelSelector(flags.model, &request);
  return request;
}

int RunInfer(const CommonFlags& common, const InferFlags& flags) {
  if (Status valid = ValidateModelSelector(flags.model); !valid.ok()) return Fail(valid, kExitBadInput);
  Result<std::unique_ptr<PolicyClient>> client = MakeClient(common);
  if (!client.ok()) return Fail(client.status(), kExitBadInput);
  Result<seam::v1::Observation> observation = InferObservation(flags, **client);
  if (!observation.ok()) {
    // A file that cannot be read or parsed is the user's input; metadata that cannot be had
    // is the RPC's failure.
    return Fail(observation.status(), flags.observation.empty() ? kExitRpcFailed : kExitBadInput);
  }
  Result<seam::v1::InferRequest> request = BuildInferRequest(flags, std::move(observation).value());
  if (!request.ok()) return Fail(request.status(), kExitBadInput);
  const auto start = std::chrono::steady_clock::now();
  Result<seam::v1::InferResponse> response = (*client)->Infer(*request);
  const int64_t round_trip_us =
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - start).count();
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  Result<nlohmann::json> json = ResponseToJson(*response, round_trip_us);
  if (!json.ok()) return Fail(json.status(), kExitRpcFailed);
  PrintJson(*json);
  return kExitOk;
}

// A ModelControl stub on one server, with the same TLS and token as PolicyService calls.
struct ControlConnection {
  std::unique_ptr<PolicyClient> client;  // owns the channel (and its TLS setup)
  std::unique_ptr<seam::v1::ModelControl::Stub> stub;
  std::string authorization;  // the metadata value, "" = none
  std::chrono::milliseconds deadline{10000};
};

Result<ControlConnection> ConnectControl(const CommonFlags& flags) {
  // Control changes one server's state: round-robin would spread a load and its check
  // over replicas that do not share it.
  if (flags.targets.size() != 1) {
    return InvalidArgumentError("--target: `seam-cli models` talks to one server, got " +
                                std::to_string(flags.targets.size()) + " targets (run it once per replica)");
  }
  PolicyClientOptions options;
  SEAM_RETURN_IF_ERROR(ApplyAccessFlags(flags, options));
  options.targets = flags.targets;
  options.default_deadline = std::chrono::milliseconds(flags.deadline_ms);
  // A server with no ready version reports NOT_SERVING, which is when an operator most
  // needs to load one: client-side health checking would withhold the calls.
  options.health_checking = false;
  ControlConnection connection;
  SEAM_ASSIGN_OR_RETURN(connection.client, PolicyClient::Create(options));
  connection.stub = seam::v1::ModelControl::NewStub(connection.client->channel());
  if (!options.auth_token.empty()) connection.authorization = "Bearer " + options.auth_token;
  connection.deadline = options.default_deadline;
  return connection;
}

// One ModelControl call, not retried: a load or unload that timed out may have run, and
// the operator decides (ListModels shows what happened).
template <typename Response, typename Request, typename Method>
Result<Response> CallControl(const ControlConnection& connection, Method method, const Request& request) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + connection.deadline);
  if (!connection.authorization.empty()) context.AddMetadata("authorization", connection.authorization);
  Response response;
  const grpc::Status status = (connection.stub.get()->*method)(&context, request, &response);
  if (status.ok()) return response;
  const Status error = FromGrpcStatus(status);
  if (error.code() == StatusCode::kUnimplemented) {
    return Status(error.code(), error.message() + " (seam-server serves ModelControl only with --model-control)");
  }
  return error;
}

Result<seam::v1::ListModelsResponse> ListModels(const ControlConnection& connection, const std::string& model_name) {
  seam::v1::ListModelsRequest request;
  request.set_model_name(model_name);
  return CallControl<seam::v1::ListModelsResponse>(connection, &seam::v1::ModelControl::Stub::ListModels, request);
}

int RunModelsList(const ModelsFlags& flags) {
  Result<ControlConnection> connection = ConnectControl(flags.common);
  if (!connection.ok()) return Fail(connection.status(), kExitBadInput);
  Result<seam::v1::ListModelsResponse> response = ListModels(*connection, flags.model_name);
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  PrintJson(ListModelsToJson(*response));
  return kExitOk;
}

std::string SecondsText(double seconds) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", seconds);
  return text;
}

// Polls ListModels until `status`'s version is READY (exit 0) or FAILED, or `wait_s` passes
// (exit 3); prints the last status seen either way.
int WaitForReady(const ControlConnection& connection, seam::v1::ModelVersionStatus status, double wait_s) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                            std::chrono::duration<double>(wait_s));
  while (status.state() != seam::v1::MODEL_VERSION_STATE_READY &&
         status.state() != seam::v1::MODEL_VERSION_STATE_FAILED) {
    if (std::chrono::steady_clock::now() >= until) {
      PrintJson(ModelVersionStatusToJson(status));
      return Fail(DeadlineExceededError(status.model_name() + " v" + std::to_string(status.version()) + " is still " +
                                        std::string(ModelVersionStateName(status.state())) + " after --wait-s " +
                                        SecondsText(wait_s)),
                  kExitRpcFailed);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    Result<seam::v1::ListModelsResponse> listed = ListModels(connection, status.model_name());
    if (!listed.ok()) return Fail(listed.status(), kExitRpcFailed);
    bool found = false;
    for (const seam::v1::ModelVersionStatus& s : listed->models()) {
      if (s.model_name() == status.model_name() && s.version() == status.version()) {
        status = s;
        found = true;
      }
    }
    if (!found) {
      return Fail(NotFoundError(status.model_name() + " v" + std::to_string(status.version()) +
                                " left ListModels while loading (unloaded meanwhile?)"),
                  kExitRpcFailed);
    }
  }
  PrintJson(ModelVersionStatusToJson(status));
  if (status.state() == seam::v1::MODEL_VERSION_STATE_FAILED) {
    return Fail(FailedPreconditionError(status.model_name() + " v" + std::to_string(status.version()) +
                                        " failed to load: " + status.message()),
                kExitRpcFailed);
  }
  return kExitOk;
}

int RunModelsLoad(const ModelsFlags& flags) {
  Result<ControlConnection> connection = ConnectControl(flags.common);
  if (!connection.ok()) return Fail(connection.status(), kExitBadInput);
  seam::v1::LoadModelRequest request;
  request.set_model_name(flags.model_name);
  request.set_version(flags.version);
  Result<seam::v1::LoadModelResponse> response =
      CallControl<seam::v1::LoadModelResponse>(*connection, &seam::v1::ModelControl::Stub::LoadModel, request);
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  if (flags.wait_s > 0) return WaitForReady(*connection, response->status(), flags.wait_s);
  PrintJson(ModelVersionStatusToJson(response->status()));
  return kExitOk;
}

int RunModelsUnload(const ModelsFlags& flags) {
  Result<ControlConnection> connection = ConnectControl(flags.common);
  if (!connection.ok()) return Fail(connection.status(), kExitBadInput);
  seam::v1::UnloadModelRequest request;
  request.set_model_name(flags.model_name);
  request.set_version(flags.version);
  Result<seam::v1::UnloadModelResponse> response =
      CallControl<seam::v1::UnloadModelResponse>(*connection, &seam::v1::ModelControl::Stub::UnloadModel, request);
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  PrintJson(ModelVersionStatusToJson(response->status()));
  return kExitOk;
}

int RunModelsLabel(const ModelsFlags& flags) {
  Result<ControlConnection> connection = ConnectControl(flags.common);
  if (!connection.ok()) return Fail(connection.status(), kExitBadInput);
  seam::v1::SetVersionLabelRequest request;
  request.set_model_name(flags.model_name);
  request.set_label(flags.label);
  request.set_version(flags.version);
  Result<seam::v1::SetVersionLabelResponse> response = CallControl<seam::v1::SetVersionLabelResponse>(
      *connection, &seam::v1::ModelControl::Stub::SetVersionLabel, request);
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  // The reply is empty: say what was set, so a script's log reads on its own.
  PrintJson(nlohmann::json{{"model_name", flags.model_name},
                           {"label", flags.label},
                           {"version", flags.version},
                           {"removed", flags.version == 0}});
  return kExitOk;
}

int RunModelsReload(const ModelsFlags& flags) {
  Result<ControlConnection> connection = ConnectControl(flags.common);
  if (!connection.ok()) return Fail(connection.status(), kExitBadInput);
  Result<seam::v1::ReloadRepositoryResponse> response = CallControl<seam::v1::ReloadRepositoryResponse>(
      *connection, &seam::v1::ModelControl::Stub::ReloadRepository, seam::v1::ReloadRepositoryRequest());
  if (!response.ok()) return Fail(response.status(), kExitRpcFailed);
  PrintJson(ReloadRepositoryToJson(*response));
  return kExitOk;
}

// --model-name, --model-version, --version-label: which model answers (docs/model-repository.md).
void AddModelSelectorFlags(CLI::App* sub, ModelSelector* model) {
  sub->add_option("--model-name", model->model_name, "model to ask (default: the server's default model)");
  CLI::Option* version =
      sub->add_option("--model-version", model->model_version, "version of it (default 0: its newest ready one)")
          ->check(CLI::NonNegativeNumber);
  sub->add_option("--version-label", model->version_label, "an operator's label (stable, canary) instead of a version")
      ->excludes(version);
}

// TLS and the token, as files (ApplyAccessFlags).
void AddAccessFlags(CLI::App* sub, CommonFlags* flags) {
  sub->add_flag("--tls", flags->tls, "connect with TLS, verified against the system's roots (or --tls-ca)");
  sub->add_option("--tls-ca", flags->tls_ca, "PEM CA bundle that signed the server's certificate (implies --tls)");
  sub->add_option("--tls-cert", flags->tls_cert, "PEM client certificate for mutual TLS (with --tls-key)");
  sub->add_option("--tls-key", flags->tls_key, "PEM private key of --tls-cert");
  sub->add_option("--token-file", flags->token_file,
                  "file holding the server's bearer token (default: $SEAM_AUTH_TOKEN, if set)");
}

// `models` commands: one server, no retries (CallControl says why).
void AddConnectionFlags(CLI::App* sub, CommonFlags* flags) {
  sub->add_option("--target", flags->targets, "server address HOST:PORT (one server)")->required();
  sub->add_option("--deadline-ms", flags->deadline_ms, "deadline of each call, in ms")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  AddAccessFlags(sub, flags);
}

constexpr char kModelsHelp[] = R"(ModelControl (docs/model-repository.md): seam-server serves it only with
--model-control, behind the same TLS and token as inference. Every command talks to one
--target and prints JSON; a refused call prints "seam-cli: CODE: message" and exits 3.
  list [--model NAME]            every model and version: state, labels, message,
                                 estimated_bytes, path; and the memory budget
  load NAME [--version N]        asynchronous: answers once LOADING (0 = the highest on
                                 disk); --wait-s S polls until READY (exit 0) or FAILED
  unload NAME --version N        in-flight requests finish; the last ready version of a
                                 model is refused (FAILED_PRECONDITION)
  label NAME LABEL --version N   points LABEL at version N; --version 0 removes it
  reload                         rescans the repository and the labels file now)";

void AddCommonFlags(CLI::App* sub, CommonFlags* flags) {
  sub->add_option("--target", flags->targets, "server address HOST:PORT (repeat for several replicas, round-robin)")
      ->required();
  sub->add_option("--deadline-ms", flags->deadline_ms, "deadline of each call, in ms")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  sub->add_option("--retries", flags->retries,
                  "retries on UNAVAILABLE (for infer only with --seed: an unseeded call may "
                  "have run)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  AddAccessFlags(sub, flags);
}

int Main(int argc, char** argv) {
  CLI::App app{"seam-cli: query a SEAM Server (metadata, health, one Infer call) and control its models"};
  app.require_subcommand(1);
  app.footer(
      "Exit codes: 0 success, 1 not SERVING (health), 2 bad usage or input, "
      "3 the RPC failed.");

  CommonFlags metadata_flags;
  ModelSelector metadata_model;
  CLI::App* metadata = app.add_subcommand("metadata", "print the model's metadata as JSON");
  AddCommonFlags(metadata, &metadata_flags);
  AddModelSelectorFlags(metadata, &metadata_model);

  CommonFlags health_flags;
  std::string health_service;
  CLI::App* health =
      app.add_subcommand("health", "grpc.health.v1 status; exit 0 when every target is SERVING, 1 otherwise");
  AddCommonFlags(health, &health_flags);
  health->add_option("--service", health_service, "health service name (\"\" = the server)");

  CommonFlags infer_common;
  InferFlags infer_flags;
  CLI::App* infer = app.add_subcommand("infer", "one Infer call; prints the chunk as JSON");
  AddCommonFlags(infer, &infer_common);
  infer
      ->add_option("--observation", infer_flags.observation,
                   "observation JSON file (default: a synthetic one from the model's metadata)")
      ->check(CLI::ExistingFile);
  infer->add_option("--prompt", infer_flags.prompt, "task prompt, replacing the observation's");
  infer
      ->add_option("--method", infer_flags.method,
                   "guidance: baseline, seam, seam-paper (SEAM at the paper's setting) or default")
      ->capture_default_str()
      ->check(CLI::IsMember(CliGuidanceMethodNames()));
  infer->add_option("--seed", infer_flags.seed,
                    "noise seed (default: the server draws one, and a call lost with its "
                    "replica is not retried)");
  infer->add_option("--tail", infer_flags.tail, "previous chunk's tail, JSON file")->check(CLI::ExistingFile);
  infer->add_option("--executed", infer_flags.executed, "rows of the --tail file already executed (dropped)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  infer->add_option("--lambda", infer_flags.lambda, "SEAM strength in [0, 0.5]");
  infer->add_option("--window", infer_flags.window, "SEAM window M");
  infer->add_option("--dims", infer_flags.dims, "guided dims: all, a dim group, or 0,1,2");
  infer->add_option("--seam-window-start", infer_flags.window_start, "first SEAM-guided row (0-based)");
  infer->add_option("--seam-profile", infer_flags.profile, "SEAM row profile: flat, linear, cosine or exp");
  infer->add_option("--seam-taper", infer_flags.taper, "SEAM row profile length in rows");
  infer->add_option("--seam-schedule", infer_flags.schedule, "SEAM time schedule: linear, quadratic or late");
  infer->add_option("--seam-late-steps", infer_flags.late_steps, "final Euler steps the late schedule guides");
  infer->add_option("--seam-gate", infer_flags.gate, "SEAM disagreement gate, normalized action units (0 = off)");
  infer->add_option("--steps", infer_flags.steps, "Euler steps N");
  infer->add_option("--request-id", infer_flags.request_id, "echoed back and logged")->capture_default_str();
  AddModelSelectorFlags(infer, &infer_flags.model);
  infer->footer(kObservationHelp);

  ModelsFlags models_flags;
  CLI::App* models = app.add_subcommand("models", "the server's model repository (seam.v1.ModelControl)");
  models->require_subcommand(1);
  models->footer(kModelsHelp);
  CLI::App* models_list = models->add_subcommand("list", "every model and version, its state, and the budget");
  AddConnectionFlags(models_list, &models_flags.common);
  models_list->add_option("--model", models_flags.model_name, "only this model");
  CLI::App* models_load = models->add_subcommand("load", "load a version (asynchronous: answers once LOADING)");
  AddConnectionFlags(models_load, &models_flags.common);
  models_load->add_option("NAME", models_flags.model_name, "model name")->required();
  models_load->add_option("--version", models_flags.version, "version; 0 = the repository's highest")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  models_load
      ->add_option("--wait-s", models_flags.wait_s,
                   "wait up to this many seconds for READY (exit 0) or FAILED (exit 3); 0 = do not wait")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  CLI::App* models_unload = models->add_subcommand("unload", "unload a version (in-flight requests finish)");
  AddConnectionFlags(models_unload, &models_flags.common);
  models_unload->add_option("NAME", models_flags.model_name, "model name")->required();
  models_unload->add_option("--version", models_flags.version, "version")->required()->check(CLI::PositiveNumber);
  CLI::App* models_label = models->add_subcommand("label", "point a label at a version (--version 0 removes it)");
  AddConnectionFlags(models_label, &models_flags.common);
  models_label->add_option("NAME", models_flags.model_name, "model name")->required();
  models_label->add_option("LABEL", models_flags.label, "label, e.g. stable or canary")->required();
  models_label->add_option("--version", models_flags.version, "version the label points at; 0 removes the label")
      ->required()
      ->check(CLI::NonNegativeNumber);
  CLI::App* models_reload = models->add_subcommand("reload", "rescan the repository and the labels file now");
  AddConnectionFlags(models_reload, &models_flags.common);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitBadInput;
  }
  if (metadata->parsed()) return RunMetadata(metadata_flags, metadata_model);
  if (health->parsed()) return RunHealth(health_flags, health_service);
  if (infer->parsed()) return RunInfer(infer_common, infer_flags);
  if (models_list->parsed()) return RunModelsList(models_flags);
  if (models_load->parsed()) return RunModelsLoad(models_flags);
  if (models_unload->parsed()) return RunModelsUnload(models_flags);
  if (models_label->parsed()) return RunModelsLabel(models_flags);
  if (models_reload->parsed()) return RunModelsReload(models_flags);
  return kExitBadInput;
}

}  // namespace
}  // namespace seam

int main(int argc, char** argv) { return seam::Main(argc, argv); }
