#include "server/openpi/openpi_arrays.h"

#include <cstring>
#include <limits>

namespace seam {
namespace {

// Array bytes are copied straight into host integers and floats: the wire is little-endian
// (NumPy's '<' on every machine openpi runs on), so the host must be too.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "openpi arrays are read on a little-endian host");

template <typename T>
T Load(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // array data in a msgpack buffer has no alignment
  return v;
}

int64_t LoadSigned(const char* p, size_t itemsize) {
  switch (itemsize) {
    case 1: return Load<int8_t>(p);
    case 2: return Load<int16_t>(p);
    case 4: return Load<int32_t>(p);
    default: return Load<int64_t>(p);
  }
}

uint64_t LoadUnsigned(const char* p, size_t itemsize) {
  switch (itemsize) {
    case 1: return Load<uint8_t>(p);
    case 2: return Load<uint16_t>(p);
    case 4: return Load<uint32_t>(p);
    default: return Load<uint64_t>(p);
  }
}

bool IsTrue(const msgpack::object* obj) {
  return obj != nullptr && obj->type == msgpack::type::BOOLEAN && obj->via.boolean;
}

std::string ShapeText(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

}  // namespace

const msgpack::object* FindMsgpackKey(const msgpack::object& map, std::string_view key) {
  if (map.type != msgpack::type::MAP) return nullptr;
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    const msgpack::object_kv& kv = map.via.map.ptr[i];
    std::string_view name;
    if (MsgpackBytes(kv.key, &name) && name == key) return &kv.val;
  }
  return nullptr;
}

bool MsgpackBytes(const msgpack::object& obj, std::string_view* out) {
  if (obj.type == msgpack::type::STR) {
    *out = std::string_view(obj.via.str.ptr, obj.via.str.size);
    return true;
  }
  if (obj.type == msgpack::type::BIN) {
    *out = std::string_view(obj.via.bin.ptr, obj.via.bin.size);
    return true;
  }
  return false;
}

std::string DescribeMsgpack(const msgpack::object& obj) {
  std::string_view dtype;
  if (IsNumpyArray(obj)) {
    const msgpack::object* d = FindMsgpackKey(obj, "dtype");
    const msgpack::object* shape = FindMsgpackKey(obj, "shape");
    if (d == nullptr || !MsgpackBytes(*d, &dtype) || shape == nullptr || shape->type != msgpack::type::ARRAY) {
      return "a malformed ndarray";
    }
    std::vector<int64_t> dims;
    for (uint32_t i = 0; i < shape->via.array.size; ++i) {
      const msgpack::object& dim = shape->via.array.ptr[i];
      if (dim.type == msgpack::type::POSITIVE_INTEGER &&
          dim.via.u64 <= static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        dims.push_back(static_cast<int64_t>(dim.via.u64));
      } else if (dim.type == msgpack::type::NEGATIVE_INTEGER) {
        dims.push_back(dim.via.i64);
      } else {
        return std::string(dtype) + " ndarray with a malformed shape";
      }
    }
    return std::string(dtype) + " " + ShapeText(dims);
  }
  if (IsNumpyScalar(obj)) {
    const msgpack::object* d = FindMsgpackKey(obj, "dtype");
    if (d == nullptr || !MsgpackBytes(*d, &dtype)) return "a malformed numpy scalar";
    return "numpy scalar " + std::string(dtype);
  }
  switch (obj.type) {
    case msgpack::type::NIL: return "nil";
    case msgpack::type::BOOLEAN: return "bool";
    case msgpack::type::POSITIVE_INTEGER:
    case msgpack::type::NEGATIVE_INTEGER: return "int";
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64: return "float";
    case msgpack::type::STR: return "str";
    case msgpack::type::BIN: return "bin (" + std::to_string(obj.via.bin.size) + " bytes)";
    case msgpack::type::ARRAY: return "array of " + std::to_string(obj.via.array.size);
    case msgpack::type::MAP: return "map";
    case msgpack::type::EXT: return "ext";
  }
  return "an unknown msgpack type";
}

Result<NumpyDtype> ParseNumpyDtype(std::string_view str) {
  const std::string quoted = "'" + std::string(str) + "'";
  if (str.size() < 3 || std::string_view("<>=|").find(str[0]) == std::string_view::npos) {
    return InvalidArgumentError("malformed dtype " + quoted + " (expected NumPy's dtype.str, e.g. '<f4')");
  }
  NumpyDtype dtype;
  dtype.str = std::string(str);
  dtype.kind = str[1];
  size_t i = 2;
  size_t count = 0;
  for (; i < str.size() && str[i] >= '0' && str[i] <= '9'; ++i) {
    if (count > 1'000'000) break;  // far beyond any real dtype; stops the overflow
    count = count * 10 + static_cast<size_t>(str[i] - '0');
  }
  // Only datetime kinds carry a unit suffix ("<M8[ns]").
  const bool suffix_ok = i < str.size() && str[i] == '[' && (dtype.kind == 'M' || dtype.kind == 'm');
  if (i == 2 || count > 1'000'000 || (i < str.size() && !suffix_ok)) {
    return InvalidArgumentError("malformed dtype " + quoted + " (expected NumPy's dtype.str, e.g. '<f4')");
  }
  dtype.itemsize = dtype.kind == 'U' ? count * 4 : count;
  if (str[0] == '>' && dtype.itemsize > 1) {
    return InvalidArgumentError("big-endian dtype " + quoted + " is not supported; send little-endian ('<" +
                                std::string(str.substr(1)) + "', e.g. arr.astype('<" + std::string(str.substr(1)) +
                                "'))");
  }
  if (str[0] == '|' && dtype.itemsize > 1 && std::string_view("biuf").find(dtype.kind) != std::string_view::npos) {
    return InvalidArgumentError("dtype " + quoted + " has no byte order; expected '<' for multi-byte numbers");
  }
  return dtype;
}

bool IsNumericDtype(const NumpyDtype& dtype) {
  switch (dtype.kind) {
    case 'b': return dtype.itemsize == 1;
    case 'i':
    case 'u': return dtype.itemsize == 1 || dtype.itemsize == 2 || dtype.itemsize == 4 || dtype.itemsize == 8;
    case 'f': return dtype.itemsize == 4 || dtype.itemsize == 8;
    default: return false;
  }
}

size_t NumpyArray::element_count() const { return dtype.itemsize == 0 ? 0 : data.size() / dtype.itemsize; }

double NumpyArray::ElementAsDouble(size_t i) const {
  const char* p = data.data() + i * dtype.itemsize;
  switch (dtype.kind) {
    case 'b': return *p != 0 ? 1.0 : 0.0;
    case 'f': return dtype.itemsize == 4 ? static_cast<double>(Load<float>(p)) : Load<double>(p);
    case 'i': return static_cast<double>(LoadSigned(p, dtype.itemsize));
    default: return static_cast<double>(LoadUnsigned(p, dtype.itemsize));
  }
}

bool IsNumpyArray(const msgpack::object& obj) { return FindMsgpackKey(obj, "__ndarray__") != nullptr; }

bool IsNumpyScalar(const msgpack::object& obj) { return FindMsgpackKey(obj, "__npgeneric__") != nullptr; }

Result<NumpyArray> ReadNumpyArray(const msgpack::object& obj) {
  if (!IsTrue(FindMsgpackKey(obj, "__ndarray__"))) {
    return InvalidArgumentError("expected an ndarray (a map with __ndarray__: true); got " + DescribeMsgpack(obj));
  }
  const msgpack::object* dtype_obj = FindMsgpackKey(obj, "dtype");
  const msgpack::object* shape_obj = FindMsgpackKey(obj, "shape");
  const msgpack::object* data_obj = FindMsgpackKey(obj, "data");
  std::string_view dtype_str;
  if (dtype_obj == nullptr || !MsgpackBytes(*dtype_obj, &dtype_str)) {
    return InvalidArgumentError("ndarray without a dtype string");
  }
  if (shape_obj == nullptr || shape_obj->type != msgpack::type::ARRAY) {
    return InvalidArgumentError("ndarray without a shape array");
  }
  NumpyArray array;
  if (data_obj == nullptr || !MsgpackBytes(*data_obj, &array.data)) {
    return InvalidArgumentError("ndarray without data bytes");
  }
  SEAM_ASSIGN_OR_RETURN(array.dtype, ParseNumpyDtype(dtype_str));

  // Counted in uint64 with an overflow stop, so a hostile shape cannot wrap to a small size.
  uint64_t count = 1;
  bool overflow = false;
  for (uint32_t i = 0; i < shape_obj->via.array.size; ++i) {
    const msgpack::object& dim = shape_obj->via.array.ptr[i];
    if (dim.type != msgpack::type::POSITIVE_INTEGER ||
        dim.via.u64 > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
      return InvalidArgumentError("ndarray shape must be non-negative ints; got " + DescribeMsgpack(obj));
    }
    array.shape.push_back(static_cast<int64_t>(dim.via.u64));
    if (dim.via.u64 != 0 && count > std::numeric_limits<uint64_t>::max() / dim.via.u64) overflow = true;
    count *= dim.via.u64;
  }
  const uint64_t itemsize = array.dtype.itemsize;
  if (itemsize != 0 && count > std::numeric_limits<uint64_t>::max() / itemsize) overflow = true;
  if (overflow || count * itemsize != array.data.size()) {
    return InvalidArgumentError("ndarray " + array.dtype.str + " " + ShapeText(array.shape) + " has " +
                                std::to_string(array.data.size()) + " data bytes; it needs " +
                                (overflow ? std::string("more than 2^64") : std::to_string(count * itemsize)));
  }
  return array;
}

const msgpack::object& UnwrapNumpyScalar(const msgpack::object& obj) {
  if (IsNumpyScalar(obj)) {
    const msgpack::object* data = FindMsgpackKey(obj, "data");
    if (data != nullptr) return *data;
  }
  return obj;
}

Result<NumericScalar> ReadNumericScalar(const msgpack::object& obj) {
  NumericScalar s;
  if (IsNumpyArray(obj)) {
    SEAM_ASSIGN_OR_RETURN(NumpyArray array, ReadNumpyArray(obj));
    if (!array.shape.empty() || !IsNumericDtype(array.dtype)) {
      return InvalidArgumentError("expected a number; got " + DescribeMsgpack(obj));
    }
    s.value = array.ElementAsDouble(0);
    const char* p = array.data.data();
    switch (array.dtype.kind) {
      case 'b':
        s.kind = NumericScalar::Kind::kBool;
        s.magnitude = *p != 0 ? 1 : 0;
        break;
      case 'f': s.kind = NumericScalar::Kind::kFloat; break;
      case 'i': {
        // Read exactly, not through the double, so an int64 seed keeps every bit.
        const int64_t x = LoadSigned(p, array.dtype.itemsize);
        s.kind = NumericScalar::Kind::kInteger;
        s.negative = x < 0;
        s.magnitude = x < 0 ? 0 : static_cast<uint64_t>(x);
        break;
      }
      default:
        s.kind = NumericScalar::Kind::kInteger;
        s.magnitude = LoadUnsigned(p, array.dtype.itemsize);
        break;
    }
    return s;
  }
  const msgpack::object& v = UnwrapNumpyScalar(obj);
  switch (v.type) {
    case msgpack::type::BOOLEAN:
      s.kind = NumericScalar::Kind::kBool;
      s.value = v.via.boolean ? 1 : 0;
      s.magnitude = v.via.boolean ? 1 : 0;
      return s;
    case msgpack::type::POSITIVE_INTEGER:
      s.kind = NumericScalar::Kind::kInteger;
      s.value = static_cast<double>(v.via.u64);
      s.magnitude = v.via.u64;
      return s;
    case msgpack::type::NEGATIVE_INTEGER:
      s.kind = NumericScalar::Kind::kInteger;
      s.value = static_cast<double>(v.via.i64);
      s.negative = true;
      return s;
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      s.kind = NumericScalar::Kind::kFloat;
      s.value = v.via.f64;
      return s;
    default: return InvalidArgumentError("expected a number; got " + DescribeMsgpack(obj));
  }
}

}  // namespace seam
