#include "client/seam_cli/cli_json.h"

#include <cctype>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <vector>

#include <google/protobuf/util/json_util.h>

#include "proto/guidance_methods.h"
#include "client/client_lib/tensor_codec.h"

namespace seam {
namespace {

// The methods `seam-cli infer --method` offers: its flags set SEAM's parameters, not RTC's or
// BID's (names from proto/guidance_methods.h).
constexpr seam::v1::GuidanceMethod kCliMethods[] = {seam::v1::GUIDANCE_METHOD_NONE, seam::v1::GUIDANCE_METHOD_SEAM,
                                                    seam::v1::GUIDANCE_METHOD_SEAM_PAPER};

using nlohmann::json;

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

int Base64Value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

Status CheckKeys(const json& object, const std::set<std::string>& allowed, const std::string& field) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (allowed.count(it.key()) == 0) {
      std::string names;
      for (const std::string& a : allowed) names += (names.empty() ? "" : ", ") + a;
      return InvalidArgumentError(field + ": unknown key '" + it.key() + "' (expected " + names + ")");
    }
  }
  return Status::Ok();
}

Result<std::vector<float>> NumberArray(const json& value, const std::string& field) {
  if (!value.is_array()) return InvalidArgumentError(field + ": expected an array of numbers");
  std::vector<float> out;
  out.reserve(value.size());
  for (size_t i = 0; i < value.size(); ++i) {
    if (!value[i].is_number()) {
      return InvalidArgumentError(field + "[" + std::to_string(i) + "]: expected a number, got " + value[i].dump());
    }
    out.push_back(value[i].get<float>());
  }
  return out;
}

Result<int64_t> PositiveInteger(const json& object, const std::string& key, const std::string& field) {
  if (!object.contains(key)) return InvalidArgumentError(field + "." + key + ": missing");
  const json& value = object.at(key);
  if (!value.is_number_integer() || value.get<int64_t>() <= 0) {
    return InvalidArgumentError(field + "." + key + ": expected a positive integer, got " + value.dump());
  }
  return value.get<int64_t>();
}

bool LooksLikePngOrJpeg(const std::string& bytes) {
  static const std::string kPng = "\x89PNG\r\n\x1a\n";
  static const std::string kJpeg = "\xff\xd8\xff";
  return bytes.compare(0, kPng.size(), kPng) == 0 || bytes.compare(0, kJpeg.size(), kJpeg) == 0;
}

Result<seam::v1::CameraImage> ImageFromJson(const json& value, const std::string& field, const std::string& base_dir) {
  if (!value.is_object()) return InvalidArgumentError(field + ": expected an object");
  seam::v1::CameraImage image;
  if (!value.contains("camera") || !value.at("camera").is_string()) {
    return InvalidArgumentError(field + ".camera: expected a camera name (a string)");
  }
  image.set_camera(value.at("camera").get<std::string>());
  const bool has_file = value.contains("file");
  const bool has_pixels = value.contains("rgb_base64");
  if (has_file == has_pixels) {
    return InvalidArgumentError(field +
                                ": give exactly one of \"file\" (PNG/JPEG) or "
                                "\"rgb_base64\" (with width and height)");
  }
  if (has_file) {
    static const std::set<std::string> kFileKeys = {"camera", "file"};
    SEAM_RETURN_IF_ERROR(CheckKeys(value, kFileKeys, field));
    if (!value.at("file").is_string()) {
      return InvalidArgumentError(field + ".file: expected a path (a string)");
    }
    std::filesystem::path path(value.at("file").get<std::string>());
    if (path.is_relative() && !base_dir.empty()) path = std::filesystem::path(base_dir) / path;
    Result<std::string> bytes = ReadFileBytes(path.string());
    if (!bytes.ok()) return bytes.status().WithContext(field + ".file");
    if (!LooksLikePngOrJpeg(*bytes)) {
      return InvalidArgumentError(field + ".file '" + path.string() + "': not a PNG or JPEG file");
    }
    image.set_encoded(std::move(bytes).value());
    return image;
  }
  static const std::set<std::string> kPixelKeys = {"camera", "width", "height", "rgb_base64"};
  SEAM_RETURN_IF_ERROR(CheckKeys(value, kPixelKeys, field));
  SEAM_ASSIGN_OR_RETURN(const int64_t width, PositiveInteger(value, "width", field));
  SEAM_ASSIGN_OR_RETURN(const int64_t height, PositiveInteger(value, "height", field));
  if (!value.at("rgb_base64").is_string()) {
    return InvalidArgumentError(field + ".rgb_base64: expected a base64 string");
  }
  SEAM_ASSIGN_OR_RETURN(const std::string raw,
                        Base64Decode(value.at("rgb_base64").get<std::string>(), field + ".rgb_base64"));
  SEAM_ASSIGN_OR_RETURN(*image.mutable_pixels(), MakeImageTensor(std::vector<uint8_t>(raw.begin(), raw.end()), height,
                                                                 width, field + ".rgb_base64"));
  return image;
}

}  // namespace

