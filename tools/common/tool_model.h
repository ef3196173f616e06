// LoadToolModel: what every in-process tool does first: load a bundle and resolve the
// guided-dims spec against its manifest, logging a clear error on failure.
// Thread-safety: call from the tool's main thread.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/runtime/model_bundle.h"

namespace seam {

struct ToolModel {
  std::unique_ptr<ModelBundle> bundle;
  std::vector<int> guided_dims;  // empty = all real dims
};

Result<ToolModel> LoadToolModel(const std::string& model_dir, const BundleLoadOptions& options,
                                const std::string& dims_spec);

}  // namespace seam
