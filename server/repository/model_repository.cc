#include "server/repository/model_repository.h"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <system_error>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace seam {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kMaxVersion = int64_t{1} << 53;  // exact in JSON numbers and doubles

bool IsNameChar(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
}

}  // namespace

bool IsValidVersionLabel(std::string_view label) {
  if (label.empty() || label.size() > 64 || !std::all_of(label.begin(), label.end(), IsNameChar)) return false;
  // An all-digit label would read as a version number.
  return !std::all_of(label.begin(), label.end(), [](char c) { return c >= '0' && c <= '9'; });
}

namespace {

// A version directory name: a positive integer, no sign, no leading zero.
bool ParseVersion(std::string_view text, int64_t* version) {
  if (text.empty() || text.size() > 16 || text[0] == '0') return false;
  if (!std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) return false;
  int64_t v = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (error != std::errc() || end != text.data() + text.size() || v < 1 || v > kMaxVersion) return false;
  *version = v;
  return true;
}

std::string Join(const std::vector<int64_t>& values) {
  std::string out;
  for (int64_t v : values) out += (out.empty() ? "" : ",") + std::to_string(v);
  return out;
}

}  // namespace

bool IsValidModelName(std::string_view name) {
  return !name.empty() && name.size() <= 64 && name[0] != '.' && std::all_of(name.begin(), name.end(), IsNameChar);
}

Result<RepositoryScan> ScanRepository(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return NotFoundError("--model-repository '" + dir + "' is not a directory");
  }
  RepositoryScan scan;
  std::vector<fs::directory_entry> models;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir, ec)) models.push_back(entry);
  if (ec) return UnavailableError("cannot list --model-repository '" + dir + "': " + ec.message());
  std::sort(models.begin(), models.end(), [](const auto& a, const auto& b) { return a.path() < b.path(); });
  for (const fs::directory_entry& model : models) {
    const std::string name = model.path().filename().string();
    if (!model.is_directory(ec)) {
      scan.skipped.push_back(name + ": not a directory");
      continue;
    }
    if (!IsValidModelName(name)) {
      scan.skipped.push_back(name + ": not a valid model name ([A-Za-z0-9._-], 1 to 64, not starting with '.')");
      continue;
    }
    std::vector<int64_t>& versions = scan.models[name];
    for (const fs::directory_entry& entry : fs::directory_iterator(model.path(), ec)) {
      const std::string version_name = entry.path().filename().string();
      int64_t version = 0;
      if (!entry.is_directory(ec) || !ParseVersion(version_name, &version)) {
        scan.skipped.push_back(fmt::format("{}/{}: not a version (a positive integer directory)", name, version_name));
        continue;
      }
      if (!fs::is_regular_file(entry.path() / "manifest.json", ec)) {
        scan.skipped.push_back(fmt::format("{}/{}: no manifest.json yet", name, version_name));
        continue;
      }
      versions.push_back(version);
      scan.paths[name][version] = entry.path().string();
    }
    std::sort(versions.begin(), versions.end());
  }
  return scan;
}

std::string VersionPolicy::ToString() const {
  switch (kind) {
    case Kind::kLatest: return "latest:" + std::to_string(latest);
    case Kind::kAll: return "all";
    case Kind::kSpecific: return "specific:" + Join(std::vector<int64_t>(versions.begin(), versions.end()));
  }
  return "latest:1";
}

Result<VersionPolicy> ParseVersionPolicy(std::string_view text) {
  const auto bad = [&](const std::string& why) {
    return InvalidArgumentError("--version-policy '" + std::string(text) + "': " + why +
                                " (latest, latest:N, all or specific:V1,V2,...)");
  };
  VersionPolicy policy;
  if (text == "all") {
    policy.kind = VersionPolicy::Kind::kAll;
    return policy;
  }
  if (text == "latest") return policy;
  if (text.rfind("latest:", 0) == 0) {
    const std::string_view n = text.substr(7);
    int latest = 0;
    const auto [end, error] = std::from_chars(n.data(), n.data() + n.size(), latest);
    if (n.empty() || error != std::errc() || end != n.data() + n.size() || latest < 1 || latest > 1000) {
      return bad("N must be an integer in [1, 1000]");
    }
    policy.latest = latest;
    return policy;
  }
  if (text.rfind("specific:", 0) == 0) {
    policy.kind = VersionPolicy::Kind::kSpecific;
    std::string_view rest = text.substr(9);
    while (!rest.empty()) {
      const size_t comma = rest.find(',');
      const std::string_view item = rest.substr(0, comma);
      int64_t version = 0;
      if (!ParseVersion(item, &version)) return bad("'" + std::string(item) + "' is not a version");
      policy.versions.insert(version);
      rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
    }
    if (policy.versions.empty()) return bad("no versions listed");
    return policy;
  }
  return bad("unknown policy");
}

VersionSelection SelectVersions(const std::vector<int64_t>& available, const VersionPolicy& policy) {
  VersionSelection selection;
  std::vector<int64_t> sorted = available;
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  switch (policy.kind) {
    case VersionPolicy::Kind::kAll: selection.serve = sorted; break;
    case VersionPolicy::Kind::kLatest: {
      const size_t keep = std::min(sorted.size(), static_cast<size_t>(policy.latest));
      selection.serve.assign(sorted.end() - static_cast<ptrdiff_t>(keep), sorted.end());
      break;
    }
    case VersionPolicy::Kind::kSpecific:
      for (int64_t v : policy.versions) {
        (std::binary_search(sorted.begin(), sorted.end(), v) ? selection.serve : selection.missing).push_back(v);
      }
      break;
  }
  return selection;
}

Result<VersionLabels> ParseVersionLabels(const std::string& json_text, const std::string& source) {
  const nlohmann::json root = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return InvalidArgumentError(source + ": not valid JSON");
  if (!root.is_object()) return InvalidArgumentError(source + ": must be an object {model: {label: version}}");
  VersionLabels labels;
  for (const auto& [model, entries] : root.items()) {
    if (!IsValidModelName(model))
      return InvalidArgumentError(fmt::format("{}: '{}' is not a valid model name", source, model));
    if (!entries.is_object()) {
      return InvalidArgumentError(
          fmt::format("{}: '{}' must map labels to versions, got {}", source, model, entries.dump()));
    }
    for (const auto& [label, version] : entries.items()) {
      if (!IsValidVersionLabel(label)) {
        return InvalidArgumentError(
            fmt::format("{}: {}.{}: a label is [A-Za-z0-9._-]+, at most 64, and not a number", source, model, label));
      }
      if (!version.is_number_integer() || version.get<int64_t>() < 1 || version.get<int64_t>() > kMaxVersion) {
        return InvalidArgumentError(fmt::format("{}: {}.{}: the version must be a positive integer, got {}", source,
                                                model, label, version.dump()));
      }
      labels[model][label] = version.get<int64_t>();
    }
  }
  return labels;
}

Status CheckVersionLabels(const VersionLabels& labels, const std::map<std::string, std::vector<int64_t>>& served) {
  for (const auto& [model, entries] : labels) {
    const auto it = served.find(model);
    for (const auto& [label, version] : entries) {
      if (it == served.end()) {
        return FailedPreconditionError(
            fmt::format("version label {}.{}: model '{}' is not served", model, label, model));
      }
      if (!std::binary_search(it->second.begin(), it->second.end(), version)) {
        return FailedPreconditionError(fmt::format("version label {}.{} -> {}: that version is not served (serving {})",
                                                   model, label, version, Join(it->second)));
      }
    }
  }
  return Status::Ok();
}

}  // namespace seam