Result<std::string> Base64Decode(std::string_view text, std::string_view field) {
  std::string out;
  out.reserve(text.size() / 4 * 3);
  uint32_t bits = 0;
  int bit_count = 0;
  size_t symbols = 0;
  bool padding = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (std::isspace(static_cast<unsigned char>(c))) continue;
    if (c == '=') {
      padding = true;
      continue;
    }
    const int value = Base64Value(c);
    if (value < 0 || padding) {
      return InvalidArgumentError(std::string(field) + ": invalid base64 character at offset " + std::to_string(i));
    }
    bits = (bits << 6) | static_cast<uint32_t>(value);
    bit_count += 6;
    ++symbols;
    if (bit_count >= 8) {
      bit_count -= 8;
      out.push_back(static_cast<char>((bits >> bit_count) & 0xffu));
    }
  }
  if (symbols % 4 == 1) {
    return InvalidArgumentError(std::string(field) + ": truncated base64 (" + std::to_string(symbols) + " symbols)");
  }
  return out;
}

std::string Base64Encode(std::string_view bytes) {
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t n = (static_cast<uint32_t>(static_cast<unsigned char>(bytes[i])) << 16) |
                       (static_cast<uint32_t>(static_cast<unsigned char>(bytes[i + 1])) << 8) |
                       static_cast<uint32_t>(static_cast<unsigned char>(bytes[i + 2]));
    out += kAlphabet[(n >> 18) & 63];
    out += kAlphabet[(n >> 12) & 63];
    out += kAlphabet[(n >> 6) & 63];
    out += kAlphabet[n & 63];
  }
  const size_t rest = bytes.size() - i;
  if (rest > 0) {
    uint32_t n = static_cast<uint32_t>(static_cast<unsigned char>(bytes[i])) << 16;
    if (rest == 2) n |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[i + 1])) << 8;
    out += kAlphabet[(n >> 18) & 63];
    out += kAlphabet[(n >> 12) & 63];
    out += rest == 2 ? kAlphabet[(n >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

Result<std::string> ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return NotFoundError("cannot open '" + path + "'");
  const std::streamoff size = in.tellg();
  if (size < 0) return NotFoundError("cannot read '" + path + "'");
  std::string bytes(static_cast<size_t>(size), '\0');
  in.seekg(0);
  if (size > 0 && !in.read(bytes.data(), size)) return NotFoundError("cannot read '" + path + "'");
  return bytes;
}

Result<nlohmann::json> ReadJsonFile(const std::string& path) {
  SEAM_ASSIGN_OR_RETURN(const std::string text, ReadFileBytes(path));
  // nlohmann reports the position only through its exception; it stays inside here.
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    return InvalidArgumentError("'" + path + "': invalid JSON: " + e.what());
  }
}

