#include "server/runtime/bundle_manifest.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

namespace seam {
namespace {

using nlohmann::json;

// Reads typed fields out of one JSON object and remembers the first error, so the
// parser reads as a list of fields instead of a ladder of early returns.
class FieldReader {
 public:
  FieldReader(const json& object, std::string path) : object_(object), path_(std::move(path)) {}

  const Status& status() const { return status_; }

  int Int(const char* key, int min, int max) {
    const json* v = Find(key);
    if (!v) return 0;
    if (!v->is_number_integer() || v->get<int64_t>() < min || v->get<int64_t>() > max) {
      Fail(key, "must be an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "], got " + v->dump());
      return 0;
    }
    return v->get<int>();
  }

  int64_t Int64(const char* key) {
    const json* v = Find(key);
    if (!v) return 0;
    if (!v->is_number_integer()) {
      Fail(key, "must be an integer, got " + v->dump());
      return 0;
    }
    return v->get<int64_t>();
  }

  std::string String(const char* key, const std::set<std::string>& allowed = {}) {
    const json* v = Find(key);
    if (!v) return {};
    if (!v->is_string() || v->get<std::string>().empty()) {
      Fail(key, "must be a non-empty string, got " + v->dump());
      return {};
    }
    std::string s = v->get<std::string>();
    if (!allowed.empty() && allowed.count(s) == 0) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      Fail(key, "must be one of {" + list + "}, got \"" + s + "\"");
      return {};
    }
    return s;
  }

  std::vector<std::string> Strings(const char* key) {
    std::vector<std::string> out;
    const json* v = Find(key);
    if (!v) return out;
    if (!v->is_array() || v->empty()) {
      Fail(key, "must be a non-empty array of strings");
      return out;
    }
    for (const auto& e : *v) {
      if (!e.is_string() || e.get<std::string>().empty()) {
        Fail(key, "must contain only non-empty strings, got " + e.dump());
        return {};
      }
      out.push_back(e.get<std::string>());
    }
    return out;
  }

  std::vector<float> Floats(const char* key, size_t expected_size) {
    std::vector<float> out;
    const json* v = Find(key);
    if (!v) return out;
    if (!v->is_array() || v->size() != expected_size) {
      Fail(key, "must be an array of " + std::to_string(expected_size) + " numbers");
      return out;
    }
    for (const auto& e : *v) {
      if (!e.is_number()) {
        Fail(key, "must contain only numbers, got " + e.dump());
        return {};
      }
      out.push_back(e.get<float>());
    }
    return out;
  }

  // A nested object; `optional` allows JSON null, reported as nullptr.
  const json* Object(const char* key, bool optional = false) {
    const json* v = Find(key);
    if (!v) return nullptr;
    if (optional && v->is_null()) return nullptr;
    if (!v->is_object()) {
      Fail(key, "must be an object");
      return nullptr;
    }
    return v;
  }

  std::string FieldPath(const char* key) const { return path_.empty() ? key : path_ + "." + key; }

  // Takes over a nested reader's error as this reader's first error.
  void Adopt(const Status& nested) {
    if (status_.ok() && !nested.ok()) status_ = nested;
  }

  void Fail(const char* key, const std::string& what) {
    if (status_.ok()) {
      status_ = InvalidArgumentError("manifest field '" + FieldPath(key) + "' " + what);
    }
  }

 private:
  const json* Find(const char* key) {
    auto it = object_.find(key);
    if (it == object_.end()) {
      Fail(key, "is missing");
      return nullptr;
    }
    return &*it;
  }

