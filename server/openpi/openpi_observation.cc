#include "server/openpi/openpi_observation.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>

#include "common/utf8.h"
#include "server/openpi/openpi_wire.h"

namespace seam {
namespace {

// The state Tensor's bytes are the host floats: proto Tensors are little-endian.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "Tensor data is little-endian");

constexpr const char* kImageExpectation = "expected an image, uint8 or float in [0, 1], shaped [H, W, 3] or [3, H, W]";

OpenpiKey ImageKey(std::vector<std::string> path, std::string camera, bool required) {
  OpenpiKey key;
  for (const std::string& part : path) key.name += (key.name.empty() ? "" : "/") + part;
  key.path = std::move(path);
  key.kind = OpenpiKey::Kind::kImage;
  key.camera = std::move(camera);
  key.shape = {-1, -1, 3};
  key.dtype = "|u1";
  key.required = required;
  return key;
}

OpenpiKey StateKey(std::string name, int size, int offset) {
  OpenpiKey key;
  key.name = name;
  key.path = {std::move(name)};
  key.kind = OpenpiKey::Kind::kState;
  key.shape = {size};
  key.dtype = "<f4";
  key.state_offset = offset;
  return key;
}

OpenpiKey PromptKey() {
  OpenpiKey key;
  key.name = "prompt";
  key.path = {"prompt"};
  key.kind = OpenpiKey::Kind::kPrompt;
  key.dtype = "str";
  return key;
}

std::string Join(const std::vector<std::string>& parts) {
  std::string s;
  for (const std::string& p : parts) s += (s.empty() ? "" : ", ") + p;
  return s;
}

std::string Plural(size_t n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

std::string Expected(const OpenpiKey& key) {
  switch (key.kind) {
    case OpenpiKey::Kind::kImage: return "an image, |u1 [H, W, 3]";
    case OpenpiKey::Kind::kState: return "<f4 [" + std::to_string(key.shape[0]) + "]";
    case OpenpiKey::Kind::kPrompt: return "a str";
  }
  return "";
}

Status KeyError(const OpenpiKey& key, const std::string& what) { return InvalidArgumentError(key.name + ": " + what); }

// The value under key.path in `map`; *value stays null when a step is absent. A step that
// is present but not a map (ALOHA's "images") is an error naming that step.
Status Lookup(const msgpack::object& map, const OpenpiKey& key, const msgpack::object** value) {
  *value = nullptr;
  const msgpack::object* node = &map;
  std::string walked;
  for (size_t i = 0; i < key.path.size(); ++i) {
    if (i > 0 && node->type != msgpack::type::MAP) {
      return InvalidArgumentError(walked + ": expected a map of name to image; got " + DescribeMsgpack(*node));
    }
    walked += (i > 0 ? "/" : "") + key.path[i];
    node = FindMsgpackKey(*node, key.path[i]);
    if (node == nullptr) return Status::Ok();
  }
  *value = node;
  return Status::Ok();
}

Status DecodeImage(const OpenpiKey& key, const msgpack::object& value, v1::CameraImage* out) {
  const std::string mismatch = std::string(kImageExpectation) + "; got " + DescribeMsgpack(value);
  if (!IsNumpyArray(value)) return KeyError(key, mismatch);
  Result<NumpyArray> read = ReadNumpyArray(value);
  if (!read.ok()) return read.status().WithContext(key.name);
  const NumpyArray& array = *read;
  const bool is_uint8 = array.dtype.kind == 'u' && array.dtype.itemsize == 1;
  const bool is_float = array.dtype.kind == 'f' && IsNumericDtype(array.dtype);
  if ((!is_uint8 && !is_float) || array.shape.size() != 3) return KeyError(key, mismatch);

  // HWC wins when both ends are 3 ([3, W, 3]): a 3-row image is likelier than a 3-wide one.
  const bool chw = array.shape[2] != 3 && array.shape[0] == 3;
  if (array.shape[2] != 3 && !chw) return KeyError(key, mismatch);
  const int64_t height = chw ? array.shape[1] : array.shape[0];
  const int64_t width = chw ? array.shape[2] : array.shape[1];
  if (height < 1 || width < 1) return KeyError(key, mismatch);

  const size_t pixels = static_cast<size_t>(height) * static_cast<size_t>(width);
  std::string data;
  size_t not_finite = 0;
  if (is_uint8 && !chw) {
    data.assign(array.data.data(), array.data.size());  // the common case is already the output layout
  } else {
    data.assign(pixels * 3, '\0');
    for (size_t p = 0; p < pixels; ++p) {
      for (size_t c = 0; c < 3; ++c) {
        const size_t src = chw ? c * pixels + p : p * 3 + c;
        if (is_uint8) {
          data[p * 3 + c] = array.data[src];
          continue;
        }
        const double f = array.ElementAsDouble(src);
        if (!std::isfinite(f)) {
          ++not_finite;
          continue;
        }
        // openpi's transform truncates (255 * x).astype(uint8); clamped first, where NumPy
        // would wrap values outside [0, 1].
        data[p * 3 + c] = static_cast<char>(static_cast<uint8_t>(std::clamp(f, 0.0, 1.0) * 255.0));
      }
    }
  }
  if (not_finite > 0) return KeyError(key, Plural(not_finite, "pixel value is", "pixel values are") + " not finite");

  out->set_camera(key.camera);
  v1::Tensor* tensor = out->mutable_pixels();
  tensor->set_dtype(v1::DATA_TYPE_UINT8);
  tensor->add_shape(height);
  tensor->add_shape(width);
  tensor->add_shape(3);
  tensor->set_data(std::move(data));
  return Status::Ok();
}

bool IsStateDtype(const NumpyDtype& dtype) { return dtype.kind != 'b' && IsNumericDtype(dtype); }

// Writes the key's shape[0] values, as doubles, to `values`.
Status ReadStateValues(const OpenpiKey& key, const msgpack::object& value, std::vector<double>* values) {
  const size_t n = static_cast<size_t>(key.shape[0]);
  const std::string mismatch = "expected " + Plural(n, "number", "numbers") + " (an ndarray [" + std::to_string(n) +
                               "] of a float or int dtype, or a list); got " + DescribeMsgpack(value);
  values->clear();
  if (IsNumpyArray(value)) {
    Result<NumpyArray> read = ReadNumpyArray(value);
    if (!read.ok()) return read.status().WithContext(key.name);
    const NumpyArray& array = *read;
    const bool shape_ok =
        (array.shape.size() == 1 && static_cast<size_t>(array.shape[0]) == n) || (array.shape.empty() && n == 1);
    if (!IsStateDtype(array.dtype) || !shape_ok) return KeyError(key, mismatch);
    for (size_t i = 0; i < n; ++i) values->push_back(array.ElementAsDouble(i));
    return Status::Ok();
  }
  auto number = [](const msgpack::object& obj, double* out) {
    Result<NumericScalar> s = ReadNumericScalar(obj);
    if (!s.ok() || s->kind == NumericScalar::Kind::kBool) return false;
    *out = s->value;
    return true;
  };
  double v = 0;
  if (value.type == msgpack::type::ARRAY) {
    if (value.via.array.size != n) return KeyError(key, mismatch);
    for (size_t i = 0; i < n; ++i) {
      if (!number(value.via.array.ptr[i], &v)) return KeyError(key, mismatch);
      values->push_back(v);
    }
    return Status::Ok();
  }
  // openpi's DROID transform lifts a scalar gripper position to [1]; so does this.
  if (n == 1 && number(value, &v)) {
    values->push_back(v);
    return Status::Ok();
  }
  return KeyError(key, mismatch);
}

Status DecodeState(const OpenpiKey& key, const msgpack::object& value, std::vector<float>* state) {
  std::vector<double> values;
  SEAM_RETURN_IF_ERROR(ReadStateValues(key, value, &values));
  size_t not_finite = 0;
  size_t too_large = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    if (!std::isfinite(v)) {
      ++not_finite;
    } else if (std::fabs(v) > static_cast<double>(std::numeric_limits<float>::max())) {
      ++too_large;  // converting it would be undefined behaviour, not just inf
    } else {
      (*state)[static_cast<size_t>(key.state_offset) + i] = static_cast<float>(v);
    }
  }
  if (not_finite > 0) return KeyError(key, Plural(not_finite, "value is", "values are") + " not finite");
  if (too_large > 0) return KeyError(key, Plural(too_large, "value is", "values are") + " too large for float32");
  return Status::Ok();
}

// A str, or bytes that must hold UTF-8; NumPy str scalars unwrap to their str.
Status ReadText(const std::string& name, const msgpack::object& value, std::string* out) {
  const msgpack::object& v = UnwrapNumpyScalar(value);
  std::string_view text;
  if (IsNumpyArray(v) || !MsgpackBytes(v, &text)) {
    return InvalidArgumentError(name + ": expected a str (or UTF-8 bytes); got " + DescribeMsgpack(value));
  }
  if (std::optional<size_t> bad = FirstInvalidUtf8(text)) {
    return InvalidArgumentError(name + ": not valid UTF-8 (at byte " + std::to_string(*bad) + ")");
  }
  out->assign(text.data(), text.size());
  return Status::Ok();
}

constexpr const char* kSeamKeys[] = {"seam/executed", "seam/method", "seam/reset", "seam/seed"};

Status DecodeSeamKeys(const msgpack::object& map, OpenpiSeamKeys* out) {
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    std::string_view name;
    if (!MsgpackBytes(map.via.map.ptr[i].key, &name) || name.substr(0, 5) != "seam/") continue;
    if (std::none_of(std::begin(kSeamKeys), std::end(kSeamKeys), [&](const char* k) { return name == k; })) {
      return InvalidArgumentError(std::string(name) + ": unknown SEAM key (known: seam/executed, seam/method, " +
                                  "seam/reset, seam/seed)");
    }
  }
  auto present = [&map](const char* name) {
    const msgpack::object* v = FindMsgpackKey(map, name);
    return v != nullptr && v->type != msgpack::type::NIL ? v : nullptr;
  };
  using Kind = NumericScalar::Kind;
  if (const msgpack::object* v = present("seam/executed")) {
    Result<NumericScalar> s = ReadNumericScalar(*v);
    if (!s.ok() || s->kind != Kind::kInteger || s->negative ||
        s->magnitude > static_cast<uint64_t>(std::numeric_limits<int>::max())) {
      return InvalidArgumentError("seam/executed: expected an int >= 0 (actions executed of the last chunk); got " +
                                  DescribeMsgpack(*v));
    }
    out->executed = static_cast<int>(s->magnitude);
  }
  if (const msgpack::object* v = present("seam/method")) {
    std::string method;
    SEAM_RETURN_IF_ERROR(ReadText("seam/method", *v, &method));
    out->method = std::move(method);
  }
  if (const msgpack::object* v = present("seam/reset")) {
    Result<NumericScalar> s = ReadNumericScalar(*v);
    const bool ok =
        s.ok() && (s->kind == Kind::kBool || (s->kind == Kind::kInteger && !s->negative && s->magnitude <= 1));
    if (!ok) return InvalidArgumentError("seam/reset: expected a bool (or 0 / 1); got " + DescribeMsgpack(*v));
    out->reset = s->magnitude == 1;
  }
  if (const msgpack::object* v = present("seam/seed")) {
    Result<NumericScalar> s = ReadNumericScalar(*v);
    if (!s.ok() || s->kind != Kind::kInteger || s->negative) {
      return InvalidArgumentError("seam/seed: expected an int >= 0; got " + DescribeMsgpack(*v));
    }
    out->seed = s->magnitude;
  }
  return Status::Ok();
}

}  // namespace

