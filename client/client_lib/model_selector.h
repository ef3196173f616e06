// ModelSelector: which model and version a request asks a seam-server for
// (docs/model-repository.md), as InferRequest and GetMetadataRequest carry it.
//
// Contract
// - model_name empty = the server's default model; model_version 0 = its newest ready
//   version (for a session's request, the version of the session's last chunk);
//   version_label names an operator's label ("stable", "canary") instead of a version.
//   The default-constructed selector asks for what an old client got: the default model's
//   newest version.
// - ValidateModelSelector: INVALID_ARGUMENT for a negative version, or a version and a
//   label together (the server refuses both as well; checking here names the caller's
//   flags before any call). Names and labels are the server's to check: the client does
//   not know which ones it serves.
// - ApplyModelSelector writes all three fields onto a request, replacing what it had.
// - DescribeModelSelector, for messages: "the default model", "bifurcation",
//   "bifurcation v12", "bifurcation (label 'stable')", "the default model v12".
// Thread-safety: a value type and pure functions.
#pragma once

#include <cstdint>
#include <string>

#include "common/status.h"
#include "seam/v1/policy.pb.h"

namespace seam {

struct ModelSelector {
  std::string model_name;     // "" = the default model
  int64_t model_version = 0;  // 0 = the newest ready version
  std::string version_label;  // "" = none; exclusive with model_version

  bool is_default() const { return model_name.empty() && model_version == 0 && version_label.empty(); }
};

Status ValidateModelSelector(const ModelSelector& selector);

void ApplyModelSelector(const ModelSelector& selector, seam::v1::InferRequest* request);
void ApplyModelSelector(const ModelSelector& selector, seam::v1::GetMetadataRequest* request);

std::string DescribeModelSelector(const ModelSelector& selector);

}  // namespace seam