  const json& object_;
  std::string path_;
  Status status_;
};

constexpr int kMaxDim = 1 << 16;
constexpr float kLeRobotDefaultEps = 1e-8f;

ModuleFile ReadModuleFile(FieldReader& parent, const json& object, const char* key) {
  FieldReader reader(object, parent.FieldPath(key));
  ModuleFile file;
  file.path = reader.String("path");
  file.sha256 = reader.String("sha256");
  if (reader.status().ok() && file.sha256.size() != 64) {
    reader.Fail("sha256", "must be 64 hex digits");
  }
  parent.Adopt(reader.status());
  return file;
}

QuantileStats ReadStats(FieldReader& parent, const json& object, const char* key, size_t dims) {
  FieldReader reader(object, parent.FieldPath(key));
  QuantileStats stats;
  stats.q01 = reader.Floats("q01", dims);
  stats.q99 = reader.Floats("q99", dims);
  for (size_t i = 0; reader.status().ok() && i < stats.q01.size(); ++i) {
    if (!(stats.q99[i] >= stats.q01[i])) {
      reader.Fail("q99", "must be >= q01 in every dim (dim " + std::to_string(i) + ")");
    }
  }
  parent.Adopt(reader.status());
  return stats;
}

// LeRobot's QUANTILES: q01/q99 as for "quantile", plus its optional `eps` (default 1e-8, as
// LeRobot's normalizer steps), the denominator where q99 == q01.
QuantileStats ReadLeRobotStats(FieldReader& parent, const json& object, const char* key, size_t dims) {
  QuantileStats stats = ReadStats(parent, object, key, dims);
  FieldReader reader(object, parent.FieldPath(key));
  float eps = kLeRobotDefaultEps;
  if (auto it = object.find("eps"); it != object.end()) {
    const float value = it->is_number() ? static_cast<float>(it->get<double>()) : 0.0f;
    if (!std::isfinite(value) || !(value > 0.0f)) {
      reader.Fail("eps", "must be a number > 0 that is finite in float32, got " + it->dump());
    } else {
      eps = value;
    }
  }
  stats.lerobot_eps = eps;
  parent.Adopt(reader.status());
  return stats;
}

// mean/std stats as the equivalent quantile bounds: with q01 = mean − std − 1e-6 and
// q99 = mean + std, the quantile map (x − q01)/(q99 − q01 + 1e-6)·2 − 1 is exactly
// (x − mean)/(std + 1e-6), openpi's z-score, and its inverse is openpi's unnormalize; in
// float32 the two agree up to the bounds' rounding, ulp(|mean| + std) relative to std + 1e-6
// (so a dim with std far below its mean's ulp loses the 1e-6). One normalizer serves both.
QuantileStats ReadMeanStdStats(FieldReader& parent, const json& object, const char* key, size_t dims) {
  FieldReader reader(object, parent.FieldPath(key));
  const std::vector<float> mean = reader.Floats("mean", dims);
  const std::vector<float> stddev = reader.Floats("std", dims);
  QuantileStats stats;
  for (size_t i = 0; reader.status().ok() && i < mean.size(); ++i) {
    if (!(stddev[i] >= 0.0f)) {
      reader.Fail("std", "must be >= 0 in every dim (dim " + std::to_string(i) + ")");
      break;
    }
    const double eps = static_cast<double>(QuantileStats::kEpsilon);
    stats.q01.push_back(static_cast<float>(static_cast<double>(mean[i]) - stddev[i] - eps));
    stats.q99.push_back(static_cast<float>(static_cast<double>(mean[i]) + stddev[i]));
  }
  parent.Adopt(reader.status());
  return stats;
}

Status CheckActionDims(const BundleManifest& m) {
  if (m.real_action_dim > m.action_dim) {
    return InvalidArgumentError("manifest field 'real_action_dim' (" + std::to_string(m.real_action_dim) +
                                ") exceeds 'action_dim' (" + std::to_string(m.action_dim) + ")");
  }
  if (m.default_execute_steps > m.horizon) {
    return InvalidArgumentError("manifest field 'default_execute_steps' exceeds 'horizon'");
  }
  return Status::Ok();
}

Status CheckDimGroups(const BundleManifest& m) {
  for (const auto& [group, dims] : m.dim_groups) {
    for (int d : dims) {
      if (d < 0 || d >= m.real_action_dim) {
        return InvalidArgumentError("manifest field 'dim_groups." + group + "' lists dim " + std::to_string(d) +
                                    ", outside the real action dims [0, " + std::to_string(m.real_action_dim) + ")");
      }
    }
  }
  return Status::Ok();
}

// Every example prompt has something besides whitespace in it (the JSON parser has already
// refused invalid UTF-8), and under the byte tokenizer fits max_tokens whatever the state
// (a sentencepiece vocabulary would need the tokenizer loaded, which this reader does not do).
Status CheckExamplePrompts(const BundleManifest& m) {
  for (size_t i = 0; i < m.example_prompts.size(); ++i) {
    const std::string& prompt = m.example_prompts[i];
    const std::string field = "manifest field 'example_prompts[" + std::to_string(i) + "]'";
    if (prompt.find_first_not_of(" \t\n\r\f\v") == std::string::npos) {
      return InvalidArgumentError(field + " must not be blank");
    }
    if (m.tokenizer_type == "byte") {
      const int bound = ByteTokenizerPromptBound(m, prompt.size());
      if (bound > m.max_tokens) {
        return InvalidArgumentError(field + " \"" + prompt + "\" can take " + std::to_string(bound) +
                                    " tokens with the state, more than max_tokens " + std::to_string(m.max_tokens));
      }
    }
  }
  return Status::Ok();
}

}  // namespace

