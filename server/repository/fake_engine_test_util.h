// NamedFakeEngine: a PolicyEngine for the repository's tests. It has a manifest with only a
// name and answers every row with an empty result; the tests route, hold and release
// versions and never run a model.
// Thread-safety: RunBatch is safe to call concurrently (it touches no state).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "server/service/policy_engine.h"

namespace seam::testing {

class NamedFakeEngine final : public PolicyEngine {
 public:
  explicit NamedFakeEngine(std::string name) { manifest_.name = std::move(name); }
  const BundleManifest& manifest() const override { return manifest_; }
  std::vector<Result<EngineResult>> RunBatch(const std::vector<EngineRow>& rows) override {
    return std::vector<Result<EngineResult>>(rows.size(), Result<EngineResult>(EngineResult{}));
  }

 private:
  BundleManifest manifest_;
};

}  // namespace seam::testing
