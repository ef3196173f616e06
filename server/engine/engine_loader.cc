#include "server/engine/engine_loader.h"

#include <utility>

#include "server/engine/torch_policy_engine.h"
#include "server/runtime/model_bundle.h"

namespace seam {

Result<std::unique_ptr<PolicyEngine>> LoadTorchPolicyEngine(const EngineConfig& config) {
  EngineOptions options;
  options.max_prefix_rows = config.max_prefix_rows;
  if (config.device_loop == "on") {
    options.device_loop = EngineOptions::DeviceLoop::kOn;
  } else if (config.device_loop == "off") {
    options.device_loop = EngineOptions::DeviceLoop::kOff;
  } else if (config.device_loop != "auto") {
    return InvalidArgumentError("--device-loop must be auto, on or off, got '" + config.device_loop + "'");
  }
  options.cuda_graphs = config.cuda_graphs;
  BundleLoadOptions load;
  load.device = config.device;
  load.verify_checksums = config.verify_checksums;
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<ModelBundle> bundle, ModelBundle::Load(config.model_dir, load));
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<TorchPolicyEngine> engine,
                        TorchPolicyEngine::Create(std::move(bundle), options));
  return std::unique_ptr<PolicyEngine>(std::move(engine));
}

}  // namespace seam
