// The openpi transport's conversions without a server: a seam.v1.InferRequest becomes the
// observation map openpi's wire format prescribes (read back with msgpack, and with the
// server's own decoder), a result map (the server's own encoder, and hand-packed ones)
// becomes an InferResponse, error frames become Statuses; and Connect's timeout.
#include "tools/seam_bench/openpi_transport.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <msgpack.hpp>

#include <chrono>
#include <cstring>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"
#include "server/openpi/openpi_frames.h"
#include "server/openpi/openpi_observation.h"
#include "server/openpi/openpi_wire.h"

namespace seam::load {
namespace {

std::vector<uint8_t> Pixels(int h, int w, int salt) {
  std::vector<uint8_t> p(static_cast<size_t>(h) * static_cast<size_t>(w) * 3);
  for (size_t i = 0; i < p.size(); ++i) p[i] = static_cast<uint8_t>((i * 7 + static_cast<size_t>(salt)) % 251);
  return p;
}

// Two cameras of different sizes, a float32 state, SEAM and a seed.
seam::v1::InferRequest Request() {
  seam::v1::InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt("stack the cups");
  auto* base = obs->add_images();
  base->set_camera("base");
  *base->mutable_pixels() = MakeImageTensor(Pixels(4, 5, 1), 4, 5, "base").value();
  auto* wrist = obs->add_images();
  wrist->set_camera("wrist");
  *wrist->mutable_pixels() = MakeImageTensor(Pixels(3, 2, 9), 3, 2, "wrist").value();
  *obs->mutable_state() = MakeFloatTensor(std::vector<float>{0.5f, -1.25f, 3.0f}, {3}, "state").value();
  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  r.set_seed(12345678901234ULL);
  r.set_request_id("dropped");
  return r;
}

std::string Text(const msgpack::object& o) {
  if (o.type == msgpack::type::STR) return std::string(o.via.str.ptr, o.via.str.size);
  if (o.type == msgpack::type::BIN) return std::string(o.via.bin.ptr, o.via.bin.size);
  ADD_FAILURE() << "not STR or BIN: " << static_cast<int>(o.type);
  return "";
}

// The map's entries by key; `key_type` is the type every key must have.
std::map<std::string, const msgpack::object*> Entries(const msgpack::object& map, msgpack::type::object_type key_type) {
  std::map<std::string, const msgpack::object*> out;
  EXPECT_EQ(map.type, msgpack::type::MAP);
  if (map.type != msgpack::type::MAP) return out;
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    EXPECT_EQ(map.via.map.ptr[i].key.type, key_type) << Text(map.via.map.ptr[i].key);
    out[Text(map.via.map.ptr[i].key)] = &map.via.map.ptr[i].val;
  }
  return out;
}

// An ndarray map as openpi's msgpack_numpy writes it: BIN keys, and exactly these four.
void ExpectNdarray(const msgpack::object& o, const std::string& dtype, const std::vector<int64_t>& shape,
                   const std::string& data) {
  const auto e = Entries(o, msgpack::type::BIN);
  ASSERT_EQ(e.size(), 4u);
  ASSERT_TRUE(e.count("__ndarray__") && e.count("dtype") && e.count("shape") && e.count("data"));
  EXPECT_EQ(e.at("__ndarray__")->type, msgpack::type::BOOLEAN);
  EXPECT_TRUE(e.at("__ndarray__")->via.boolean);
  EXPECT_EQ(e.at("dtype")->type, msgpack::type::STR);
  EXPECT_EQ(Text(*e.at("dtype")), dtype);
  EXPECT_EQ(e.at("data")->type, msgpack::type::BIN);
  EXPECT_EQ(Text(*e.at("data")), data);
  const msgpack::object& s = *e.at("shape");
  ASSERT_EQ(s.type, msgpack::type::ARRAY);
  ASSERT_EQ(s.via.array.size, shape.size());
  for (size_t i = 0; i < shape.size(); ++i) {
    EXPECT_EQ(s.via.array.ptr[i].type, msgpack::type::POSITIVE_INTEGER);
    EXPECT_EQ(static_cast<int64_t>(s.via.array.ptr[i].via.u64), shape[i]);
  }
}

TEST(OpenpiObservationEncodingTest, KeysDtypesAndBytes) {
  const seam::v1::InferRequest request = Request();
  Result<std::string> frame = EncodeOpenpiObservation(request);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  const msgpack::object_handle handle = msgpack::unpack(frame->data(), frame->size());
  // Observation keys are text, as openpi's client sends a dict of str.
  const auto e = Entries(handle.get(), msgpack::type::STR);
  EXPECT_EQ(e.size(), 6u);
  for (const char* key :
       {"observation/base", "observation/wrist", "observation/state", "prompt", "seam/method", "seam/seed"}) {
    ASSERT_TRUE(e.count(key)) << key;
  }
  ExpectNdarray(*e.at("observation/base"), "|u1", {4, 5, 3}, request.observation().images(0).pixels().data());
  ExpectNdarray(*e.at("observation/wrist"), "|u1", {3, 2, 3}, request.observation().images(1).pixels().data());
  ExpectNdarray(*e.at("observation/state"), "<f4", {3}, request.observation().state().data());
  float state[3];
  std::memcpy(state, request.observation().state().data().data(), sizeof(state));
  EXPECT_EQ(state[1], -1.25f);  // the bytes are the floats, little-endian
  EXPECT_EQ(e.at("prompt")->type, msgpack::type::STR);
  EXPECT_EQ(Text(*e.at("prompt")), "stack the cups");
  EXPECT_EQ(Text(*e.at("seam/method")), "seam");
  ASSERT_EQ(e.at("seam/seed")->type, msgpack::type::POSITIVE_INTEGER);
  EXPECT_EQ(e.at("seam/seed")->via.u64, 12345678901234ULL);
}

TEST(OpenpiObservationEncodingTest, TheServersDecoderReadsItBack) {
  const seam::v1::InferRequest request = Request();
  Result<std::string> frame = EncodeOpenpiObservation(request);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  Result<OpenpiObservationSpec> spec = OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {"base", "wrist"}, 3);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  const msgpack::object_handle handle = msgpack::unpack(frame->data(), frame->size());
  Result<OpenpiDecoded> decoded = spec->Decode(handle.get());
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const seam::v1::Observation& got = decoded->observation;
  ASSERT_EQ(got.images_size(), 2);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(got.images(i).camera(), request.observation().images(i).camera());
    EXPECT_EQ(got.images(i).pixels().data(), request.observation().images(i).pixels().data());
    EXPECT_EQ(std::vector<int64_t>(got.images(i).pixels().shape().begin(), got.images(i).pixels().shape().end()),
              std::vector<int64_t>(request.observation().images(i).pixels().shape().begin(),
                                   request.observation().images(i).pixels().shape().end()));
  }
  Result<std::vector<float>> state = ReadFloatTensor(got.state(), "state", {3});
  ASSERT_TRUE(state.ok()) << state.status().ToString();
  EXPECT_EQ(*state, (std::vector<float>{0.5f, -1.25f, 3.0f}));
  EXPECT_EQ(got.prompt(), "stack the cups");
  EXPECT_EQ(decoded->seam.method, "seam");
  EXPECT_EQ(decoded->seam.seed, 12345678901234ULL);
  EXPECT_FALSE(decoded->seam.executed.has_value());  // the connection's K applies
  EXPECT_FALSE(decoded->seam.reset);
}

