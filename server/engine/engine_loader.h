// LoadTorchPolicyEngine: the EngineFactory of seam-server, the tools and the tests: loads the
// bundle with LibTorch and builds a TorchPolicyEngine over it, behind a torch-free header so
// that its callers (seam-server's main.cc among them) include no LibTorch.
//
// Contract
// - Loads config.model_dir with config.load (device, checksums), then TorchPolicyEngine::Create
//   with config.engine (prefix rows, device loop, CUDA graphs). Errors are the loader's
//   (missing or corrupt bundle: its message names the file) and Create's (a negative
//   max_prefix_rows, named as --max-prefix-batch).
// - The engine is not warmed up beyond Create's gradient warm-up: SeamServer::Start calls
//   PolicyEngine::WarmUp once it has checked the service defaults against the manifest.
// Thread-safety: a free function; each call loads its own bundle.
#pragma once

#include <memory>

#include "common/status.h"
#include "server/service/policy_engine.h"

namespace seam {

Result<std::unique_ptr<PolicyEngine>> LoadTorchPolicyEngine(const EngineConfig& config);

}  // namespace seam
