#include "proto/guidance_methods.h"

namespace seam {

const GuidanceMethodInfo* FindGuidanceMethod(std::string_view name) {
  for (const GuidanceMethodInfo& m : kGuidanceMethods) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

const GuidanceMethodInfo* FindGuidanceMethod(seam::v1::GuidanceMethod method) {
  for (const GuidanceMethodInfo& m : kGuidanceMethods) {
    if (!m.client_side && m.method == method) return &m;
  }
  return nullptr;
}

std::string_view GuidanceMethodNameOr(seam::v1::GuidanceMethod method, std::string_view otherwise) {
  const GuidanceMethodInfo* m = FindGuidanceMethod(method);
  return m != nullptr ? m->name : otherwise;
}

const GuidanceMethodInfo* FindServerGuidanceMethod(std::string_view name) {
  const GuidanceMethodInfo* m = FindGuidanceMethod(name);
  return m != nullptr && !m->client_side ? m : nullptr;
}

std::vector<std::string> GuidanceMethodNames(bool with_client_side) {
  std::vector<std::string> names;
  for (const GuidanceMethodInfo& m : kGuidanceMethods) {
    if (!m.client_side) names.emplace_back(m.name);
  }
  if (with_client_side) {
    for (const GuidanceMethodInfo& m : kGuidanceMethods) {
      if (m.client_side) names.emplace_back(m.name);
    }
  }
  return names;
}

std::string JoinedGuidanceMethodNames(std::string_view separator, bool with_client_side) {
  std::string out;
  for (const std::string& name : GuidanceMethodNames(with_client_side)) {
    if (!out.empty()) out += separator;
    out += name;
  }
  return out;
}

}  // namespace seam