Result<BundleManifest> ParseBundleManifest(const std::string& json_text) {
  json root;
  try {
    root = json::parse(json_text);
  } catch (const json::exception& e) {
    return InvalidArgumentError(std::string("manifest.json is not valid JSON: ") + e.what());
  }
  if (!root.is_object()) return InvalidArgumentError("manifest.json must hold a JSON object");

  // The version decides how everything else is read, so it is checked on its own first.
  auto version = root.find("format_version");
  if (version == root.end()) return InvalidArgumentError("manifest field 'format_version' is missing");
  if (!version->is_number_integer() || version->get<int64_t>() != kSupportedManifestVersion) {
    return InvalidArgumentError("manifest field 'format_version' is " + version->dump() +
                                "; this server reads version " + std::to_string(kSupportedManifestVersion));
  }

  BundleManifest m;
  FieldReader r(root, "");
  m.format_version = kSupportedManifestVersion;
  m.name = r.String("name");
  m.config = r.String("config");
  m.seed = r.Int64("seed");
  m.dtype = r.String("dtype", {"float32", "bfloat16"});
  if (const json* counts = r.Object("param_count")) {
    FieldReader c(*counts, "param_count");
    m.prefix_params = c.Int64("prefix");
    m.expert_params = c.Int64("expert");
    if (!c.status().ok()) return c.status();
  }
  m.horizon = r.Int("horizon", 1, 4096);
  m.action_dim = r.Int("action_dim", 1, kMaxDim);
  m.real_action_dim = r.Int("real_action_dim", 1, kMaxDim);
  m.default_num_steps = r.Int("default_num_steps", 1, 1000);
  m.default_execute_steps = r.Int("default_execute_steps", 1, 4096);
  if (const json* groups = r.Object("dim_groups")) {
    for (const auto& [group, dims] : groups->items()) {
      if (!dims.is_array()) {
        return InvalidArgumentError("manifest field 'dim_groups." + group + "' must be an array");
      }
      std::vector<int>& out = m.dim_groups[group];
      for (const auto& d : dims) {
        if (!d.is_number_integer()) {
          return InvalidArgumentError("manifest field 'dim_groups." + group + "' must hold integers, got " + d.dump());
        }
        out.push_back(d.get<int>());
      }
    }
  }
  m.cameras = r.Strings("cameras");
  m.image_size = r.Int("image_size", 1, kMaxDim);
  m.max_tokens = r.Int("max_tokens", 1, kMaxDim);
  m.state_dim = r.Int("state_dim", 0, kMaxDim);
  m.state_input = r.String("state_input", {"discrete_in_prompt", "state_tokens", "none"});
  // Optional: the openpi client layout this robot's code sends (server/openpi/). Absent in
  // the toy bundles, whose openpi clients use the generic observation/<camera> keys.
  if (auto profile = root.find("robot_profile"); profile != root.end() && !profile->is_null()) {
    m.robot_profile = r.String("robot_profile", {"libero", "droid", "aloha"});
  }
  // Optional, and an empty list reads as none: exporters of models without task labels.
  if (auto prompts = root.find("example_prompts");
      prompts != root.end() && !prompts->is_null() && !(prompts->is_array() && prompts->empty())) {
    m.example_prompts = r.Strings("example_prompts");
  }
  m.num_layers = r.Int("num_layers", 1, 1024);
  m.num_kv_heads = r.Int("num_kv_heads", 1, 1);
  m.head_dim = r.Int("head_dim", 1, kMaxDim);
  m.prefix_len = r.Int("prefix_len", 1, 1 << 20);
  if (const json* files = r.Object("files")) {
    FieldReader f(*files, "files");
    if (const json* prefix = f.Object("prefix", /*optional=*/true)) {
      m.prefix_file = ReadModuleFile(f, *prefix, "prefix");
    }
    if (const json* expert = f.Object("expert")) m.expert_file = ReadModuleFile(f, *expert, "expert");
    if (!f.status().ok()) return f.status();
  }
  if (auto tokenizer = root.find("tokenizer"); tokenizer != root.end() && !tokenizer->is_null()) {
    if (!tokenizer->is_object()) return InvalidArgumentError("manifest field 'tokenizer' must be an object");
    FieldReader t(*tokenizer, "tokenizer");
    m.tokenizer_type = t.String("type", {"byte", "sentencepiece"});
    if (m.tokenizer_type == "sentencepiece") m.tokenizer_path = t.String("path");
    if (!t.status().ok()) return t.status();
  }
  if (!r.status().ok()) return r.status();
  if (m.state_input == "state_tokens" && m.tokenizer_type != "byte") {
    return InvalidArgumentError(
        "manifest field 'state_input' \"state_tokens\" needs the byte tokenizer (its state ids "
        "follow the byte vocabulary), but 'tokenizer.type' is \"" +
        m.tokenizer_type + "\"");
  }
  SEAM_RETURN_IF_ERROR(CheckActionDims(m));  // the stats' sizes below depend on the dims
  SEAM_RETURN_IF_ERROR(CheckExamplePrompts(m));

  if (const json* norm = r.Object("normalization")) {
    FieldReader n(*norm, "normalization");
    m.normalization_mode = n.String("mode", {"quantile", "lerobot_quantiles", "mean_std"});
    const auto read = m.normalization_mode == "mean_std"            ? ReadMeanStdStats
                      : m.normalization_mode == "lerobot_quantiles" ? ReadLeRobotStats
                                                                    : ReadStats;
    if (const json* state = n.Object("state")) {
      m.state_stats = read(n, *state, "state", static_cast<size_t>(m.state_dim));
    }
    if (const json* actions = n.Object("actions")) {
      m.action_stats = read(n, *actions, "actions", static_cast<size_t>(m.real_action_dim));
    }
    if (!n.status().ok()) return n.status();
  }
  if (!r.status().ok()) return r.status();
  SEAM_RETURN_IF_ERROR(CheckDimGroups(m));
  return m;
}