TEST(OpenpiObservationEncodingTest, MethodNamesAndOptionalKeys) {
  seam::v1::InferRequest r = Request();
  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_NONE);
  r.clear_noise();
  Result<std::string> frame = EncodeOpenpiObservation(r);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  msgpack::object_handle handle = msgpack::unpack(frame->data(), frame->size());
  auto e = Entries(handle.get(), msgpack::type::STR);
  EXPECT_EQ(Text(*e.at("seam/method")), "baseline");
  EXPECT_FALSE(e.count("seam/seed"));  // no seed: the server draws one

  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN);
  frame = EncodeOpenpiObservation(r);
  ASSERT_TRUE(frame.ok());
  handle = msgpack::unpack(frame->data(), frame->size());
  EXPECT_EQ(Text(*Entries(handle.get(), msgpack::type::STR).at("seam/method")), "rtc-nojac");

  // Unspecified: the server's default, so no key at all; likewise no state, no images.
  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_UNSPECIFIED);
  r.mutable_observation()->clear_state();
  r.mutable_observation()->clear_images();
  frame = EncodeOpenpiObservation(r);
  ASSERT_TRUE(frame.ok());
  handle = msgpack::unpack(frame->data(), frame->size());
  e = Entries(handle.get(), msgpack::type::STR);
  EXPECT_EQ(e.size(), 1u);
  EXPECT_TRUE(e.count("prompt"));

  // A float64 state keeps its dtype: the server converts.
  seam::v1::Tensor* state = r.mutable_observation()->mutable_state();
  state->set_dtype(seam::v1::DATA_TYPE_FLOAT64);
  state->add_shape(1);
  state->set_data(std::string(8, '\0'));
  frame = EncodeOpenpiObservation(r);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  handle = msgpack::unpack(frame->data(), frame->size());
  ExpectNdarray(*Entries(handle.get(), msgpack::type::STR).at("observation/state"), "<f8", {1}, std::string(8, '\0'));
}

