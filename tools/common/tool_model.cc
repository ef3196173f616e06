#include "tools/common/tool_model.h"

namespace seam {

Result<ToolModel> LoadToolModel(const std::string& model_dir, const BundleLoadOptions& options,
                                const std::string& dims_spec) {
  ToolModel model;
  SEAM_ASSIGN_OR_RETURN(model.bundle, ModelBundle::Load(model_dir, options));
  SEAM_ASSIGN_OR_RETURN(model.guided_dims, ResolveGuidedDims(model.bundle->manifest(), dims_spec));
  return model;
}

}  // namespace seam
