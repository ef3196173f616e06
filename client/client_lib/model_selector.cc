#include "client/client_lib/model_selector.h"

namespace seam {

Status ValidateModelSelector(const ModelSelector& selector) {
  if (selector.model_version < 0) {
    return InvalidArgumentError("model_version must be >= 0 (0 = the newest ready version), got " +
                                std::to_string(selector.model_version));
  }
  if (selector.model_version != 0 && !selector.version_label.empty()) {
    return InvalidArgumentError("model_version " + std::to_string(selector.model_version) + " and version_label '" +
                                selector.version_label + "' are exclusive: name a version or a label");
  }
  return Status::Ok();
}

void ApplyModelSelector(const ModelSelector& selector, seam::v1::InferRequest* request) {
  request->set_model_name(selector.model_name);
  request->set_model_version(selector.model_version);
  request->set_version_label(selector.version_label);
}

void ApplyModelSelector(const ModelSelector& selector, seam::v1::GetMetadataRequest* request) {
  request->set_model_name(selector.model_name);
  request->set_model_version(selector.model_version);
  request->set_version_label(selector.version_label);
}

std::string DescribeModelSelector(const ModelSelector& selector) {
  std::string out = selector.model_name.empty() ? "the default model" : selector.model_name;
  if (!selector.version_label.empty()) return out + " (label '" + selector.version_label + "')";
  if (selector.model_version != 0) out += " v" + std::to_string(selector.model_version);
  return out;
}

}  // namespace seam
