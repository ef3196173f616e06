#include "tools/sim/demo_file.h"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

namespace seam::sim {
namespace {

using nlohmann::json;

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Six significant digits keep a 2000-episode file near 10 MB; the simulator's resolution
// (kContactRadius = 0.015) is far coarser.
double Round6(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", value);
  return std::strtod(text, nullptr);
}

template <size_t N>
json RoundedRows(const std::vector<std::array<float, N>>& rows) {
  json out = json::array();
  for (const auto& row : rows) {
    json values = json::array();
    for (float v : row) values.push_back(Round6(v));
    out.push_back(std::move(values));
  }
  return out;
}

nlohmann::ordered_json PlannerToJson(const PlannerOptions& o) {
  nlohmann::ordered_json out = {{"speed", o.speed},
                                {"speed_jitter", o.speed_jitter},
                                {"clearance", o.clearance},
                                {"clearance_jitter", o.clearance_jitter},
                                {"action_noise", o.action_noise},
                                {"perturbation", o.perturbation}};
  // Written only when used, so a file without kicks is byte for byte what it was before
  // kicks existed (the committed bundle records its demos by SHA-256).
  if (o.kick > 0.0) {
    out["kick"] = o.kick;
    out["kick_after_decision"] = o.kick_after_decision;
  }
  return out;
}

nlohmann::ordered_json EpisodeToJson(const Demonstration& demo) {
  nlohmann::ordered_json out = {{"task", demo.task},
                                {"seed", demo.seed},
                                {"routes", demo.routes},
                                {"outcome", EpisodeStatusName(demo.outcome)},
                                {"states", RoundedRows(demo.states)},
                                {"actions", RoundedRows(demo.actions)}};
  if (!demo.perturbations.empty()) out["perturbations"] = RoundedRows(demo.perturbations);
  return out;
}

Status Malformed(const std::string& where, const std::string& what) {
  return Status(StatusCode::kDataLoss, where + ": " + what);
}

// Field readers: each names the field on a type or presence error.
Result<const json*> Field(const json& object, const std::string& where, const char* key) {
  if (!object.is_object()) return Malformed(where, "expected an object");
  const auto it = object.find(key);
  if (it == object.end()) return Malformed(where, std::string("missing field '") + key + "'");
  return &*it;
}

Result<double> NumberField(const json& object, const std::string& where, const char* key) {
  SEAM_ASSIGN_OR_RETURN(const json* value, Field(object, where, key));
  if (!value->is_number()) return Malformed(where + "." + key, "expected a number");
  return value->get<double>();
}

Result<int> IntField(const json& object, const std::string& where, const char* key) {
  SEAM_ASSIGN_OR_RETURN(const json* value, Field(object, where, key));
  if (!value->is_number_integer()) return Malformed(where + "." + key, "expected an integer");
  return value->get<int>();
}

Result<uint64_t> SeedField(const json& object, const std::string& where, const char* key) {
  SEAM_ASSIGN_OR_RETURN(const json* value, Field(object, where, key));
  if (!value->is_number_unsigned()) {
    return Malformed(where + "." + key, "expected an unsigned 64-bit integer");
  }
  return value->get<uint64_t>();
}

Result<std::string> StringField(const json& object, const std::string& where, const char* key) {
  SEAM_ASSIGN_OR_RETURN(const json* value, Field(object, where, key));
  if (!value->is_string()) return Malformed(where + "." + key, "expected a string");
  return value->get<std::string>();
}

template <size_t N>
Result<std::vector<std::array<float, N>>> RowsField(const json& object, const std::string& where, const char* key) {
  SEAM_ASSIGN_OR_RETURN(const json* value, Field(object, where, key));
  const std::string field = where + "." + key;
  if (!value->is_array()) return Malformed(field, "expected an array of rows");
  std::vector<std::array<float, N>> rows;
  rows.reserve(value->size());
  for (size_t t = 0; t < value->size(); ++t) {
    const json& row = (*value)[t];
    if (!row.is_array() || row.size() != N) {
      return Malformed(field + "[" + std::to_string(t) + "]", "expected " + std::to_string(N) + " numbers");
    }
    std::array<float, N> values{};
    for (size_t d = 0; d < N; ++d) {
      if (!row[d].is_number()) {
        return Malformed(field + "[" + std::to_string(t) + "]", "expected " + std::to_string(N) + " numbers");
      }
      values[d] = static_cast<float>(row[d].get<double>());
    }
    rows.push_back(values);
  }
  return rows;
}

Status CheckNames(const json& root, const char* key, const std::vector<std::string>& expected) {
  SEAM_ASSIGN_OR_RETURN(const json* names, Field(root, "file", key));
  if (!names->is_array() || names->size() != expected.size()) {
    return Malformed(key, "expected " + json(expected).dump());
  }
  for (size_t i = 0; i < expected.size(); ++i) {
    if (!(*names)[i].is_string() || (*names)[i].get<std::string>() != expected[i]) {
      return Malformed(key, "expected " + json(expected).dump());
    }
  }
  return Status::Ok();
}

Result<DemoTaskInfo> TaskFromJson(const json& value, const std::string& where) {
  DemoTaskInfo task;
  SEAM_ASSIGN_OR_RETURN(task.index, IntField(value, where, "index"));
  SEAM_ASSIGN_OR_RETURN(task.name, StringField(value, where, "name"));
  SEAM_ASSIGN_OR_RETURN(task.prompt, StringField(value, where, "prompt"));
  SEAM_ASSIGN_OR_RETURN(const std::string kind, StringField(value, where, "kind"));
  Result<TaskKind> parsed_kind = ParseTaskKind(kind);
  if (!parsed_kind.ok()) return Malformed(where + ".kind", parsed_kind.status().message());
  task.kind = *parsed_kind;
  SEAM_ASSIGN_OR_RETURN(task.max_steps, IntField(value, where, "max_steps"));
  SEAM_ASSIGN_OR_RETURN(task.num_routes, IntField(value, where, "num_routes"));
  return task;
}

Result<Demonstration> EpisodeFromJson(const json& value, const std::string& where) {
  Demonstration demo;
  SEAM_ASSIGN_OR_RETURN(demo.task, IntField(value, where, "task"));
  SEAM_ASSIGN_OR_RETURN(demo.seed, SeedField(value, where, "seed"));
  SEAM_ASSIGN_OR_RETURN(const json* routes, Field(value, where, "routes"));
  if (!routes->is_array()) return Malformed(where + ".routes", "expected an array of 0/1");
  for (const json& side : *routes) {
    if (!side.is_number_integer() || (side.get<int>() != 0 && side.get<int>() != 1)) {
      return Malformed(where + ".routes", "expected an array of 0/1");
    }
    demo.routes.push_back(side.get<int>());
  }
  SEAM_ASSIGN_OR_RETURN(const std::string outcome, StringField(value, where, "outcome"));
  Result<EpisodeStatus> parsed_outcome = ParseEpisodeStatus(outcome);
  if (!parsed_outcome.ok()) return Malformed(where + ".outcome", parsed_outcome.status().message());
  demo.outcome = *parsed_outcome;
  SEAM_ASSIGN_OR_RETURN(demo.states, RowsField<kStateDim>(value, where, "states"));
  SEAM_ASSIGN_OR_RETURN(demo.actions, RowsField<kActionDim>(value, where, "actions"));
  if (demo.states.size() != demo.actions.size()) {
    return Malformed(where, "states has " + std::to_string(demo.states.size()) + " rows but actions has " +
                                std::to_string(demo.actions.size()));
  }
  // Optional: only demonstrations planned with a disturbance carry it.
  if (value.contains("perturbations")) {
    SEAM_ASSIGN_OR_RETURN(demo.perturbations, RowsField<kActionDim>(value, where, "perturbations"));
    if (demo.perturbations.size() != demo.actions.size()) {
      return Malformed(where, "perturbations has " + std::to_string(demo.perturbations.size()) +
                                  " rows but actions has " + std::to_string(demo.actions.size()));
    }
  }
  return demo;
}

const std::vector<std::string> kStateNames = {"x", "y", "gripper", "holding"};
const std::vector<std::string> kActionNames = {"dx", "dy", "dgrip"};

}  // namespace

uint64_t DemoEpisodeSeed(uint64_t generator_seed, int task_index, int episode) {
  const uint64_t task_seed = SplitMix64(SplitMix64(generator_seed) + static_cast<uint64_t>(task_index));
  return SplitMix64(task_seed + static_cast<uint64_t>(episode));
}

DemoTaskInfo DescribeTask(const TaskSpec& task) {
  return {task.index, task.name, task.prompt, task.kind, task.max_steps, task.num_routes};
}

const char* TaskKindName(TaskKind kind) { return kind == TaskKind::kReach ? "reach" : "pick_place"; }

Result<TaskKind> ParseTaskKind(std::string_view name) {
  if (name == "reach") return TaskKind::kReach;
  if (name == "pick_place") return TaskKind::kPickPlace;
  return Status(StatusCode::kInvalidArgument,
                "unknown task kind '" + std::string(name) + "' (expected reach or pick_place)");
}

Result<EpisodeStatus> ParseEpisodeStatus(std::string_view name) {
  for (EpisodeStatus status :
       {EpisodeStatus::kRunning, EpisodeStatus::kSuccess, EpisodeStatus::kCollision, EpisodeStatus::kOutOfBounds,
        EpisodeStatus::kDropped, EpisodeStatus::kTimeout, EpisodeStatus::kInvalidAction}) {
    if (name == EpisodeStatusName(status)) return status;
  }
  return Status(StatusCode::kInvalidArgument, "unknown episode status '" + std::string(name) + "'");
}

DemoSet GenerateDemoSet(uint64_t generator_seed, int episodes_per_task, const std::vector<const TaskSpec*>& tasks,
                        const PlannerOptions& planner, const std::function<void(const TaskSpec&, int)>& progress) {
  DemoSet demos;
  demos.generator_seed = generator_seed;
  demos.episodes_per_task = episodes_per_task;
  demos.planner = planner;
  for (const TaskSpec* task : tasks) {
    demos.tasks.push_back(DescribeTask(*task));
    for (int episode = 0; episode < episodes_per_task; ++episode) {
      demos.episodes.push_back(
          PlanDemonstration(*task, DemoEpisodeSeed(generator_seed, task->index, episode), planner));
      if (progress) progress(*task, episode + 1);
    }
  }
  return demos;
}

std::string DemoSetToJson(const DemoSet& demos) {
  nlohmann::ordered_json tasks = nlohmann::ordered_json::array();
  for (const DemoTaskInfo& task : demos.tasks) {
    tasks.push_back({{"index", task.index},
                     {"name", task.name},
                     {"prompt", task.prompt},
                     {"kind", TaskKindName(task.kind)},
                     {"max_steps", task.max_steps},
                     {"num_routes", task.num_routes}});
  }
  const nlohmann::ordered_json header = {
      {"format", kDemoFormat},
      {"generator",
       {{"seed", demos.generator_seed},
        {"episodes_per_task", demos.episodes_per_task},
        {"planner", PlannerToJson(demos.planner)}}},
      {"state_names", kStateNames},
      {"action_names", kActionNames},
      {"dim_groups", {{"position", {0, 1}}, {"gripper", {2}}}},
  };
  // The header's fields, then the tasks and the episodes one per line: the episodes are
  // dumped one at a time instead of as one document, which would hold the whole file twice.
  std::ostringstream out;
  out << "{";
  for (auto it = header.begin(); it != header.end(); ++it) {
    out << json(it.key()).dump() << ": " << it.value().dump() << ",\n ";
  }
  out << "\"tasks\": [";
  for (size_t i = 0; i < tasks.size(); ++i) out << (i ? ",\n  " : "\n  ") << tasks[i].dump();
  out << "],\n \"episodes\": [";
  for (size_t i = 0; i < demos.episodes.size(); ++i) {
    out << (i ? ",\n  " : "\n  ") << EpisodeToJson(demos.episodes[i]).dump();
  }
  out << "]}\n";
  return out.str();
}

Result<DemoSet> DemoSetFromJson(std::string_view text) {
  const json root = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return Malformed("file", "not valid JSON");
  SEAM_ASSIGN_OR_RETURN(const std::string format, StringField(root, "file", "format"));
  if (format != kDemoFormat) {
    return Malformed("format", "is '" + format + "' but this reader understands '" + std::string(kDemoFormat) + "'");
  }
  SEAM_RETURN_IF_ERROR(CheckNames(root, "state_names", kStateNames));
  SEAM_RETURN_IF_ERROR(CheckNames(root, "action_names", kActionNames));

  DemoSet demos;
  SEAM_ASSIGN_OR_RETURN(const json* generator, Field(root, "file", "generator"));
  SEAM_ASSIGN_OR_RETURN(demos.generator_seed, SeedField(*generator, "generator", "seed"));
  SEAM_ASSIGN_OR_RETURN(demos.episodes_per_task, IntField(*generator, "generator", "episodes_per_task"));
  SEAM_ASSIGN_OR_RETURN(const json* planner, Field(*generator, "generator", "planner"));
  const std::string planner_where = "generator.planner";
  SEAM_ASSIGN_OR_RETURN(demos.planner.speed, NumberField(*planner, planner_where, "speed"));
  SEAM_ASSIGN_OR_RETURN(demos.planner.speed_jitter, NumberField(*planner, planner_where, "speed_jitter"));
  SEAM_ASSIGN_OR_RETURN(demos.planner.clearance, NumberField(*planner, planner_where, "clearance"));
  SEAM_ASSIGN_OR_RETURN(demos.planner.clearance_jitter, NumberField(*planner, planner_where, "clearance_jitter"));
  SEAM_ASSIGN_OR_RETURN(demos.planner.action_noise, NumberField(*planner, planner_where, "action_noise"));
  // Files written before the disturbance existed have none.
  if (planner->is_object() && planner->contains("perturbation")) {
    SEAM_ASSIGN_OR_RETURN(demos.planner.perturbation, NumberField(*planner, planner_where, "perturbation"));
  }
  if (planner->is_object() && planner->contains("kick")) {
    SEAM_ASSIGN_OR_RETURN(demos.planner.kick, NumberField(*planner, planner_where, "kick"));
  }
  if (planner->is_object() && planner->contains("kick_after_decision")) {
    const json& flag = (*planner)["kick_after_decision"];
    if (!flag.is_boolean()) return Malformed(planner_where + ".kick_after_decision", "expected true or false");
    demos.planner.kick_after_decision = flag.get<bool>();
  }

  SEAM_ASSIGN_OR_RETURN(const json* tasks, Field(root, "file", "tasks"));
  if (!tasks->is_array()) return Malformed("tasks", "expected an array");
  for (size_t i = 0; i < tasks->size(); ++i) {
    SEAM_ASSIGN_OR_RETURN(DemoTaskInfo task, TaskFromJson((*tasks)[i], "tasks[" + std::to_string(i) + "]"));
    demos.tasks.push_back(std::move(task));
  }
  SEAM_ASSIGN_OR_RETURN(const json* episodes, Field(root, "file", "episodes"));
  if (!episodes->is_array()) return Malformed("episodes", "expected an array");
  demos.episodes.reserve(episodes->size());
  for (size_t i = 0; i < episodes->size(); ++i) {
    const std::string where = "episodes[" + std::to_string(i) + "]";
    SEAM_ASSIGN_OR_RETURN(Demonstration demo, EpisodeFromJson((*episodes)[i], where));
    bool known_task = false;
    for (const DemoTaskInfo& task : demos.tasks) known_task = known_task || task.index == demo.task;
    if (!known_task) {
      return Malformed(where + ".task", std::to_string(demo.task) + " is not listed in 'tasks'");
    }
    demos.episodes.push_back(std::move(demo));
  }
  return demos;
}

Status WriteDemoFile(const DemoSet& demos, const std::string& path) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return FailedPreconditionError("cannot open '" + path + "' for writing");
  file << DemoSetToJson(demos);
  file.close();
  if (!file) return FailedPreconditionError("failed writing '" + path + "'");
  return Status::Ok();
}

Result<DemoSet> ReadDemoFile(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return NotFoundError("cannot open demonstration file '" + path + "'");
  std::ostringstream text;
  text << file.rdbuf();
  Result<DemoSet> demos = DemoSetFromJson(text.str());
  if (!demos.ok()) return demos.status().WithContext(path);
  return demos;
}

}  // namespace seam::sim
