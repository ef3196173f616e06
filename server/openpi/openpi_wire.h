// Reading openpi's msgpack_numpy encoding out of a decoded msgpack object: NumPy arrays and
// scalars as openpi-client packs them, plus the few msgpack look-ups the observation decoder
// needs. No msgpack convert() is used anywhere, so nothing here throws on a type mismatch.
//
// Contract
// - Encoding (openpi-client's msgpack_numpy): an ndarray is a msgpack map with the keys
//   "__ndarray__" (true), "data" (raw C-order bytes), "dtype" (NumPy's dtype string, e.g.
//   "<f4", "|u1") and "shape" (array of non-negative ints); a NumPy scalar is a map with
//   "__npgeneric__" (true), "data" (the value as a msgpack native) and "dtype". openpi sends
//   the keys as msgpack BIN; STR keys are accepted too.
// - ReadNumpyArray validates the structure, the dtype string and that the data holds exactly
//   prod(shape) * itemsize bytes. Big-endian ('>') arrays are refused; '<', '=' (this host
//   is little-endian) and '|' (1-byte types) are accepted. It does not restrict the kind:
//   callers check NumpyDtype::kind, and only IsNumericDtype arrays may be read element-wise.
// - Errors are INVALID_ARGUMENT with a message that does not name the key: the caller knows
//   it and prefixes it (Status::WithContext).
// - Views (NumpyArray::data, NumericScalar has none) point into the msgpack object's zone and
//   live as long as that zone does.
// Thread-safety: pure functions on const inputs.
#pragma once

#include <cstddef>
#include <cstdint>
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

}  // namespace seam