Result<OpenpiProfile> ParseOpenpiProfile(std::string_view name) {
  if (name.empty() || name == "generic") return OpenpiProfile::kGeneric;
  if (name == "libero") return OpenpiProfile::kLibero;
  if (name == "droid") return OpenpiProfile::kDroid;
  if (name == "aloha") return OpenpiProfile::kAloha;
  return InvalidArgumentError("unknown openpi profile '" + std::string(name) +
                              "' (known: generic, libero, droid, aloha)");
}

const char* OpenpiProfileName(OpenpiProfile profile) {
  switch (profile) {
    case OpenpiProfile::kGeneric: return "generic";
    case OpenpiProfile::kLibero: return "libero";
    case OpenpiProfile::kDroid: return "droid";
    case OpenpiProfile::kAloha: return "aloha";
  }
  return "unknown";
}

Result<OpenpiObservationSpec> OpenpiObservationSpec::Create(OpenpiProfile profile,
                                                            const std::vector<std::string>& cameras, int state_dim) {
  const std::string profile_text = std::string("openpi profile '") + OpenpiProfileName(profile) + "'";
  if (state_dim <= 0)
    return InvalidArgumentError(profile_text + ": state_dim must be positive; got " + std::to_string(state_dim));
  std::set<std::string> seen;
  for (const std::string& camera : cameras) {
    if (camera.empty() || !seen.insert(camera).second) {
      return InvalidArgumentError(profile_text + ": bundle camera names must be non-empty and unique; got [" +
                                  Join(cameras) + "]");
    }
  }

  // The profile's image paths fill the bundle's cameras in order; its state keys and their sizes.
  std::vector<std::vector<std::string>> images;
  std::vector<std::pair<std::string, int>> states;
  switch (profile) {
    case OpenpiProfile::kGeneric: states = {{"observation/state", state_dim}}; break;
    case OpenpiProfile::kLibero:
      images = {{"observation/image"}, {"observation/wrist_image"}};
      states = {{"observation/state", 8}};
      break;
    case OpenpiProfile::kDroid:
      images = {{"observation/exterior_image_1_left"}, {"observation/wrist_image_left"}};
      states = {{"observation/joint_position", 7}, {"observation/gripper_position", 1}};
      break;
    case OpenpiProfile::kAloha:
      images = {{"images", "cam_high"}, {"images", "cam_left_wrist"}, {"images", "cam_right_wrist"}};
      states = {{"state", 14}};
      break;
  }

  std::vector<OpenpiKey> keys;
  if (profile == OpenpiProfile::kGeneric) {
    for (const std::string& camera : cameras) keys.push_back(ImageKey({"observation/" + camera}, camera, false));
  } else {
    if (cameras.size() < images.size()) {
      std::vector<std::string> names;
      names.reserve(images.size());
      for (const auto& path : images) names.push_back(ImageKey(path, "", true).name);
      return InvalidArgumentError(profile_text + " fills " + std::to_string(images.size()) + " cameras (" +
                                  Join(names) + "); this bundle has " + std::to_string(cameras.size()) + " (" +
                                  Join(cameras) + ")");
    }
    for (size_t i = 0; i < images.size(); ++i) keys.push_back(ImageKey(images[i], cameras[i], true));
    if (profile == OpenpiProfile::kAloha) keys.push_back(ImageKey({"images", "cam_low"}, "", false));
  }

  int offset = 0;
  std::vector<std::string> state_names;
  for (const auto& [name, size] : states) {
    keys.push_back(StateKey(name, size, offset));
    state_names.push_back(name + " [" + std::to_string(size) + "]");
    offset += size;
  }
  if (offset != state_dim) {
    return InvalidArgumentError(profile_text + " sends a state of " + std::to_string(offset) + " values (" +
                                Join(state_names) + "); this bundle's state_dim is " + std::to_string(state_dim));
  }
  keys.push_back(PromptKey());
  return OpenpiObservationSpec(profile, state_dim, std::move(keys));
}