TEST(OpenpiObservationEncodingTest, WhatOpenpiCannotCarryIsRefusedByName) {
  struct Case {
    std::string name;
    std::function<void(seam::v1::InferRequest&)> edit;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"tail",
       [](auto& r) {
         *r.mutable_previous_tail() = MakeFloatTensor({1.0f}, {1, 1}, "t").value();
       },
       "previous_tail"},
      {"session", [](auto& r) { r.mutable_session()->set_session_id("s"); }, "the connection is the session"},
      {"noise",
       [](auto& r) {
         *r.mutable_initial_noise() = MakeFloatTensor({1.0f}, {1, 1}, "n").value();
       },
       "initial_noise"},
      {"steps", [](auto& r) { r.set_num_steps(3); }, "num_steps"},
      {"delay", [](auto& r) { r.set_inference_delay(2); }, "inference_delay"},
      {"lambda", [](auto& r) { r.mutable_guidance()->set_lambda(0.2); }, "in the URI"},
      {"dims", [](auto& r) { r.mutable_guidance()->set_dims("0,1"); }, "in the URI"},
      {"jpeg", [](auto& r) { r.mutable_observation()->mutable_images(1)->set_encoded("\xff\xd8"); },
       "observation.images[1] (wrist): openpi carries raw pixel arrays"},
      {"float pixels",
       [](auto& r) {
         auto* t = r.mutable_observation()->mutable_images(0)->mutable_pixels();
         *t = MakeFloatTensor(std::vector<float>(12, 0.5f), {2, 2, 3}, "p").value();
       },
       "uint8 expected"},
      {"short pixels", [](auto& r) { r.mutable_observation()->mutable_images(0)->mutable_pixels()->set_data("ab"); },
       "observation.images[0].pixels"},
      {"twice", [](auto& r) { r.mutable_observation()->mutable_images(1)->set_camera("base"); }, "sent twice"},
      {"method", [](auto& r) { r.mutable_guidance()->set_method(static_cast<seam::v1::GuidanceMethod>(42)); },
       "guidance.method 42"},
  };
  for (const Case& c : cases) {
    seam::v1::InferRequest r = Request();
    c.edit(r);
    Result<std::string> frame = EncodeOpenpiObservation(r);
    ASSERT_FALSE(frame.ok()) << c.name;
    EXPECT_EQ(frame.status().code(), StatusCode::kInvalidArgument) << c.name;
    EXPECT_NE(frame.status().message().find(c.message), std::string::npos)
        << c.name << ": " << frame.status().message();
  }
}

