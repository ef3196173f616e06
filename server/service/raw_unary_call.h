// RawUnaryCall: one call of a unary method that the service registers raw (grpc::ByteBuffer
// in and out), so that the service parses the request itself and can say why bytes are not
// a request, where gRPC's own deserializer answers UNIMPLEMENTED with an empty message.
//
// Contract
// - Parse(bytes) parses the request into `request` with protobuf's parser over the call's
//   slices, as gRPC's deserializer does (an absent payload is the empty message). Bytes it
//   refuses are INVALID_ARGUMENT naming the problem and the field (request_parsing.h).
// - Reply(status), exactly once per call, from any thread: on OK, serializes `response`
//   into the call's reply, then finishes the call with `status`. A response that cannot be
//   serialized is answered INTERNAL. Before Parse succeeds only a non-OK status may be sent.
// - The reactor owns `request` and `response` and deletes itself when gRPC is done with the
//   call (OnDone, after Reply), so they outlive every use made of them before Reply, as the
//   messages gRPC allocates for a non-raw callback method do.
// Thread-safety: `request` and `response` belong to whoever handles the call; Reply hands
// the call back to gRPC.
#pragma once

#include <string>
#include <string_view>

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/proto_buffer_reader.h>

#include "common/status.h"
#include "proto/grpc_status.h"
#include "server/service/request_parsing.h"

namespace seam {

template <typename Request, typename Response>
class RawUnaryCall final : public grpc::ServerUnaryReactor {
 public:
  explicit RawUnaryCall(grpc::ByteBuffer* reply) : reply_(reply) {}

  Status Parse(const grpc::ByteBuffer* bytes) {
    if (bytes == nullptr || !bytes->Valid()) {
      if (request.ParseFromString(std::string())) return Status::Ok();
      return UnparsableRequestError({}, *Request::descriptor());
    }
    grpc::ByteBuffer shared(*bytes);  // a reference to the same slices, no copy of the data
    grpc::ProtoBufferReader reader(&shared);
    if (reader.status().ok() && request.ParseFromZeroCopyStream(&reader)) return Status::Ok();
    // Refused: the bytes in one piece (a copy, on this path only) for the diagnosis.
    grpc::Slice whole;
    std::string_view raw;
    if (bytes->DumpToSingleSlice(&whole).ok()) {
      raw = std::string_view(reinterpret_cast<const char*>(whole.begin()), whole.size());
    }
    return UnparsableRequestError(raw, *Request::descriptor());
  }

  void Reply(const Status& status) {
    if (status.ok()) {
      bool own_buffer = false;
      const grpc::Status serialized = grpc::SerializationTraits<Response>::Serialize(response, reply_, &own_buffer);
      if (!serialized.ok()) {
        Finish(grpc::Status(grpc::StatusCode::INTERNAL,
                            "the reply could not be serialized: " + serialized.error_message()));
        return;
      }
    }
    Finish(ToGrpcStatus(status));
  }

  void OnDone() override { delete this; }

  Request request;
  Response response;

 private:
  grpc::ByteBuffer* reply_;  // the call's, valid until OnDone
};

}  // namespace seam