Result<seam::v1::Observation> ObservationFromJson(const nlohmann::json& value, const std::string& base_dir) {
  const std::string field = "observation";
  if (!value.is_object()) return InvalidArgumentError(field + ": expected a JSON object");
  static const std::set<std::string> kObservationKeys = {"prompt", "state", "images"};
  SEAM_RETURN_IF_ERROR(CheckKeys(value, kObservationKeys, field));
  seam::v1::Observation observation;
  if (value.contains("prompt")) {
    if (!value.at("prompt").is_string()) {
      return InvalidArgumentError(field + ".prompt: expected a string");
    }
    observation.set_prompt(value.at("prompt").get<std::string>());
  }
  if (value.contains("state")) {
    SEAM_ASSIGN_OR_RETURN(const std::vector<float> state, NumberArray(value.at("state"), field + ".state"));
    const std::vector<int64_t> shape = {static_cast<int64_t>(state.size())};
    SEAM_ASSIGN_OR_RETURN(*observation.mutable_state(), MakeFloatTensor(state, shape, field + ".state"));
  }
  if (value.contains("images")) {
    const json& images = value.at("images");
    if (!images.is_array()) return InvalidArgumentError(field + ".images: expected an array");
    for (size_t i = 0; i < images.size(); ++i) {
      SEAM_ASSIGN_OR_RETURN(*observation.add_images(),
                            ImageFromJson(images[i], field + ".images[" + std::to_string(i) + "]", base_dir));
    }
  }
  return observation;
}

Result<seam::v1::Tensor> TailFromJson(const nlohmann::json& value, int skip_rows) {
  std::string field = "tail";
  const json* rows = &value;
  if (value.is_object()) {
    if (!value.contains("actions")) {
      return InvalidArgumentError("tail: expected a 2-D array or an object with \"actions\"");
    }
    rows = &value.at("actions");
    field = "tail.actions";
  }
  if (!rows->is_array() || rows->empty()) {
    return InvalidArgumentError(field + ": expected a non-empty 2-D array of numbers");
  }
  if (skip_rows < 0 || static_cast<size_t>(skip_rows) >= rows->size()) {
    return InvalidArgumentError(field + ": has " + std::to_string(rows->size()) + " rows, so skipping " +
                                std::to_string(skip_rows) + " executed rows leaves no tail");
  }
  std::vector<float> values;
  size_t dims = 0;
  for (size_t r = static_cast<size_t>(skip_rows); r < rows->size(); ++r) {
    const std::string row_field = field + "[" + std::to_string(r) + "]";
    SEAM_ASSIGN_OR_RETURN(const std::vector<float> row, NumberArray((*rows)[r], row_field));
    if (row.empty()) return InvalidArgumentError(row_field + ": empty row");
    if (dims == 0) dims = row.size();
    if (row.size() != dims) {
      return InvalidArgumentError(row_field + ": has " + std::to_string(row.size()) + " values, the first row " +
                                  std::to_string(dims));
    }
    values.insert(values.end(), row.begin(), row.end());
  }
  const std::vector<int64_t> shape = {static_cast<int64_t>(rows->size() - static_cast<size_t>(skip_rows)),
                                      static_cast<int64_t>(dims)};
  return MakeFloatTensor(values, shape, "InferRequest.previous_tail");
}

std::string_view GuidanceMethodName(seam::v1::GuidanceMethod method) { return GuidanceMethodNameOr(method, "default"); }

std::vector<std::string> CliGuidanceMethodNames() {
  std::vector<std::string> names;
  for (seam::v1::GuidanceMethod method : kCliMethods) names.emplace_back(GuidanceMethodName(method));
  names.emplace_back("default");
  return names;
}

Result<seam::v1::GuidanceMethod> ParseGuidanceMethod(std::string_view name) {
  if (name == "none") return seam::v1::GUIDANCE_METHOD_NONE;  // the wire enum's own word
  if (name == "default" || name.empty()) return seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
  if (const GuidanceMethodInfo* m = FindServerGuidanceMethod(name)) {
    for (seam::v1::GuidanceMethod method : kCliMethods) {
      if (method == m->method) return method;
    }
  }
  std::string known;
  for (const std::string& n : CliGuidanceMethodNames()) known += (known.empty() ? "" : ", ") + n;
  return InvalidArgumentError("--method: '" + std::string(name) + "' is not one of " + known);
}