TEST(OpenpiResultDecodingTest, TheServersResultBecomesAnInferResponse) {
  seam::v1::InferResponse sent;
  const std::vector<float> actions = {0.1f, -0.2f, 0.3f, -0.4f, 0.5f, -0.6f, 0.7f, -0.8f};
  *sent.mutable_actions() = MakeFloatTensor(actions, {4, 2}, "actions").value();
  sent.set_chunk_id(77);
  sent.mutable_guidance()->set_requested(seam::v1::GUIDANCE_METHOD_SEAM);
  sent.mutable_guidance()->set_applied(seam::v1::GUIDANCE_METHOD_NONE);
  sent.mutable_guidance()->set_skipped_reason("no previous tail");
  sent.mutable_guidance()->set_lambda(0.125);
  sent.mutable_guidance()->set_window(3);
  OpenpiResultTiming timing;
  timing.infer_ms = 12.3456;
  timing.prev_total_ms = 20.0;
  const std::string frame = EncodeOpenpiResult(sent, timing, "first request of the connection");

  Result<seam::v1::InferResponse> got = DecodeOpenpiResult(frame);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->actions().dtype(), seam::v1::DATA_TYPE_FLOAT32);
  Result<std::vector<float>> values = ReadFloatTensor(got->actions(), "actions", {4, 2});
  ASSERT_TRUE(values.ok()) << values.status().ToString();
  EXPECT_EQ(*values, actions);
  EXPECT_EQ(got->chunk_id(), 77u);
  EXPECT_EQ(got->guidance().requested(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_EQ(got->guidance().applied(), seam::v1::GUIDANCE_METHOD_NONE);
  EXPECT_EQ(got->guidance().skipped_reason(), "no previous tail");
  EXPECT_DOUBLE_EQ(got->guidance().lambda(), 0.125);
  EXPECT_EQ(got->guidance().window(), 3);
  EXPECT_EQ(got->timing().total_us(), 12346);  // infer_ms, rounded to µs
  EXPECT_EQ(got->timing().queue_us(), 0);      // openpi reports no breakdown

  for (seam::v1::GuidanceMethod m : {seam::v1::GUIDANCE_METHOD_RTC, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN,
                                     seam::v1::GUIDANCE_METHOD_BID, seam::v1::GUIDANCE_METHOD_SEAM}) {
    sent.mutable_guidance()->set_applied(m);
    got = DecodeOpenpiResult(EncodeOpenpiResult(sent, timing, "continue"));
    ASSERT_TRUE(got.ok());
    EXPECT_EQ(got->guidance().applied(), m);
  }
}

// A result as openpi's own server sends it: actions and server_timing only.
std::string PlainResult(const std::string& dtype, const std::vector<int64_t>& shape, const std::string& data,
                        bool with_actions = true) {
  msgpack::sbuffer buffer;
  MsgpackPacker p(&buffer);
  p.pack_map(with_actions ? 2 : 1);
  if (with_actions) {
    PackMsgpackStr(p, "actions");
    PackNumpyArray(p, dtype, shape, data);
  }
  PackMsgpackStr(p, "server_timing");
  p.pack_map(1);
  PackMsgpackStr(p, "infer_ms");
  p.pack(2.5);
  return std::string(buffer.data(), buffer.size());
}

TEST(OpenpiResultDecodingTest, APlainOpenpiResultAndMalformedOnes) {
  Result<seam::v1::InferResponse> got = DecodeOpenpiResult(PlainResult("<f4", {1, 2}, std::string(8, '\0')));
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->actions().shape_size(), 2);
  EXPECT_EQ(got->timing().total_us(), 2500);
  EXPECT_EQ(got->chunk_id(), 0u);
  EXPECT_EQ(got->guidance().applied(), seam::v1::GUIDANCE_METHOD_UNSPECIFIED);

  const std::vector<std::pair<std::string, std::string>> bad = {
      {PlainResult("<f4", {1, 2}, "", /*with_actions=*/false), "no \"actions\""},
      {PlainResult("<f8", {1, 2}, std::string(16, '\0')), "dtype <f8"},
      {PlainResult("<f4", {1, 2}, std::string(7, '\0')), "has 7 data bytes; it needs 8"},
      {PlainResult("<f4", {2}, std::string(8, '\0')), "is neither [H, D] nor [B, H, D]"},
      {PlainResult("<f4", {1, 1, 2}, std::string(8, '\0')), "a batched result (actions [B, H, D]) for one"},
      {std::string("\xc1"), "not msgpack"},
      {std::string("\x93\x01\x02\x03"), "not a msgpack map"},
  };
  for (const auto& [frame, message] : bad) {
    got = DecodeOpenpiResult(frame);
    ASSERT_FALSE(got.ok()) << message;
    EXPECT_EQ(got.status().code(), StatusCode::kInternal) << message;
    EXPECT_NE(got.status().message().find(message), std::string::npos) << got.status().message();
  }
}

