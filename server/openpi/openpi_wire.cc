#include "server/openpi/openpi_wire.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>
#include <utility>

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

// ---------------------------------------------------------------------------------------
// Writing

void PackMsgpackStr(MsgpackPacker& p, std::string_view s) {
  p.pack_str(static_cast<uint32_t>(s.size()));
  p.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

void PackMsgpackBin(MsgpackPacker& p, std::string_view s) {
  p.pack_bin(static_cast<uint32_t>(s.size()));
  p.pack_bin_body(s.data(), static_cast<uint32_t>(s.size()));
}

void PackNumpyArray(MsgpackPacker& p, std::string_view dtype, const std::vector<int64_t>& shape,
                    std::string_view data) {
  p.pack_map(4);
  PackMsgpackBin(p, "__ndarray__");
  p.pack_true();
  PackMsgpackBin(p, "data");
  PackMsgpackBin(p, data);
  PackMsgpackBin(p, "dtype");
  PackMsgpackStr(p, dtype);
  PackMsgpackBin(p, "shape");
  p.pack_array(static_cast<uint32_t>(shape.size()));
  for (int64_t d : shape) p.pack_int64(d);
}

void PackOpenpiBatchHead(MsgpackPacker& p, uint32_t rows) {
  p.pack_map(1);
  PackMsgpackStr(p, "batch");
  p.pack_array(rows);
}

// ---------------------------------------------------------------------------------------
// Frames

namespace {

const msgpack::unpack_limit kUnpackLimit(/*array=*/1 << 16, /*map=*/1 << 12, /*str=*/1 << 20, /*bin=*/0xffffffff,
                                         /*ext=*/0, /*depth=*/16);

void PackBool(MsgpackPacker& p, bool v) {
  if (v) {
    p.pack_true();
  } else {
    p.pack_false();
  }
}

bool Integer(const msgpack::object& o, int64_t* out) {
  if (o.type == msgpack::type::POSITIVE_INTEGER && o.via.u64 <= static_cast<uint64_t>(INT64_MAX)) {
    *out = static_cast<int64_t>(o.via.u64);
    return true;
  }
  if (o.type == msgpack::type::NEGATIVE_INTEGER) {
    *out = o.via.i64;
    return true;
  }
  return false;
}

bool Number(const msgpack::object& o, double* out) {
  int64_t i = 0;
  if (Integer(o, &i)) {
    *out = static_cast<double>(i);
    return true;
  }
  if (o.type == msgpack::type::FLOAT32 || o.type == msgpack::type::FLOAT64) {
    *out = o.via.f64;
    return true;
  }
  return false;
}

// The value under `key`, or nullptr when absent or nil (a key a server leaves out).
const msgpack::object* Optional(const msgpack::object& map, std::string_view key) {
  const msgpack::object* v = FindMsgpackKey(map, key);
  return v != nullptr && v->type != msgpack::type::NIL ? v : nullptr;
}

Status WrongType(std::string_view what, std::string_view key, std::string_view expected, const msgpack::object& v) {
  return InternalError(std::string(what) + " \"" + std::string(key) + "\": expected " + std::string(expected) +
                       ", got " + DescribeMsgpack(v));
}

Status ReadText(const msgpack::object& map, std::string_view key, std::string* out, std::string_view what) {
  const msgpack::object* v = Optional(map, key);
  if (v == nullptr) return Status::Ok();
  std::string_view text;
  if (!MsgpackBytes(*v, &text)) return WrongType(what, key, "a string", *v);
  out->assign(text);
  return Status::Ok();
}

template <typename T>
Status ReadInteger(const msgpack::object& value, std::string_view key, T* out, std::string_view what) {
  int64_t i = 0;
  if (!Integer(value, &i)) return WrongType(what, key, "an integer", value);
  // Every T here fits int64 except uint64_t, whose values above INT64_MAX no server sends.
  const bool fits = std::is_signed_v<T> ? i >= static_cast<int64_t>(std::numeric_limits<T>::min()) &&
                                              i <= static_cast<int64_t>(std::numeric_limits<T>::max())
                                        : i >= 0 && static_cast<uint64_t>(i) <= std::numeric_limits<T>::max();
  if (!fits) {
    return WrongType(what, key, "an integer", value);
  }
  *out = static_cast<T>(i);
  return Status::Ok();
}

template <typename T>
Status ReadIntegerKey(const msgpack::object& map, std::string_view key, T* out, std::string_view what) {
  const msgpack::object* v = Optional(map, key);
  return v == nullptr ? Status::Ok() : ReadInteger(*v, key, out, what);
}

Status ReadNumber(const msgpack::object& map, std::string_view key, double* out, std::string_view what) {
  const msgpack::object* v = Optional(map, key);
  if (v == nullptr) return Status::Ok();
  if (!Number(*v, out)) return WrongType(what, key, "a number", *v);
  return Status::Ok();
}

void PackSeamReport(MsgpackPacker& p, const OpenpiSeamReport& s) {
  p.pack_map(6);
  PackMsgpackStr(p, "requested");
  PackMsgpackStr(p, s.requested);
  PackMsgpackStr(p, "applied");
  PackMsgpackStr(p, s.applied);
  PackMsgpackStr(p, "skipped_reason");
  PackMsgpackStr(p, s.skipped_reason);
  PackMsgpackStr(p, "lambda");
  p.pack_double(s.lambda);
  PackMsgpackStr(p, "window");
  p.pack(s.window);
  PackMsgpackStr(p, "episode");
  PackMsgpackStr(p, s.episode);
}

Status ReadSeamReport(const msgpack::object& o, OpenpiSeamReport* out) {
  constexpr std::string_view kWhat = "openpi result seam";
  if (o.type != msgpack::type::MAP)
    return InternalError("openpi result \"seam\": not a map (" + DescribeMsgpack(o) + ")");
  SEAM_RETURN_IF_ERROR(ReadText(o, "requested", &out->requested, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(o, "applied", &out->applied, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(o, "skipped_reason", &out->skipped_reason, kWhat));
  SEAM_RETURN_IF_ERROR(ReadNumber(o, "lambda", &out->lambda, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(o, "window", &out->window, kWhat));
  return ReadText(o, "episode", &out->episode, kWhat);
}

// A batched result's per-row value: a list of exactly `rows` entries.
Status RowList(const msgpack::object& v, std::string_view key, size_t rows) {
  if (v.type != msgpack::type::ARRAY || v.via.array.size != rows) {
    return InternalError("openpi result \"" + std::string(key) + "\": expected a list of " + std::to_string(rows) +
                         " (one per row), got " + DescribeMsgpack(v));
  }
  return Status::Ok();
}

}  // namespace

Result<msgpack::object_handle> UnpackOpenpiFrame(std::string_view frame) {
  msgpack::object_handle handle;
  try {
    handle = msgpack::unpack(frame.data(), frame.size(), nullptr, nullptr, kUnpackLimit);
  } catch (const std::exception& e) {
    return InvalidArgumentError(std::string("the message is not msgpack (") + e.what() + ")");
  }
  if (handle.get().type != msgpack::type::MAP) {
    return InvalidArgumentError("the message is not a msgpack map (got " + DescribeMsgpack(handle.get()) + ")");
  }
  return handle;
}

Result<std::optional<std::vector<const msgpack::object*>>> OpenpiBatchRows(const msgpack::object& root) {
  using Rows = std::optional<std::vector<const msgpack::object*>>;
  // openpi's rule: exactly the one key "batch"; a map with other keys too is one observation.
  if (root.type != msgpack::type::MAP || root.via.map.size != 1) return Rows();
  const msgpack::object* batch = FindMsgpackKey(root, "batch");
  if (batch == nullptr) return Rows();
  if (batch->type != msgpack::type::ARRAY) {
    return InvalidArgumentError("batch: expected a list of observation maps; got " + DescribeMsgpack(*batch));
  }
  if (batch->via.array.size == 0) return InvalidArgumentError("batch: empty (send at least one observation)");
  std::vector<const msgpack::object*> rows;
  rows.reserve(batch->via.array.size);
  for (uint32_t i = 0; i < batch->via.array.size; ++i) {
    const msgpack::object& row = batch->via.array.ptr[i];
    if (row.type != msgpack::type::MAP) {
      return InvalidArgumentError("batch[" + std::to_string(i) + "]: expected an observation map; got " +
                                  DescribeMsgpack(row));
    }
    rows.push_back(&row);
  }
  return Rows(std::move(rows));
}

std::string EncodeOpenpiMetadataFrame(const OpenpiMetadataFrame& m) {
  msgpack::sbuffer buffer;
  MsgpackPacker p(&buffer);
  p.pack_map(14);
  PackMsgpackStr(p, "model_name");
  PackMsgpackStr(p, m.model_name);
  PackMsgpackStr(p, "model_version");
  PackMsgpackStr(p, m.model_version);
  PackMsgpackStr(p, "horizon");
  p.pack(m.horizon);
  PackMsgpackStr(p, "action_dim");
  p.pack(m.action_dim);
  PackMsgpackStr(p, "execute_steps");
  p.pack(m.execute_steps);
  PackMsgpackStr(p, "num_steps");
  p.pack(m.num_steps);
  PackMsgpackStr(p, "methods");
  p.pack_array(static_cast<uint32_t>(m.methods.size()));
  for (const std::string& name : m.methods) PackMsgpackStr(p, name);
  PackMsgpackStr(p, "default_method");
  PackMsgpackStr(p, m.default_method);
  PackMsgpackStr(p, "robot_profile");
  PackMsgpackStr(p, m.robot_profile);
  PackMsgpackStr(p, "observation_keys");
  p.pack_map(static_cast<uint32_t>(m.observation_keys.size()));
  for (const OpenpiKeyInfo& key : m.observation_keys) {
    PackMsgpackStr(p, key.name);
    p.pack_map(3);
    PackMsgpackStr(p, "shape");
    p.pack_array(static_cast<uint32_t>(key.shape.size()));
    for (int64_t d : key.shape) p.pack(d);
    PackMsgpackStr(p, "dtype");
    PackMsgpackStr(p, key.dtype);
    PackMsgpackStr(p, "required");
    PackBool(p, key.required);
  }
  PackMsgpackStr(p, "max_batch");
  p.pack(m.max_batch);
  const OpenpiSeamDefaults& d = m.seam_defaults;
  PackMsgpackStr(p, "seam_defaults");
  p.pack_map(9);
  PackMsgpackStr(p, "lambda");
  p.pack_double(d.lambda);
  PackMsgpackStr(p, "window");
  p.pack(d.window);
  PackMsgpackStr(p, "dims");
  PackMsgpackStr(p, d.dims);
  PackMsgpackStr(p, "start");
  p.pack(d.window_start);
  PackMsgpackStr(p, "profile");
  PackMsgpackStr(p, d.row_profile);
  PackMsgpackStr(p, "taper");
  p.pack_double(d.taper);
  PackMsgpackStr(p, "schedule");
  PackMsgpackStr(p, d.schedule);
  PackMsgpackStr(p, "late_steps");
  p.pack(d.late_steps);
  PackMsgpackStr(p, "gate");
  p.pack_double(d.gate);
  PackMsgpackStr(p, "server");
  PackMsgpackStr(p, m.server);
  PackMsgpackStr(p, "protocol");
  PackMsgpackStr(p, m.protocol);
  return std::string(buffer.data(), buffer.size());
}

Result<OpenpiMetadataFrame> DecodeOpenpiMetadataFrame(std::string_view frame) {
  constexpr std::string_view kWhat = "openpi metadata";
  Result<msgpack::object_handle> handle = UnpackOpenpiFrame(frame);
  if (!handle.ok()) return InternalError("openpi metadata: " + handle.status().message());
  const msgpack::object& root = handle->get();
  OpenpiMetadataFrame m;
  SEAM_RETURN_IF_ERROR(ReadText(root, "model_name", &m.model_name, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(root, "model_version", &m.model_version, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(root, "horizon", &m.horizon, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(root, "action_dim", &m.action_dim, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(root, "execute_steps", &m.execute_steps, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(root, "num_steps", &m.num_steps, kWhat));
  SEAM_RETURN_IF_ERROR(ReadIntegerKey(root, "max_batch", &m.max_batch, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(root, "default_method", &m.default_method, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(root, "robot_profile", &m.robot_profile, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(root, "server", &m.server, kWhat));
  SEAM_RETURN_IF_ERROR(ReadText(root, "protocol", &m.protocol, kWhat));
  if (const msgpack::object* seam = Optional(root, "seam_defaults")) {
    if (seam->type != msgpack::type::MAP) return WrongType(kWhat, "seam_defaults", "a map", *seam);
    constexpr std::string_view kSeam = "openpi metadata seam_defaults";
    OpenpiSeamDefaults& d = m.seam_defaults;
    SEAM_RETURN_IF_ERROR(ReadNumber(*seam, "lambda", &d.lambda, kSeam));
    SEAM_RETURN_IF_ERROR(ReadIntegerKey(*seam, "window", &d.window, kSeam));
    SEAM_RETURN_IF_ERROR(ReadText(*seam, "dims", &d.dims, kSeam));
    SEAM_RETURN_IF_ERROR(ReadIntegerKey(*seam, "start", &d.window_start, kSeam));
    SEAM_RETURN_IF_ERROR(ReadText(*seam, "profile", &d.row_profile, kSeam));
    SEAM_RETURN_IF_ERROR(ReadNumber(*seam, "taper", &d.taper, kSeam));
    SEAM_RETURN_IF_ERROR(ReadText(*seam, "schedule", &d.schedule, kSeam));
    SEAM_RETURN_IF_ERROR(ReadIntegerKey(*seam, "late_steps", &d.late_steps, kSeam));
    SEAM_RETURN_IF_ERROR(ReadNumber(*seam, "gate", &d.gate, kSeam));
  }
  if (const msgpack::object* methods = Optional(root, "methods")) {
    if (methods->type != msgpack::type::ARRAY) return WrongType(kWhat, "methods", "a list", *methods);
    for (uint32_t i = 0; i < methods->via.array.size; ++i) {
      std::string_view name;
      if (!MsgpackBytes(methods->via.array.ptr[i], &name)) {
        return WrongType(kWhat, "methods", "a list of strings", *methods);
      }
      m.methods.emplace_back(name);
    }
  }
  if (const msgpack::object* keys = Optional(root, "observation_keys")) {
    if (keys->type != msgpack::type::MAP) return WrongType(kWhat, "observation_keys", "a map", *keys);
    constexpr std::string_view kKey = "openpi metadata observation_keys";
    for (uint32_t i = 0; i < keys->via.map.size; ++i) {
      const msgpack::object_kv& kv = keys->via.map.ptr[i];
      OpenpiKeyInfo key;
      std::string_view name;
      if (!MsgpackBytes(kv.key, &name) || kv.val.type != msgpack::type::MAP) {
        return WrongType(kWhat, "observation_keys", "a map of name to {shape, dtype, required}", *keys);
      }
      key.name.assign(name);
      SEAM_RETURN_IF_ERROR(ReadText(kv.val, "dtype", &key.dtype, kKey));
      if (const msgpack::object* required = Optional(kv.val, "required")) {
        if (required->type != msgpack::type::BOOLEAN) return WrongType(kKey, "required", "a bool", *required);
        key.required = required->via.boolean;
      }
      if (const msgpack::object* shape = Optional(kv.val, "shape")) {
        if (shape->type != msgpack::type::ARRAY) return WrongType(kKey, "shape", "a list of ints", *shape);
        for (uint32_t d = 0; d < shape->via.array.size; ++d) {
          int64_t dim = 0;
          if (!Integer(shape->via.array.ptr[d], &dim)) return WrongType(kKey, "shape", "a list of ints", *shape);
          key.shape.push_back(dim);
        }
      }
      m.observation_keys.push_back(std::move(key));
    }
  }
  return m;
}

std::string EncodeOpenpiResultFrame(const OpenpiResultFrame& f) {
  msgpack::sbuffer buffer;
  MsgpackPacker p(&buffer);
  p.pack_map(4);
  PackMsgpackStr(p, "actions");
  PackNumpyArray(p, "<f4", f.action_shape, f.actions);
  PackMsgpackStr(p, "server_timing");
  p.pack_map(f.prev_total_ms ? 3 : 2);
  PackMsgpackStr(p, "infer_ms");
  p.pack_double(f.infer_ms);
  if (f.prev_total_ms) {
    PackMsgpackStr(p, "prev_total_ms");
    p.pack_double(*f.prev_total_ms);
  }
  // Per row: a value for a single observation, a list of B for a batch.
  auto per_row = [&](const auto& write) {
    if (!f.batched) {
      write(f.rows.empty() ? OpenpiResultRow{} : f.rows.front());
      return;
    }
    p.pack_array(static_cast<uint32_t>(f.rows.size()));
    for (const OpenpiResultRow& row : f.rows) write(row);
  };
  PackMsgpackStr(p, "model_batch");
  per_row([&](const OpenpiResultRow& row) { p.pack(row.model_batch); });
  PackMsgpackStr(p, "chunk_id");
  per_row([&](const OpenpiResultRow& row) { p.pack(row.chunk_id); });
  PackMsgpackStr(p, "seam");
  per_row([&](const OpenpiResultRow& row) { PackSeamReport(p, row.seam); });
  return std::string(buffer.data(), buffer.size());
}

Result<OpenpiResultFrame> DecodeOpenpiResultFrame(std::string_view frame) {
  constexpr std::string_view kWhat = "openpi result";
  Result<msgpack::object_handle> handle = UnpackOpenpiFrame(frame);
  if (!handle.ok()) return InternalError("openpi result: " + handle.status().message());
  const msgpack::object& root = handle->get();
  OpenpiResultFrame f;

  const msgpack::object* actions = FindMsgpackKey(root, "actions");
  if (actions == nullptr) return InternalError("openpi result: no \"actions\"");
  Result<NumpyArray> array = ReadNumpyArray(*actions);
  if (!array.ok()) return InternalError("openpi result \"actions\": " + array.status().message());
  if (array->dtype.str != "<f4") {
    return InternalError("openpi result \"actions\": dtype " + array->dtype.str + ", expected <f4");
  }
  if (array->shape.size() != 2 && array->shape.size() != 3) {
    return InternalError("openpi result \"actions\": shape " + DescribeMsgpack(*actions) +
                         " is neither [H, D] nor [B, H, D]");
  }
  f.batched = array->shape.size() == 3;
  f.action_shape = array->shape;
  f.actions.assign(array->data);
  const size_t rows = f.batched ? static_cast<size_t>(array->shape[0]) : 1;
  f.rows.resize(rows);

  // Reads the per-row value under `key` of `map`: the value itself (single), or a list of B.
  auto per_row = [&](const msgpack::object& map, std::string_view key, const auto& read) -> Status {
    const msgpack::object* v = Optional(map, key);
    if (v == nullptr) return Status::Ok();
    if (!f.batched) return read(*v, f.rows.front());
    SEAM_RETURN_IF_ERROR(RowList(*v, key, rows));
    for (size_t i = 0; i < rows; ++i) SEAM_RETURN_IF_ERROR(read(v->via.array.ptr[i], f.rows[i]));
    return Status::Ok();
  };
  SEAM_RETURN_IF_ERROR(per_row(root, "chunk_id", [&](const msgpack::object& v, OpenpiResultRow& row) {
    return ReadInteger(v, "chunk_id", &row.chunk_id, kWhat);
  }));
  SEAM_RETURN_IF_ERROR(per_row(
      root, "seam", [&](const msgpack::object& v, OpenpiResultRow& row) { return ReadSeamReport(v, &row.seam); }));
  if (const msgpack::object* timing = Optional(root, "server_timing")) {
    constexpr std::string_view kTiming = "openpi result server_timing";
    if (timing->type != msgpack::type::MAP) return WrongType(kWhat, "server_timing", "a map", *timing);
    SEAM_RETURN_IF_ERROR(ReadNumber(*timing, "infer_ms", &f.infer_ms, kTiming));
    if (!std::isfinite(f.infer_ms) || f.infer_ms < 0) return InternalError("openpi result: infer_ms is not a duration");
    if (const msgpack::object* prev = Optional(*timing, "prev_total_ms")) {
      double ms = 0;
      if (!Number(*prev, &ms)) return WrongType(kTiming, "prev_total_ms", "a number", *prev);
      f.prev_total_ms = ms;
    }
    SEAM_RETURN_IF_ERROR(per_row(*timing, "model_batch", [&](const msgpack::object& v, OpenpiResultRow& row) {
      return ReadInteger(v, "model_batch", &row.model_batch, kTiming);
    }));
  }
  return f;
}

}  // namespace seam