Result<OpenpiDecoded> OpenpiObservationSpec::Decode(const msgpack::object& map) const {
  if (map.type != msgpack::type::MAP) {
    return InvalidArgumentError("the observation is not a msgpack map (got " + DescribeMsgpack(map) + ")");
  }
  OpenpiDecoded decoded;
  v1::Observation& obs = decoded.observation;
  std::vector<float> state(static_cast<size_t>(state_dim_), 0.0f);
  for (const OpenpiKey& key : keys_) {
    if (key.kind == OpenpiKey::Kind::kImage && key.camera.empty()) continue;  // accepted, unused
    const msgpack::object* value = nullptr;
    SEAM_RETURN_IF_ERROR(Lookup(map, key, &value));
    if (value == nullptr) {
      if (key.required) return KeyError(key, "missing (this bundle expects " + Expected(key) + ")");
      continue;
    }
    switch (key.kind) {
      case OpenpiKey::Kind::kImage: SEAM_RETURN_IF_ERROR(DecodeImage(key, *value, obs.add_images())); break;
      case OpenpiKey::Kind::kState: SEAM_RETURN_IF_ERROR(DecodeState(key, *value, &state)); break;
      case OpenpiKey::Kind::kPrompt: SEAM_RETURN_IF_ERROR(ReadText(key.name, *value, obs.mutable_prompt())); break;
    }
  }
  v1::Tensor* tensor = obs.mutable_state();
  tensor->set_dtype(v1::DATA_TYPE_FLOAT32);
  tensor->add_shape(state_dim_);
  tensor->set_data(reinterpret_cast<const char*>(state.data()), state.size() * sizeof(float));
  SEAM_RETURN_IF_ERROR(DecodeSeamKeys(map, &decoded.seam));
  return decoded;
}

Result<OpenpiDecodedFrame> OpenpiObservationSpec::DecodeFrame(const msgpack::object& root, int max_batch) const {
  OpenpiDecodedFrame frame;
  SEAM_ASSIGN_OR_RETURN(std::optional<std::vector<const msgpack::object*>> rows, OpenpiBatchRows(root));
  if (!rows) {
    SEAM_ASSIGN_OR_RETURN(OpenpiDecoded decoded, Decode(root));
    frame.rows.push_back(std::move(decoded));
    return frame;
  }
  if (rows->size() > static_cast<size_t>(max_batch)) {
    return InvalidArgumentError("batch: " + std::to_string(rows->size()) + " observations, more than this server's " +
                                "--openpi-max-batch " + std::to_string(max_batch));
  }
  frame.batched = true;
  frame.rows.reserve(rows->size());
  for (size_t i = 0; i < rows->size(); ++i) {
    Result<OpenpiDecoded> decoded = Decode(*(*rows)[i]);
    if (!decoded.ok()) return decoded.status().WithContext("batch[" + std::to_string(i) + "]");
    frame.rows.push_back(std::move(decoded).value());
  }
  return frame;
}

}  // namespace seam
