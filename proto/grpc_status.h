// The one place where gRPC statuses and seam::Status meet, for the service and the client.
//
// Contract
// - FromGrpcStatus keeps the code (the enums mirror each other one-to-one) and the message
//   exactly; an OK grpc::Status maps to Status::Ok(). Codes outside gRPC's canonical range
//   become UNKNOWN, with the number kept in the message.
// - ToGrpcStatus is the inverse, for test servers and tools that answer RPCs.
// Thread-safety: pure functions. Nothing blocks.
#pragma once

#include <grpcpp/support/status.h>

#include "common/status.h"

namespace seam {

Status FromGrpcStatus(const grpc::Status& status);
grpc::Status ToGrpcStatus(const Status& status);

}  // namespace seam