Result<nlohmann::json> ResponseToJson(const seam::v1::InferResponse& response, int64_t client_round_trip_us) {
  const std::vector<int64_t> matrix = {kAnyDim, kAnyDim};
  SEAM_RETURN_IF_ERROR(CheckShape(response.actions(), matrix, "InferResponse.actions"));
  SEAM_ASSIGN_OR_RETURN(const std::vector<float> values, ReadFloatTensor(response.actions(), "InferResponse.actions"));
  const size_t rows = static_cast<size_t>(response.actions().shape(0));
  const size_t dims = static_cast<size_t>(response.actions().shape(1));
  json actions = json::array();
  for (size_t r = 0; r < rows; ++r) {
    json row = json::array();
    for (size_t d = 0; d < dims; ++d) row.push_back(values[r * dims + d]);
    actions.push_back(std::move(row));
  }
  const seam::v1::GuidanceReport& g = response.guidance();
  const seam::v1::ServerTiming& t = response.timing();
  return json{
      {"request_id", response.request_id()},
      {"model_name", response.model_name()},
      {"model_version", response.model_version()},
      {"chunk_id", response.chunk_id()},
      {"seed", response.seed()},
      {"num_steps", response.num_steps()},
      {"shape", {rows, dims}},
      {"actions", std::move(actions)},
      {"guidance",
       {{"requested", GuidanceMethodName(g.requested())},
        {"applied", GuidanceMethodName(g.applied())},
        {"skipped_reason", g.skipped_reason()},
        {"lambda", g.lambda()},
        {"window", g.window()},
        {"dims", std::vector<int>(g.dims().begin(), g.dims().end())},
        {"window_start", g.window_start()},
        {"row_profile", g.row_profile()},
        {"taper", g.taper()},
        {"schedule", g.schedule()},
        {"late_steps", g.late_steps()},
        {"gate", g.gate()}}},
      {"timing",
       {{"queue_us", t.queue_us()},
        {"preprocess_us", t.preprocess_us()},
        {"prefix_us", t.prefix_us()},
        {"denoise_us", t.denoise_us()},
        {"guidance_us", t.guidance_us()},
        {"total_us", t.total_us()},
        {"client_round_trip_us", client_round_trip_us}}},
  };
}

Result<nlohmann::json> MetadataToJson(const seam::v1::ModelMetadata& metadata) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string text;
  const auto status = google::protobuf::util::MessageToJsonString(metadata, &text, options);
  if (!status.ok()) return InternalError("metadata to JSON: " + status.ToString());
  json parsed = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) return InternalError("metadata to JSON: unparsable output");
  return parsed;
}

std::string_view ModelVersionStateName(seam::v1::ModelVersionState state) {
  switch (state) {
    case seam::v1::MODEL_VERSION_STATE_LOADING: return "LOADING";
    case seam::v1::MODEL_VERSION_STATE_READY: return "READY";
    case seam::v1::MODEL_VERSION_STATE_FAILED: return "FAILED";
    case seam::v1::MODEL_VERSION_STATE_UNLOADING: return "UNLOADING";
    default: return "UNSPECIFIED";
  }
}

json ModelVersionStatusToJson(const seam::v1::ModelVersionStatus& status) {
  return json{{"model_name", status.model_name()},
              {"version", status.version()},
              {"state", ModelVersionStateName(status.state())},
              {"is_default", status.is_default()},
              {"labels", std::vector<std::string>(status.labels().begin(), status.labels().end())},
              {"message", status.message()},
              {"estimated_bytes", status.estimated_bytes()},
              {"path", status.path()}};
}

json ListModelsToJson(const seam::v1::ListModelsResponse& response) {
  json models = json::array();
  for (const seam::v1::ModelVersionStatus& status : response.models()) {
    models.push_back(ModelVersionStatusToJson(status));
  }
  const int64_t budget = response.memory_budget_bytes();
  const int64_t used = response.memory_used_bytes();
  return json{{"models", std::move(models)},
              {"budget",
               {{"memory_budget_bytes", budget},
                {"memory_used_bytes", used},
                {"memory_free_bytes", budget > 0 ? json(budget - used) : json(nullptr)}}}};
}

json ReloadRepositoryToJson(const seam::v1::ReloadRepositoryResponse& response) {
  json models = json::array();
  for (const seam::v1::ModelVersionStatus& status : response.models()) {
    models.push_back(ModelVersionStatusToJson(status));
  }
  return json{{"models", std::move(models)},
              {"skipped", std::vector<std::string>(response.skipped().begin(), response.skipped().end())}};
}

}  // namespace seam
