// The service-overhead benchmark: what the gRPC service adds on top of the model.
//
// Contract
// - Runs the same request (a raw RGB image per camera of the bundle at its image_size, the
//   state, the bundle's first example prompt or kFallbackPrompt; fixed seed) round by
//   round, alternating two paths on one machine:
//     in-process: TorchPolicyEngine::Run (preprocess + prefix + guided loop), no gRPC;
//     served:     PolicyClient::Infer against a SeamServer on loopback, which reports its
//                 own timing breakdown.
// - Reports medians: in-process ms, the server's total ms and the client's round trip,
//   their ratios, and the absolute service overhead = server total − (prefix + denoise),
//   i.e. queueing, validation, preprocessing and response building, plus the wire cost =
//   round trip − server total (serialization and loopback transport).
// - Errors: the first failed call ends the run with its status (which path failed in its
//   context), so a request the model refuses is reported, not measured.
// Thread-safety: runs on the calling thread.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace seam {

struct ServiceOverheadOptions {
  std::string model_dir;
  int warmup = 2;
  int repeats = 10;
  std::string method = "seam";  // "seam" (with a tail) or "baseline"
  std::string compute_dtype;    // BundleLoadOptions::compute_dtype: "" = the bundle's
};

struct ServiceOverheadReport {
  double in_process_ms = 0;
  double server_total_ms = 0;
  double round_trip_ms = 0;
  double server_prefix_ms = 0;
  double server_denoise_ms = 0;
  double server_preprocess_ms = 0;
  double server_queue_ms = 0;
  double service_overhead_ms = 0;   // server total − prefix − denoise
  double wire_ms = 0;               // round trip − server total
  double server_vs_in_process = 0;  // server total / in-process
  int request_bytes = 0;
  std::vector<double> in_process_samples, server_samples;
};

Result<ServiceOverheadReport> RunServiceOverheadBenchmark(const ServiceOverheadOptions& options);

}  // namespace seam
