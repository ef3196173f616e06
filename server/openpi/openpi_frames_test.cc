#include "server/openpi/openpi_frames.h"

#include <gtest/gtest.h>
#include <msgpack.hpp>

#include <cstring>
#include <iterator>
#include <map>
#include <vector>

namespace seam {
namespace {

// The map's entries by key (text or bytes, as written), for the checks below.
std::map<std::string, msgpack::object> Entries(const msgpack::object& map, msgpack::type::object_type key_type) {
  EXPECT_EQ(map.type, msgpack::type::MAP);
  std::map<std::string, msgpack::object> out;
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    const msgpack::object& key = map.via.map.ptr[i].key;
    EXPECT_EQ(key.type, key_type);
    const char* data = key.type == msgpack::type::BIN ? key.via.bin.ptr : key.via.str.ptr;
    const uint32_t size = key.type == msgpack::type::BIN ? key.via.bin.size : key.via.str.size;
    out.emplace(std::string(data, size), map.via.map.ptr[i].val);
  }
  return out;
}

std::string Text(const msgpack::object& o) { return o.as<std::string>(); }

TEST(OpenpiFramesTest, ResultCarriesActionsAsOpenpiArraysAndTheSeamReport) {
  seam::v1::InferResponse response;
  const float actions[6] = {0.5f, -1.0f, 2.0f, 3.25f, -0.125f, 7.0f};
  response.mutable_actions()->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  response.mutable_actions()->add_shape(3);
  response.mutable_actions()->add_shape(2);
  response.mutable_actions()->set_data(std::string(reinterpret_cast<const char*>(actions), sizeof(actions)));
  response.set_chunk_id(41);
  response.mutable_guidance()->set_requested(seam::v1::GUIDANCE_METHOD_SEAM);
  response.mutable_guidance()->set_applied(seam::v1::GUIDANCE_METHOD_NONE);
  response.mutable_guidance()->set_skipped_reason("no tail");
  response.mutable_guidance()->set_window(20);

  OpenpiResultTiming timing;
  timing.infer_ms = 12.5;
  const std::string first = EncodeOpenpiResult(response, timing, "first request of the connection");
  msgpack::object_handle handle = msgpack::unpack(first.data(), first.size());
  auto top = Entries(handle.get(), msgpack::type::STR);
  ASSERT_EQ(top.size(), 4u);
  // openpi's unpacker recognises an array by its byte-string keys.
  auto array = Entries(top.at("actions"), msgpack::type::BIN);
  EXPECT_TRUE(array.at("__ndarray__").as<bool>());
  EXPECT_EQ(Text(array.at("dtype")), "<f4");
  EXPECT_EQ(array.at("shape").as<std::vector<int64_t>>(), (std::vector<int64_t>{3, 2}));
  ASSERT_EQ(array.at("data").type, msgpack::type::BIN);
  ASSERT_EQ(array.at("data").via.bin.size, sizeof(actions));
  std::vector<float> sent(6);
  std::memcpy(sent.data(), array.at("data").via.bin.ptr, sizeof(actions));
  EXPECT_EQ(sent, std::vector<float>(std::begin(actions), std::end(actions)));
  auto server_timing = Entries(top.at("server_timing"), msgpack::type::STR);
  EXPECT_DOUBLE_EQ(server_timing.at("infer_ms").as<double>(), 12.5);
  EXPECT_EQ(server_timing.count("prev_total_ms"), 0u) << "only from the second call on";
  EXPECT_EQ(top.at("chunk_id").as<uint64_t>(), 41u);
  auto report = Entries(top.at("seam"), msgpack::type::STR);
  EXPECT_EQ(Text(report.at("requested")), "seam");
  EXPECT_EQ(Text(report.at("applied")), "baseline");
  EXPECT_EQ(Text(report.at("skipped_reason")), "no tail");
  EXPECT_EQ(report.at("window").as<int>(), 20);
  EXPECT_EQ(Text(report.at("episode")), "first request of the connection");

  timing.prev_total_ms = 30.0;
  const std::string second = EncodeOpenpiResult(response, timing, "continue");
  handle = msgpack::unpack(second.data(), second.size());
  top = Entries(handle.get(), msgpack::type::STR);
  EXPECT_DOUBLE_EQ(Entries(top.at("server_timing"), msgpack::type::STR).at("prev_total_ms").as<double>(), 30.0);
}

TEST(OpenpiFramesTest, MetadataListsTheKeysAClientMustSend) {
  seam::v1::ModelMetadata model;
  model.set_model_name("tiny");
  model.set_horizon(50);
  model.set_real_action_dim(7);
  model.set_default_num_steps(10);
  model.set_server_version("1.2.3");
  model.add_guidance_methods()->set_name("baseline");
  seam::v1::GuidanceDefaults* seam_entry = model.add_guidance_methods();
  seam_entry->set_name("seam");
  seam_entry->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  seam_entry->set_lambda(0.3);
  seam_entry->set_window(20);
  seam_entry->set_row_profile("exp");
  seam_entry->set_taper(3.0);
  seam_entry->set_gate(0.3);
  Result<OpenpiObservationSpec> spec =
      OpenpiObservationSpec::Create(OpenpiProfile::kLibero, {"base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"}, 8);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  OpenpiMetadataInfo info;
  info.model = &model;
  info.keys = &spec->keys();
  info.robot_profile = "libero";
  info.default_method = "seam";
  info.execute_steps = 5;
  info.max_batch = 16;
  const std::string frame = EncodeOpenpiMetadata(info);
  msgpack::object_handle handle = msgpack::unpack(frame.data(), frame.size());
  auto top = Entries(handle.get(), msgpack::type::STR);
  EXPECT_EQ(Text(top.at("model_name")), "tiny");
  EXPECT_EQ(top.at("horizon").as<int>(), 50);
  EXPECT_EQ(top.at("action_dim").as<int>(), 7);
  EXPECT_EQ(top.at("execute_steps").as<int>(), 5);
  EXPECT_EQ(top.at("methods").as<std::vector<std::string>>(), (std::vector<std::string>{"baseline", "seam"}));
  EXPECT_EQ(Text(top.at("robot_profile")), "libero");
  EXPECT_EQ(Text(top.at("protocol")), "openpi");
  EXPECT_EQ(top.at("max_batch").as<int>(), 16);  // batched frames accepted, up to 16 rows
  // SEAM's effective defaults, from the gRPC metadata's "seam" entry.
  auto seam_defaults = Entries(top.at("seam_defaults"), msgpack::type::STR);
  EXPECT_DOUBLE_EQ(seam_defaults.at("lambda").as<double>(), 0.3);
  EXPECT_EQ(seam_defaults.at("window").as<int>(), 20);
  EXPECT_EQ(Text(seam_defaults.at("profile")), "exp");
  EXPECT_DOUBLE_EQ(seam_defaults.at("taper").as<double>(), 3.0);
  EXPECT_DOUBLE_EQ(seam_defaults.at("gate").as<double>(), 0.3);
  auto keys = Entries(top.at("observation_keys"), msgpack::type::STR);
  ASSERT_EQ(keys.size(), spec->keys().size());
  auto state = Entries(keys.at("observation/state"), msgpack::type::STR);
  EXPECT_EQ(state.at("shape").as<std::vector<int64_t>>(), (std::vector<int64_t>{8}));
  EXPECT_EQ(Text(state.at("dtype")), "<f4");
  EXPECT_TRUE(state.at("required").as<bool>());
  auto image = Entries(keys.at("observation/image"), msgpack::type::STR);
  EXPECT_EQ(image.at("shape").as<std::vector<int64_t>>(), (std::vector<int64_t>{-1, -1, 3}));
}

TEST(OpenpiFramesTest, ABatchedResultStacksTheRowsAndListsTheirExtras) {
  std::vector<seam::v1::InferResponse> responses(3);
  for (size_t i = 0; i < responses.size(); ++i) {
    const float row[4] = {static_cast<float>(i), 1.0f, 2.0f, 3.0f};
    responses[i].mutable_actions()->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
    responses[i].mutable_actions()->add_shape(2);
    responses[i].mutable_actions()->add_shape(2);
    responses[i].mutable_actions()->set_data(std::string(reinterpret_cast<const char*>(row), sizeof(row)));
    responses[i].set_chunk_id(10 + i);
    responses[i].mutable_timing()->set_batch_size(3);
    responses[i].mutable_guidance()->set_requested(seam::v1::GUIDANCE_METHOD_SEAM);
    responses[i].mutable_guidance()->set_applied(i == 1 ? seam::v1::GUIDANCE_METHOD_SEAM
                                                        : seam::v1::GUIDANCE_METHOD_NONE);
  }
  OpenpiResultTiming timing;
  timing.infer_ms = 7.0;
  const std::string frame =
      EncodeOpenpiBatchResult(responses, {"first request of the row", "continue", "seam/reset"}, timing);
  msgpack::object_handle handle = msgpack::unpack(frame.data(), frame.size());
  auto top = Entries(handle.get(), msgpack::type::STR);
  auto array = Entries(top.at("actions"), msgpack::type::BIN);
  EXPECT_EQ(array.at("shape").as<std::vector<int64_t>>(), (std::vector<int64_t>{3, 2, 2}));
  ASSERT_EQ(array.at("data").via.bin.size, 3 * 4 * sizeof(float));
  float first[3];
  for (int i = 0; i < 3; ++i) std::memcpy(&first[i], array.at("data").via.bin.ptr + i * 16, sizeof(float));
  EXPECT_EQ(first[0], 0.0f);
  EXPECT_EQ(first[2], 2.0f);  // row 2's block starts with its own first value
  EXPECT_EQ(top.at("chunk_id").as<std::vector<uint64_t>>(), (std::vector<uint64_t>{10, 11, 12}));
  auto server_timing = Entries(top.at("server_timing"), msgpack::type::STR);
  EXPECT_EQ(server_timing.at("model_batch").as<std::vector<int>>(), (std::vector<int>{3, 3, 3}));
  const msgpack::object& seam_list = top.at("seam");
  ASSERT_EQ(seam_list.type, msgpack::type::ARRAY);
  ASSERT_EQ(seam_list.via.array.size, 3u);
  EXPECT_EQ(Text(Entries(seam_list.via.array.ptr[0], msgpack::type::STR).at("episode")), "first request of the row");
  EXPECT_EQ(Text(Entries(seam_list.via.array.ptr[1], msgpack::type::STR).at("applied")), "seam");
  EXPECT_EQ(Text(Entries(seam_list.via.array.ptr[2], msgpack::type::STR).at("episode")), "seam/reset");
}

}  // namespace
}  // namespace seam