int ByteTokenizerPromptBound(const BundleManifest& manifest, size_t prompt_bytes) {
  // PromptBuilder's texts: "Task: " + prompt + ", State: " ... ";\nAction: ", or the prompt
  // and "\n" alone for state_input "none".
  constexpr size_t kBos = 1, kHead = 6, kStateLabel = 9, kTail = 10;
  const size_t state = static_cast<size_t>(std::max(manifest.state_dim, 0));
  size_t tokens = kBos + prompt_bytes;
  if (manifest.state_input == "none") {
    tokens += 1;
  } else if (manifest.state_input == "state_tokens") {
    tokens += kHead + kStateLabel + state + kTail;
  } else {
    tokens += kHead + kStateLabel + (state == 0 ? 0 : 4 * state - 1) + kTail;
  }
  return static_cast<int>(std::min<size_t>(tokens, std::numeric_limits<int>::max()));
}

Result<std::vector<int>> ResolveGuidedDims(const BundleManifest& manifest, const std::string& spec) {
  if (spec == "all") return std::vector<int>{};
  auto group = manifest.dim_groups.find(spec);
  if (group != manifest.dim_groups.end()) return group->second;
  std::vector<int> dims;
  std::stringstream in(spec);
  std::string part;
  while (std::getline(in, part, ',')) {
    size_t used = 0;
    int value = -1;
    try {
      value = std::stoi(part, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != part.size() || value < 0 || value >= manifest.real_action_dim) {
      std::string groups;
      for (const auto& [name, unused] : manifest.dim_groups) groups += ", " + name;
      return InvalidArgumentError("guided dims '" + spec + "' must be 'all'" + groups + ", or indices in [0, " +
                                  std::to_string(manifest.real_action_dim) + ") separated by commas");
    }
    dims.push_back(value);
  }
  if (dims.empty()) return InvalidArgumentError("guided dims spec is empty");
  return dims;
}

Result<BundleManifest> ReadBundleManifest(const std::string& bundle_dir) {
  const std::string path = bundle_dir + "/manifest.json";
  std::ifstream in(path);
  if (!in) return NotFoundError("no manifest.json in bundle directory '" + bundle_dir + "'");
  std::stringstream text;
  text << in.rdbuf();
  Result<BundleManifest> parsed = ParseBundleManifest(text.str());
  if (!parsed.ok()) return parsed.status().WithContext(path);
  return parsed;
}

}  // namespace seam