TEST(OpenpiBatchTest, TheServersDecoderReadsEveryRowBack) {
  std::vector<seam::v1::InferRequest> requests(3, Request());
  for (size_t i = 0; i < requests.size(); ++i) {
    requests[i].set_seed(100 + i);
    requests[i].mutable_observation()->set_prompt("task " + std::to_string(i));
  }
  requests[1].mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_NONE);
  Result<std::string> frame = EncodeOpenpiBatchObservation(requests);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  Result<OpenpiObservationSpec> spec = OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {"base", "wrist"}, 3);
  ASSERT_TRUE(spec.ok());
  Result<msgpack::object_handle> handle = UnpackOpenpiFrame(*frame);
  ASSERT_TRUE(handle.ok()) << handle.status().ToString();
  Result<OpenpiDecodedFrame> decoded = spec->DecodeFrame(handle->get(), 8);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_TRUE(decoded->batched);
  ASSERT_EQ(decoded->rows.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(decoded->rows[i].observation.prompt(), "task " + std::to_string(i));
    EXPECT_EQ(decoded->rows[i].seam.seed, 100 + i);
    EXPECT_EQ(decoded->rows[i].observation.images(0).pixels().data(),
              requests[i].observation().images(0).pixels().data());
  }
  EXPECT_EQ(decoded->rows[0].seam.method, "seam");
  EXPECT_EQ(decoded->rows[1].seam.method, "baseline");

  // A request openpi cannot carry names its element.
  requests[2].set_num_steps(3);
  frame = EncodeOpenpiBatchObservation(requests);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.status().message().rfind("batch[2]: num_steps", 0), 0u) << frame.status().message();
  EXPECT_FALSE(EncodeOpenpiBatchObservation({}).ok());
}

TEST(OpenpiBatchTest, ABatchedResultBecomesOneResponsePerRow) {
  std::vector<seam::v1::InferResponse> sent(2);
  for (size_t i = 0; i < sent.size(); ++i) {
    const float base = static_cast<float>(i) * 10.0f;
    *sent[i].mutable_actions() =
        MakeFloatTensor({base, base + 1, base + 2, base + 3, base + 4, base + 5}, {3, 2}, "actions").value();
    sent[i].set_chunk_id(40 + i);
    sent[i].mutable_timing()->set_batch_size(static_cast<int32_t>(2 + i));
    sent[i].mutable_guidance()->set_requested(seam::v1::GUIDANCE_METHOD_SEAM);
    sent[i].mutable_guidance()->set_applied(i == 0 ? seam::v1::GUIDANCE_METHOD_NONE : seam::v1::GUIDANCE_METHOD_SEAM);
  }
  OpenpiResultTiming timing;
  timing.infer_ms = 4.0;
  const std::string frame = EncodeOpenpiBatchResult(sent, {"first request of the row", "continue"}, timing);
  Result<std::vector<seam::v1::InferResponse>> got = DecodeOpenpiBatchResult(frame, 2);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ASSERT_EQ(got->size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ((*got)[i].actions().data(), sent[i].actions().data()) << i;
    EXPECT_EQ((*got)[i].actions().shape_size(), 2);
    EXPECT_EQ((*got)[i].chunk_id(), 40 + i);
    EXPECT_EQ((*got)[i].timing().batch_size(), static_cast<int32_t>(2 + i));
    EXPECT_EQ((*got)[i].timing().total_us(), 4000);
    EXPECT_EQ((*got)[i].guidance().applied(), sent[i].guidance().applied());
  }
  // The row count must match what was sent; a batch is not a single result.
  EXPECT_EQ(DecodeOpenpiBatchResult(frame, 3).status().code(), StatusCode::kInternal);
  EXPECT_EQ(DecodeOpenpiResult(frame).status().code(), StatusCode::kInternal);
  const std::string single = EncodeOpenpiResult(sent[0], timing, "continue");
  EXPECT_EQ(DecodeOpenpiBatchResult(single, 1).status().code(), StatusCode::kInternal);
}

