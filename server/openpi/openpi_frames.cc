#include "server/openpi/openpi_frames.h"

#include <msgpack.hpp>

#include <string_view>

#include "proto/guidance_methods.h"

namespace seam {
namespace {

using Packer = msgpack::packer<msgpack::sbuffer>;

void Str(Packer& p, std::string_view s) {
  p.pack_str(static_cast<uint32_t>(s.size()));
  p.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

// openpi's packer writes the array map's keys as bytes (msgpack bin), and its unpacker
// looks for b"__ndarray__": text keys would not be recognised.
void BinKey(Packer& p, std::string_view s) {
  p.pack_bin(static_cast<uint32_t>(s.size()));
  p.pack_bin_body(s.data(), static_cast<uint32_t>(s.size()));
}

void FloatArray(Packer& p, const std::string& bytes, const std::vector<int64_t>& shape) {
  p.pack_map(4);
  BinKey(p, "__ndarray__");
  p.pack_true();
  BinKey(p, "data");
  p.pack_bin(static_cast<uint32_t>(bytes.size()));
  p.pack_bin_body(bytes.data(), static_cast<uint32_t>(bytes.size()));
  BinKey(p, "dtype");
  Str(p, "<f4");
  BinKey(p, "shape");
  p.pack_array(static_cast<uint32_t>(shape.size()));
  for (int64_t d : shape) p.pack(d);
}

}  // namespace

const char* OpenpiMethodName(seam::v1::GuidanceMethod method) {
  // The table's names are string literals, so data() ends in a NUL.
  return GuidanceMethodNameOr(method, "unspecified").data();
}

std::string EncodeOpenpiMetadata(const OpenpiMetadataInfo& info) {
  const seam::v1::ModelMetadata& m = *info.model;
  msgpack::sbuffer buffer;
  Packer p(&buffer);
  p.pack_map(12);
  Str(p, "model_name");
  Str(p, m.model_name());
  Str(p, "model_version");
  Str(p, m.model_version());
  Str(p, "horizon");
  p.pack(m.horizon());
  Str(p, "action_dim");
  p.pack(m.real_action_dim());
  Str(p, "execute_steps");
  p.pack(info.execute_steps);
  Str(p, "num_steps");
  p.pack(m.default_num_steps());
  Str(p, "methods");
  p.pack_array(static_cast<uint32_t>(m.guidance_methods_size()));
  for (const auto& g : m.guidance_methods()) Str(p, g.name());
  Str(p, "default_method");
  Str(p, info.default_method);
  Str(p, "robot_profile");
  Str(p, info.robot_profile);
  Str(p, "observation_keys");
  p.pack_map(static_cast<uint32_t>(info.keys->size()));
  for (const OpenpiKey& key : *info.keys) {
    Str(p, key.name);
    p.pack_map(3);
    Str(p, "shape");
    p.pack_array(static_cast<uint32_t>(key.shape.size()));
    for (int64_t d : key.shape) p.pack(d);
    Str(p, "dtype");
    Str(p, key.dtype);
    Str(p, "required");
    if (key.required) {
      p.pack_true();
    } else {
      p.pack_false();
    }
  }
  Str(p, "server");
  Str(p, "seam-server " + m.server_version());
  Str(p, "protocol");
  Str(p, "openpi");
  return std::string(buffer.data(), buffer.size());
}

std::string EncodeOpenpiResult(const seam::v1::InferResponse& response, const OpenpiResultTiming& timing,
                               const std::string& episode) {
  msgpack::sbuffer buffer;
  Packer p(&buffer);
  p.pack_map(4);
  Str(p, "actions");
  const auto& shape = response.actions().shape();
  FloatArray(p, response.actions().data(), std::vector<int64_t>(shape.begin(), shape.end()));
  Str(p, "server_timing");
  p.pack_map(timing.prev_total_ms ? 2 : 1);
  Str(p, "infer_ms");
  p.pack_double(timing.infer_ms);
  if (timing.prev_total_ms) {
    Str(p, "prev_total_ms");
    p.pack_double(*timing.prev_total_ms);
  }
  Str(p, "chunk_id");
  p.pack(response.chunk_id());
  const seam::v1::GuidanceReport& g = response.guidance();
  Str(p, "seam");
  p.pack_map(6);
  Str(p, "requested");
  Str(p, OpenpiMethodName(g.requested()));
  Str(p, "applied");
  Str(p, OpenpiMethodName(g.applied()));
  Str(p, "skipped_reason");
  Str(p, g.skipped_reason());
  Str(p, "lambda");
  p.pack_double(g.lambda());
  Str(p, "window");
  p.pack(g.window());
  Str(p, "episode");
  Str(p, episode);
  return std::string(buffer.data(), buffer.size());
}

}  // namespace seam
