#include "server/engine/engine_loader.h"

#include <utility>

#include "server/engine/torch_policy_engine.h"
#include "server/runtime/model_bundle.h"

namespace seam {

Result<std::unique_ptr<PolicyEngine>> LoadTorchPolicyEngine(const EngineConfig& config) {
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<ModelBundle> bundle, ModelBundle::Load(config.model_dir, config.load));
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<TorchPolicyEngine> engine,
                        TorchPolicyEngine::Create(std::move(bundle), config.engine));
  return std::unique_ptr<PolicyEngine>(std::move(engine));
}

}  // namespace seam
