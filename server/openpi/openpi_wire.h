// openpi's wire format, both directions, for every C++ party to it: seam-server's endpoint,
// `seam-bench load --protocol openpi` and the tests. openpi's msgpack_numpy arrays (read and
// written), and the frames of its protocol as plain structs: the metadata frame, the
// observation frame (single or batched) and the result frame (docs/openpi.md). No LibTorch,
// no protobuf, no gRPC: msgpack-c++ and common/ only.
//
// Contract
// - Arrays (openpi-client's msgpack_numpy): an ndarray is a msgpack map with the keys
//   "__ndarray__" (true), "data" (raw C-order bytes), "dtype" (NumPy's dtype string, e.g.
//   "<f4", "|u1") and "shape" (array of non-negative ints); a NumPy scalar is a map with
//   "__npgeneric__" (true), "data" (the value as a msgpack native) and "dtype". openpi sends
//   the keys as msgpack BIN, and its unpacker only recognises BIN keys, so PackNumpyArray
//   writes BIN; STR keys are accepted on reading too.
// - ReadNumpyArray validates the structure, the dtype string and that the data holds exactly
//   prod(shape) * itemsize bytes. Big-endian ('>') arrays are refused; '<', '=' (this host
//   is little-endian) and '|' (1-byte types) are accepted. It does not restrict the kind:
//   callers check NumpyDtype::kind, and only IsNumericDtype arrays may be read element-wise.
// - Reading errors are INVALID_ARGUMENT with a message that does not name the key: the
//   caller knows it and prefixes it (Status::WithContext).
// - Frames: the metadata and result frames are what a server writes and a client reads;
//   their decoders are for clients, and a malformed frame is INTERNAL (the server broke the
//   protocol). Keys the decoders do not find stay at their defaults, so a plain openpi
//   server (which sends only what its policy returns) can be read too; a key present with the
//   wrong type is an error naming it. A batched observation frame is a map whose only key is
//   "batch", holding a non-empty list of observation maps (openpi pull request 941);
//   OpenpiBatchRows tells it from a single observation.
// - Views (NumpyArray::data, OpenpiBatchRows' pointers) point into the msgpack object's zone
//   and live as long as that zone does.
// Thread-safety: pure functions on const inputs; nothing here throws (msgpack's convert()
// is never used; UnpackOpenpiFrame catches msgpack's parse errors).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <msgpack.hpp>

#include "common/status.h"

