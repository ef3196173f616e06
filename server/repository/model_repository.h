// The model repository on disk (seam-server --model-repository DIR): which models and
// versions it holds, which of them a version policy serves, and the operator's version
// labels (docs/model-repository.md). Pure C++ and the filesystem: no LibTorch, no gRPC.
//
// Contract
// - Layout: DIR/<model name>/<version>/, each version a bundle directory (manifest.json).
//   A model name is 1-64 characters of [A-Za-z0-9._-] not starting with '.'; a version is a
//   positive decimal integer without leading zeros, at most 2^53. ScanRepository lists every
//   model directory and its versions, ascending. What it skips is reported, not silently
//   dropped: entries that are not directories, names that are not valid, and version
//   directories without a manifest.json (still being copied in, for instance).
// - ParseVersionPolicy: TF Serving's three policies. "latest" (= "latest:1") serves the N
//   highest versions; "all" every version; "specific:3,5" exactly those, and a listed
//   version that is not on disk is reported by SelectVersions. INVALID_ARGUMENT naming
//   --version-policy for anything else.
// - SelectVersions(available, policy): the versions to serve, ascending, and the listed
//   versions that are missing (specific only).
// - Version labels (--version-labels FILE): a JSON object {"<model>": {"<label>": version}}.
//   Labels are [A-Za-z0-9._-]+ and must not be integers (a label and a version number must
//   never be confused). ParseVersionLabels checks the syntax; CheckVersionLabels checks them
//   against what is served: a label naming a model or version that is not served is
//   FAILED_PRECONDITION naming the label, as TF Serving refuses it.
// Thread-safety: pure functions; ScanRepository reads the filesystem as it is at the call.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace seam {

struct RepositoryScan {
  std::map<std::string, std::vector<int64_t>> models;           // name -> versions, ascending
  std::map<std::string, std::map<int64_t, std::string>> paths;  // name -> version -> directory
  std::vector<std::string> skipped;                             // what was not taken, and why
};

// NOT_FOUND when DIR does not exist or is not a directory.
Result<RepositoryScan> ScanRepository(const std::string& dir);

struct VersionPolicy {
  enum class Kind { kLatest, kAll, kSpecific };
  Kind kind = Kind::kLatest;
  int latest = 1;                // kLatest: how many of the highest versions
  std::set<int64_t> versions;    // kSpecific
  std::string ToString() const;  // "latest:1", "all", "specific:3,5"
};

Result<VersionPolicy> ParseVersionPolicy(std::string_view text);

struct VersionSelection {
  std::vector<int64_t> serve;    // ascending
  std::vector<int64_t> missing;  // kSpecific: listed but not available
};

VersionSelection SelectVersions(const std::vector<int64_t>& available, const VersionPolicy& policy);

// model -> label -> version
using VersionLabels = std::map<std::string, std::map<std::string, int64_t>>;

// `json_text`: the file's content; `source` names it in errors.
Result<VersionLabels> ParseVersionLabels(const std::string& json_text, const std::string& source);

// `served`: model -> the versions being served (or loading).
Status CheckVersionLabels(const VersionLabels& labels, const std::map<std::string, std::vector<int64_t>>& served);

bool IsValidModelName(std::string_view name);
bool IsValidVersionLabel(std::string_view label);  // [A-Za-z0-9._-]{1,64}, not all digits

}  // namespace seam