TEST(OpenpiResultDecodingTest, ErrorFramesKeepTheServersCodeAndMessage) {
  Status s = OpenpiErrorStatus("INVALID_ARGUMENT: observation/state: missing (this bundle expects <f4 [8])");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "observation/state: missing (this bundle expects <f4 [8])");
  s = OpenpiErrorStatus("RESOURCE_EXHAUSTED: queue full");
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(s.message(), "queue full");
  s = OpenpiErrorStatus("KeyError: 'observation/image'");  // openpi's own server: a traceback
  EXPECT_EQ(s.code(), StatusCode::kUnknown);
  EXPECT_EQ(s.message(), "KeyError: 'observation/image'");
  s = OpenpiErrorStatus("INVALID_ARGUMENTS are not a code");
  EXPECT_EQ(s.code(), StatusCode::kUnknown);
  EXPECT_EQ(OpenpiErrorStatus("").code(), StatusCode::kUnknown);
}

TEST(OpenpiMetadataTest, TheServersMetadataFrame) {
  seam::v1::ModelMetadata model;
  model.set_model_name("tiny-test");
  model.set_horizon(10);
  model.set_real_action_dim(7);
  Result<OpenpiObservationSpec> spec = OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {"base"}, 3);
  ASSERT_TRUE(spec.ok());
  OpenpiMetadataInfo info;
  info.model = &model;
  info.keys = &spec->keys();
  info.robot_profile = "generic";
  info.default_method = "seam";
  info.execute_steps = 4;
  info.max_batch = 12;
  Result<OpenpiServerInfo> got = DecodeOpenpiMetadata(EncodeOpenpiMetadata(info));
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->model_name, "tiny-test");
  EXPECT_EQ(got->protocol, "openpi");
  EXPECT_EQ(got->horizon, 10);
  EXPECT_EQ(got->action_dim, 7);
  EXPECT_EQ(got->execute_steps, 4);
  EXPECT_EQ(got->max_batch, 12);
  // openpi's own server may send an empty map.
  got = DecodeOpenpiMetadata(std::string("\x80"));
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->horizon, 0);
  EXPECT_EQ(got->max_batch, 0);  // no batches
}

TEST(OpenpiTransportTest, ConnectFailsClearly) {
  // A port that listens but never answers the upgrade: the timeout ends the wait.
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::acceptor silent(ioc, {boost::asio::ip::make_address("127.0.0.1"), 0});
  OpenpiConnectOptions o;
  o.host = "127.0.0.1";
  o.port = silent.local_endpoint().port();
  o.timeout = std::chrono::milliseconds(300);
  const auto start = std::chrono::steady_clock::now();
  Result<std::unique_ptr<OpenpiTransport>> t = OpenpiTransport::Connect(o);
  const double waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kDeadlineExceeded) << t.status().ToString();
  EXPECT_GE(waited_s, 0.25);
  EXPECT_LT(waited_s, 5.0);

  // Nothing listens there any more.
  silent.close();
  t = OpenpiTransport::Connect(o);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kUnavailable) << t.status().ToString();

  o.port = 0;
  EXPECT_EQ(OpenpiTransport::Connect(o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace seam::load