namespace seam {

// The value under `key` in a msgpack map whose keys are STR or BIN; nullptr when `map` is
// not a map or has no such key (the first match wins when a key repeats).
const msgpack::object* FindMsgpackKey(const msgpack::object& map, std::string_view key);

// The bytes of a STR or BIN object; false (leaving *out alone) for any other type.
bool MsgpackBytes(const msgpack::object& obj, std::string_view* out);

// A short description for error messages: "<f4 [224, 224, 4]" for an ndarray, "numpy
// scalar <i8" for a NumPy scalar, otherwise the msgpack type ("str", "int", "float",
// "array of 3", "map", "bin (12 bytes)", "nil", ...).
std::string DescribeMsgpack(const msgpack::object& obj);

struct NumpyDtype {
  std::string str;      // as sent, e.g. "<f4"
  char kind = '?';      // NumPy's kind letter: 'b' bool, 'i' int, 'u' uint, 'f' float, ...
  size_t itemsize = 0;  // bytes per element
};

// Parses a NumPy dtype string: byte order ('<', '>', '=', '|'), kind letter, size digits
// ("<U5" counts characters: 4 bytes each). Refuses '>' (big-endian) and a multi-byte
// numeric type marked '|'.
Result<NumpyDtype> ParseNumpyDtype(std::string_view str);

// Kinds element-wise readers handle: bool (1 byte), int/uint of 1, 2, 4 or 8 bytes, float
// of 4 or 8 bytes.
bool IsNumericDtype(const NumpyDtype& dtype);

struct NumpyArray {
  NumpyDtype dtype;
  std::vector<int64_t> shape;  // empty for a 0-d array
  std::string_view data;       // exactly element_count() * dtype.itemsize bytes, C order
  size_t element_count() const;
  // Element i (< element_count()) as a double. Requires IsNumericDtype(dtype).
  double ElementAsDouble(size_t i) const;
};

// True when `obj` is a map carrying the "__ndarray__" / "__npgeneric__" marker key.
bool IsNumpyArray(const msgpack::object& obj);
bool IsNumpyScalar(const msgpack::object& obj);

Result<NumpyArray> ReadNumpyArray(const msgpack::object& obj);

// A bool or number, from a msgpack native, a NumPy scalar, or a 0-d NumPy array of a
// numeric dtype.
struct NumericScalar {
  enum class Kind { kBool, kInteger, kFloat };
  Kind kind = Kind::kInteger;
  double value = 0;        // every kind, bool as 0 / 1
  bool negative = false;   // kInteger: below zero
  uint64_t magnitude = 0;  // kInteger and !negative: the exact value
};
Result<NumericScalar> ReadNumericScalar(const msgpack::object& obj);

// The value a NumPy scalar wraps ("data"), or `obj` itself when it is not one, so that a
// np.str_ or np.int64 reads like the plain value.
const msgpack::object& UnwrapNumpyScalar(const msgpack::object& obj);

// ---------------------------------------------------------------------------------------
// Writing

using MsgpackPacker = msgpack::packer<msgpack::sbuffer>;

void PackMsgpackStr(MsgpackPacker& p, std::string_view s);
void PackMsgpackBin(MsgpackPacker& p, std::string_view s);

// An ndarray map as openpi writes it: BIN keys __ndarray__, data, dtype, shape. It writes
// what it is given: `data` should hold prod(shape) * itemsize bytes of `dtype`, C order.
void PackNumpyArray(MsgpackPacker& p, std::string_view dtype, const std::vector<int64_t>& shape, std::string_view data);

// The head of a batched observation frame, {"batch": [ ... ]}: the caller then packs
// exactly `rows` observation maps.
void PackOpenpiBatchHead(MsgpackPacker& p, uint32_t rows);

// ---------------------------------------------------------------------------------------
// Frames

// Parses one frame; INVALID_ARGUMENT when it is not msgpack or not a map. The limits stop a
// header that claims billions of entries before anything is allocated: 2^16 array items,
// 2^12 map entries, 1 MiB strings, depth 16 (an observation is a few dozen keys; bytes are
// bounded by the frame size).
Result<msgpack::object_handle> UnpackOpenpiFrame(std::string_view frame);

// The rows of a batched observation frame (a map whose only key is "batch"), or nullopt for
// a single observation (any other map). INVALID_ARGUMENT, starting "batch", for a batch that
// is not a list, is empty, or holds an element that is not a map ("batch[3]: ...").
Result<std::optional<std::vector<const msgpack::object*>>> OpenpiBatchRows(const msgpack::object& root);

// One key a client sends, as the metadata frame's "observation_keys" lists it.
struct OpenpiKeyInfo {
  std::string name;
  std::vector<int64_t> shape;  // -1: any size
  std::string dtype;           // NumPy's string ("|u1", "<f4") or "str"
  bool required = true;
};

// The metadata frame, sent first on every connection.
// SEAM's effective defaults on this server ("seam_defaults": what a request that names no
// SEAM parameter gets; docs/methods.md has each field's meaning).
struct OpenpiSeamDefaults {
  double lambda = 0.0;
  int window = 0;
  std::string dims;
  int window_start = 0;     // "start"
  std::string row_profile;  // "profile"
  double taper = 0.0;
  std::string schedule;
  int late_steps = 0;
  double gate = 0.0;
};

struct OpenpiMetadataFrame {
  std::string model_name;
  std::string model_version;
  int horizon = 0;        // H
  int action_dim = 0;     // the robot's dims
  int execute_steps = 0;  // K on this connection
  int num_steps = 0;
  std::vector<std::string> methods;
  std::string default_method;
  std::string robot_profile;
  std::vector<OpenpiKeyInfo> observation_keys;
  std::string server;
  std::string protocol;  // "openpi" from seam-server
  // Rows a batched frame may hold ("max_batch"); 0 = not said (batched frames unsupported).
  int max_batch = 0;
  OpenpiSeamDefaults seam_defaults;
};

std::string EncodeOpenpiMetadataFrame(const OpenpiMetadataFrame& frame);
Result<OpenpiMetadataFrame> DecodeOpenpiMetadataFrame(std::string_view frame);

// The result's "seam" extras for one row (openpi's clients ignore them).
struct OpenpiSeamReport {
  std::string requested;  // method names, "seam", "baseline", ...
  std::string applied;
  std::string skipped_reason;
  double lambda = 0.0;
  int window = 0;
  std::string episode;  // why this chunk was (or was not) joined: "continue", "seam/reset", ...
};

struct OpenpiResultRow {
  uint64_t chunk_id = 0;
  int model_batch = 0;  // the batch the model ran this row in; 0 = not said
  OpenpiSeamReport seam;
};

// The result frame. Single: "actions" float32 [H, D]; "server_timing" {"infer_ms",
// "prev_total_ms" when set, "model_batch"}; "chunk_id"; "seam" {requested, applied,
// skipped_reason, lambda, window, episode}. Batched: "actions" [B, H, D], and "chunk_id",
// "server_timing.model_batch" and "seam" are lists of B, in row order.
struct OpenpiResultFrame {
  bool batched = false;
  std::vector<int64_t> action_shape;  // [H, D] or [B, H, D]
  std::string actions;                // float32, little-endian, C order
  double infer_ms = 0.0;              // frame received to result ready
  std::optional<double> prev_total_ms;
  std::vector<OpenpiResultRow> rows;  // 1, or B
};

std::string EncodeOpenpiResultFrame(const OpenpiResultFrame& frame);
// "actions" is required ("<f4", 2-D, or 3-D for a batch, data of exactly the shape's size);
// the rest is optional. rows has one entry per action row block, defaults where unsaid.
Result<OpenpiResultFrame> DecodeOpenpiResultFrame(std::string_view frame);

}  // namespace seam
