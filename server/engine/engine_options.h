// EngineOptions: how TorchPolicyEngine (torch_policy_engine.h) runs a loaded bundle. Plain
// values and torch-free, so that the service's ServerOptions can hold them (the one place
// seam-server's flags are bound) without seeing LibTorch; they sit with the engine that
// reads them, as BundleLoadOptions sits with the runtime.
// Thread-safety: a value type.
#pragma once

namespace seam {

// How TorchPolicyEngine runs a loaded bundle (server/engine/torch_policy_engine.h).
struct EngineOptions {
  // Rows per prefix pass: a batch's observations are encoded in passes of at most this
  // many rows, then their caches are joined for the loop. 0 = automatic: 1 on CPU, where a
  // batched prefix pass of a large model costs more per row than single ones (its large
  // activations spill the caches; docs/batching.md, "Throughput"), and the whole batch on
  // CUDA. The loop is always batched: that is where CPU batching pays.
  int max_prefix_rows = 0;
  // Baseline and SEAM loops on the device with VLS as tensor ops (DeviceLoopSampler), so
  // guided steps never stage the state through the host. kAuto: on for CUDA, off on CPU,
  // where EulerSampler's in-place VLS is cheaper and bit-exact with the parity fixtures.
  enum class DeviceLoop { kAuto, kOn, kOff };
  DeviceLoop device_loop = DeviceLoop::kAuto;
  bool cuda_graphs = true;  // capture the device loop per batch shape (CUDA builds only)
};

}  // namespace seam
