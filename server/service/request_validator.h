// ValidateInferRequest: checks a seam.v1.InferRequest against the loaded bundle and turns
// it into an InferenceRequest, before anything is queued.
//
// Contract
// - Cheap and model-free (no decoding, no tensors): it runs on the gRPC handler thread,
//   so bad requests are refused at once without taking a queue slot.
// - Every error is INVALID_ARGUMENT with a message that names the proto field and says
//   what was expected, e.g. "previous_tail: shape [40, 6] does not match [L, 7] ...".
// - Fills defaults from ServiceDefaults (method, λ, M, dims, N) for fields left unset.
// Thread-safety: pure function of its inputs.
#pragma once

#include <string>

#include "server/common/status.h"
#include "server/runtime/bundle_manifest.h"
#include "server/service/inference_request.h"
#include "seam/v1/policy.pb.h"

namespace seam {

struct ServiceDefaults {
  GuidanceKind method = GuidanceKind::kSeam;
  double lambda = 0.1;
  int window = 20;
  std::string dims = "all";
  int max_num_steps = 128;  // a request may not ask for more Euler steps than this
};

Result<InferenceRequest> ValidateInferRequest(const seam::v1::InferRequest& request,
                                              const BundleManifest& manifest,
                                              const ServiceDefaults& defaults);

}  // namespace seam
