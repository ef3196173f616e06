// Requests that cannot be parsed: why a PolicyService request's bytes are not its message.
//
// The service registers its methods raw (policy_service.h) and parses each request itself,
// because gRPC's own deserializer answers bytes it cannot parse with UNIMPLEMENTED and an
// empty message, which a client author reads as "wrong server".
//
// Contract
// - UnparsableRequestError(bytes, type): for bytes protobuf refused to parse as `type`,
//   INVALID_ARGUMENT "request could not be parsed as seam.v1.InferRequest: <problem>",
//   with FindWireProblem's problem, or "not a valid protobuf encoding of it" when that
//   finds none.
// - FindWireProblem walks the wire format against `type`'s descriptor and describes the
//   first thing protobuf's parser refuses, naming the field by its path as the validator
//   does ("observation.prompt", "observation.images[1].camera"; a field the descriptor
//   does not know as "field 15 of observation") and the byte offset in the request:
//     a proto3 string that is not UTF-8; a field that declares more bytes than remain
//     (named as deep as the bytes that are there allow: a truncated message); a malformed
//     tag or varint; field number 0; wire types 6 and 7; a stray end-group tag or a group
//     left open; a packed fixed-width field whose length is not a multiple of its size;
//     nesting deeper than protobuf's limit of 100.
//   nullopt when it finds none of these, which is the case for every byte string protobuf
//   parses (the fuzz target fuzz_infer_request checks that), so a problem it names is a
//   reason protobuf refused.
// - Cheap: fields are skipped by their lengths, only nested messages are entered, and it
//   runs only after protobuf has already refused the bytes.
// Thread-safety: pure functions.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include <google/protobuf/descriptor.h>

#include "common/status.h"

namespace seam {

std::optional<std::string> FindWireProblem(std::string_view bytes, const google::protobuf::Descriptor& type);

Status UnparsableRequestError(std::string_view bytes, const google::protobuf::Descriptor& type);

}  // namespace seam
