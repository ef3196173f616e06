#include "server/openpi/openpi_frames.h"

#include "proto/guidance_methods.h"
#include "server/openpi/openpi_wire.h"

namespace seam {
namespace {

OpenpiResultRow RowOf(const seam::v1::InferResponse& response, const std::string& episode) {
  OpenpiResultRow row;
  row.chunk_id = response.chunk_id();
  row.model_batch = response.timing().batch_size();
  const seam::v1::GuidanceReport& g = response.guidance();
  row.seam.requested = OpenpiMethodName(g.requested());
  row.seam.applied = OpenpiMethodName(g.applied());
  row.seam.skipped_reason = g.skipped_reason();
  row.seam.lambda = g.lambda();
  row.seam.window = g.window();
  row.seam.episode = episode;
  return row;
}

}  // namespace

const char* OpenpiMethodName(seam::v1::GuidanceMethod method) {
  // The table's names are string literals, so data() ends in a NUL.
  return GuidanceMethodNameOr(method, "unspecified").data();
}

std::string EncodeOpenpiMetadata(const OpenpiMetadataInfo& info) {
  const seam::v1::ModelMetadata& m = *info.model;
  OpenpiMetadataFrame frame;
  frame.model_name = m.model_name();
  frame.model_version = m.model_version();
  frame.horizon = m.horizon();
  frame.action_dim = m.real_action_dim();
  frame.execute_steps = info.execute_steps;
  frame.num_steps = m.default_num_steps();
  for (const auto& g : m.guidance_methods()) {
    frame.methods.push_back(g.name());
    if (g.method() == seam::v1::GUIDANCE_METHOD_SEAM) {
      frame.seam_defaults = {g.lambda(), g.window(),   g.dims(),       g.window_start(), g.row_profile(),
                             g.taper(),  g.schedule(), g.late_steps(), g.gate()};
    }
  }
  frame.default_method = info.default_method;
  frame.robot_profile = info.robot_profile;
  for (const OpenpiKey& key : *info.keys)
    frame.observation_keys.push_back({key.name, key.shape, key.dtype, key.required});
  frame.max_batch = info.max_batch;
  frame.server = "seam-server " + m.server_version();
  frame.protocol = "openpi";
  return EncodeOpenpiMetadataFrame(frame);
}

std::string EncodeOpenpiResult(const seam::v1::InferResponse& response, const OpenpiResultTiming& timing,
                               const std::string& episode) {
  OpenpiResultFrame frame;
  const auto& shape = response.actions().shape();
  frame.action_shape.assign(shape.begin(), shape.end());
  frame.actions = response.actions().data();
  frame.infer_ms = timing.infer_ms;
  frame.prev_total_ms = timing.prev_total_ms;
  frame.rows.push_back(RowOf(response, episode));
  return EncodeOpenpiResultFrame(frame);
}

std::string EncodeOpenpiBatchResult(const std::vector<seam::v1::InferResponse>& responses,
                                    const std::vector<std::string>& episodes, const OpenpiResultTiming& timing) {
  OpenpiResultFrame frame;
  frame.batched = true;
  frame.action_shape.push_back(static_cast<int64_t>(responses.size()));
  if (!responses.empty()) {
    const auto& shape = responses.front().actions().shape();
    frame.action_shape.insert(frame.action_shape.end(), shape.begin(), shape.end());
  }
  for (size_t i = 0; i < responses.size(); ++i) {
    frame.actions += responses[i].actions().data();
    frame.rows.push_back(RowOf(responses[i], episodes[i]));
  }
  frame.infer_ms = timing.infer_ms;
  frame.prev_total_ms = timing.prev_total_ms;
  return EncodeOpenpiResultFrame(frame);
}

}  // namespace seam
