#include "server/openpi/openpi_wire.h"

#include <cstring>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

using Packer = MsgpackPacker;

void PackStr(Packer& pk, std::string_view s) { PackMsgpackStr(pk, s); }
void PackBin(Packer& pk, std::string_view s) { PackMsgpackBin(pk, s); }

// Packs with `fill` and unpacks, so tests read what msgpack::unpack really produces.
msgpack::object_handle Roundtrip(const std::function<void(Packer&)>& fill) {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  fill(pk);
  return msgpack::unpack(buffer.data(), buffer.size());
}

// An openpi-style ndarray, written by the library's own encoder (byte-string keys); the
// shape is packed as given, sign included.
msgpack::object_handle Ndarray(const std::string& dtype, const std::vector<int64_t>& shape, const std::string& data) {
  return Roundtrip([&](Packer& pk) { PackNumpyArray(pk, dtype, shape, data); });
}

template <typename T>
std::string Bytes(const std::vector<T>& values) {
  std::string s(values.size() * sizeof(T), '\0');
  if (!values.empty()) std::memcpy(s.data(), values.data(), s.size());  // data() may be null
  return s;
}

TEST(NumpyDtypeTest, ParsesNumpyStrings) {
  Result<NumpyDtype> f4 = ParseNumpyDtype("<f4");
  ASSERT_TRUE(f4.ok()) << f4.status().ToString();
  EXPECT_EQ(f4->kind, 'f');
  EXPECT_EQ(f4->itemsize, 4u);
  EXPECT_EQ(f4->str, "<f4");
  EXPECT_EQ(ParseNumpyDtype("|u1")->itemsize, 1u);
  EXPECT_EQ(ParseNumpyDtype("=f8")->itemsize, 8u);
  EXPECT_EQ(ParseNumpyDtype("<U5")->itemsize, 20u);  // characters, 4 bytes each
  EXPECT_EQ(ParseNumpyDtype("<M8[ns]")->kind, 'M');
  EXPECT_TRUE(ParseNumpyDtype(">u1").ok());  // one byte has no order to get wrong
  EXPECT_TRUE(IsNumericDtype(*ParseNumpyDtype("|b1")));
  EXPECT_TRUE(IsNumericDtype(*ParseNumpyDtype("<i2")));
  EXPECT_FALSE(IsNumericDtype(*ParseNumpyDtype("<f2")));
  EXPECT_FALSE(IsNumericDtype(*ParseNumpyDtype("<c8")));
  EXPECT_FALSE(IsNumericDtype(*ParseNumpyDtype("<U5")));
}

TEST(NumpyDtypeTest, RefusesBigEndianAndMalformed) {
  Result<NumpyDtype> be = ParseNumpyDtype(">f4");
  ASSERT_FALSE(be.ok());
  EXPECT_EQ(be.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(be.status().message(),
            "big-endian dtype '>f4' is not supported; send little-endian ('<f4', e.g. arr.astype('<f4'))");
  EXPECT_FALSE(ParseNumpyDtype("|f4").ok());
  for (const char* bad : {"", "<", "<f", "f4", "<f4x", "xf4", "<f99999999999999999999"}) {
    EXPECT_FALSE(ParseNumpyDtype(bad).ok()) << bad;
  }
  EXPECT_FALSE(ParseNumpyDtype(std::string_view("\0f4", 3)).ok());
}

TEST(NumpyArrayTest, ReadsElements) {
  msgpack::object_handle h = Ndarray("<i2", {2, 2}, Bytes(std::vector<int16_t>{-3, 0, 7, 32767}));
  Result<NumpyArray> a = ReadNumpyArray(h.get());
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->shape, (std::vector<int64_t>{2, 2}));
  ASSERT_EQ(a->element_count(), 4u);
  EXPECT_EQ(a->ElementAsDouble(0), -3.0);
  EXPECT_EQ(a->ElementAsDouble(3), 32767.0);

  h = Ndarray("<f8", {3}, Bytes(std::vector<double>{0.5, -1.25, 1e300}));
  a = ReadNumpyArray(h.get());
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->ElementAsDouble(1), -1.25);
  EXPECT_EQ(a->ElementAsDouble(2), 1e300);
  EXPECT_EQ(DescribeMsgpack(h.get()), "<f8 [3]");
}

TEST(NumpyArrayTest, RefusesMalformedArrays) {
  auto error = [](const msgpack::object_handle& h) {
    Result<NumpyArray> a = ReadNumpyArray(h.get());
    return a.ok() ? std::string("<read OK>") : a.status().message();
  };
  EXPECT_EQ(error(Ndarray("<f4", {3}, std::string(8, '\0'))), "ndarray <f4 [3] has 8 data bytes; it needs 12");
  EXPECT_EQ(error(Ndarray("<f4", {-1}, std::string(4, '\0'))), "ndarray shape must be non-negative ints; got <f4 [-1]");
  // A shape whose product wraps around 2^64 must not pass for a small one.
  const int64_t big = int64_t{1} << 62;
  EXPECT_EQ(error(Ndarray("|u1", {big, big, 0 + 4}, std::string())),
            "ndarray |u1 [4611686018427387904, 4611686018427387904, 4] has 0 data bytes; it needs more than 2^64");
  EXPECT_EQ(error(Roundtrip([](Packer& pk) { pk.pack_int(3); })),
            "expected an ndarray (a map with __ndarray__: true); got int");
  EXPECT_EQ(error(Roundtrip([](Packer& pk) {
              pk.pack_map(1);
              PackBin(pk, "__ndarray__");
              pk.pack_true();
            })),
            "ndarray without a dtype string");
}

TEST(NumericScalarTest, NativesNumpyScalarsAndZeroDimArrays) {
  msgpack::object_handle h = Roundtrip([](Packer& pk) { pk.pack_uint64(std::numeric_limits<uint64_t>::max()); });
  Result<NumericScalar> s = ReadNumericScalar(h.get());
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->kind, NumericScalar::Kind::kInteger);
  EXPECT_EQ(s->magnitude, std::numeric_limits<uint64_t>::max());

  h = Roundtrip([](Packer& pk) { pk.pack_int64(-5); });
  s = ReadNumericScalar(h.get());
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->negative);
  EXPECT_EQ(s->value, -5.0);

  h = Roundtrip([](Packer& pk) {
    pk.pack_map(3);
    PackBin(pk, "__npgeneric__");
    pk.pack_true();
    PackBin(pk, "data");
    pk.pack_true();
    PackBin(pk, "dtype");
    PackStr(pk, "|b1");
  });
  s = ReadNumericScalar(h.get());
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->kind, NumericScalar::Kind::kBool);
  EXPECT_EQ(s->magnitude, 1u);
  EXPECT_EQ(DescribeMsgpack(h.get()), "numpy scalar |b1");

  // A 0-d int64 array keeps every bit (2^62 + 1 is not a double).
  const int64_t exact = (int64_t{1} << 62) + 1;
  h = Ndarray("<i8", {}, Bytes(std::vector<int64_t>{exact}));
  s = ReadNumericScalar(h.get());
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->magnitude, static_cast<uint64_t>(exact));

  h = Roundtrip([](Packer& pk) { PackStr(pk, "1"); });
  EXPECT_FALSE(ReadNumericScalar(h.get()).ok());
  h = Ndarray("<i8", {1}, Bytes(std::vector<int64_t>{1}));
  EXPECT_FALSE(ReadNumericScalar(h.get()).ok());
}

TEST(MsgpackLookupTest, FindsStrAndBinKeysAndDescribes) {
  msgpack::object_handle h = Roundtrip([](Packer& pk) {
    pk.pack_map(3);
    PackStr(pk, "a");
    pk.pack_int(1);
    PackBin(pk, "b");
    pk.pack_int(2);
    pk.pack_int(7);  // a non-string key is skipped, not misread
    pk.pack_int(3);
  });
  ASSERT_NE(FindMsgpackKey(h.get(), "a"), nullptr);
  EXPECT_EQ(FindMsgpackKey(h.get(), "a")->via.u64, 1u);
  ASSERT_NE(FindMsgpackKey(h.get(), "b"), nullptr);
  EXPECT_EQ(FindMsgpackKey(h.get(), "b")->via.u64, 2u);
  EXPECT_EQ(FindMsgpackKey(h.get(), "c"), nullptr);
  EXPECT_EQ(DescribeMsgpack(h.get()), "map");

  msgpack::object_handle bin = Roundtrip([](Packer& pk) { PackBin(pk, "xyz"); });
  EXPECT_EQ(FindMsgpackKey(bin.get(), "a"), nullptr);
  EXPECT_EQ(DescribeMsgpack(bin.get()), "bin (3 bytes)");
}

// --- frames ----------------------------------------------------------------------------

std::string Packed(const std::function<void(Packer&)>& fill) {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  fill(pk);
  return std::string(buffer.data(), buffer.size());
}

TEST(OpenpiFrameTest, UnpackRefusesWhatIsNotAMsgpackMap) {
  EXPECT_TRUE(UnpackOpenpiFrame(Packed([](Packer& pk) { pk.pack_map(0); })).ok());
  Result<msgpack::object_handle> h = UnpackOpenpiFrame("\xc1");
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find("not msgpack"), std::string::npos) << h.status().message();
  h = UnpackOpenpiFrame(Packed([](Packer& pk) { pk.pack_array(1).pack(1); }));
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find("not a msgpack map (got array of 1)"), std::string::npos);
  // A header claiming more map entries than any observation has is refused before allocation.
  h = UnpackOpenpiFrame(std::string("\xdf\x7f\xff\xff\xff", 5));
  EXPECT_FALSE(h.ok());
}

TEST(OpenpiFrameTest, BatchRowsFollowOpenpisRule) {
  auto rows = [](const std::function<void(Packer&)>& fill) {
    const std::string bytes = Packed(fill);
    msgpack::object_handle h = msgpack::unpack(bytes.data(), bytes.size());
    Result<std::optional<std::vector<const msgpack::object*>>> r = OpenpiBatchRows(h.get());
    if (!r.ok()) return r.status().message();
    return r->has_value() ? "rows " + std::to_string((*r)->size()) : std::string("single");
  };
  EXPECT_EQ(rows([](Packer& pk) {
              PackOpenpiBatchHead(pk, 2);
              pk.pack_map(0);
              pk.pack_map(0);
            }),
            "rows 2");
  // Only a map whose only key is "batch" is a batch; anything else is one observation.
  EXPECT_EQ(rows([](Packer& pk) {
              pk.pack_map(2);
              PackStr(pk, "batch");
              pk.pack_array(0);
              PackStr(pk, "prompt");
              PackStr(pk, "x");
            }),
            "single");
  EXPECT_EQ(rows([](Packer& pk) {
              pk.pack_map(1);
              PackStr(pk, "prompt");
              PackStr(pk, "x");
            }),
            "single");
  EXPECT_EQ(rows([](Packer& pk) {
              pk.pack_map(1);
              PackStr(pk, "batch");
              PackStr(pk, "x");
            }),
            "batch: expected a list of observation maps; got str");
  EXPECT_EQ(rows([](Packer& pk) { PackOpenpiBatchHead(pk, 0); }), "batch: empty (send at least one observation)");
  EXPECT_EQ(rows([](Packer& pk) {
              PackOpenpiBatchHead(pk, 4);
              for (int i = 0; i < 3; ++i) pk.pack_map(0);
              pk.pack(7);
            }),
            "batch[3]: expected an observation map; got int");
}

TEST(OpenpiFrameTest, MetadataRoundTrips) {
  OpenpiMetadataFrame m;
  m.model_name = "tiny";
  m.model_version = "3";
  m.horizon = 50;
  m.action_dim = 7;
  m.execute_steps = 5;
  m.num_steps = 10;
  m.methods = {"baseline", "seam"};
  m.default_method = "seam";
  m.robot_profile = "libero";
  m.observation_keys = {{"observation/image", {-1, -1, 3}, "|u1", true}, {"prompt", {}, "str", false}};
  m.server = "seam-server 1.0";
  m.protocol = "openpi";
  m.max_batch = 16;
  m.seam_defaults = {0.3, 20, "all", 1, "exp", 3.0, "late", 4, 0.25};
  Result<OpenpiMetadataFrame> got = DecodeOpenpiMetadataFrame(EncodeOpenpiMetadataFrame(m));
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->model_name, "tiny");
  EXPECT_EQ(got->model_version, "3");
  EXPECT_EQ(got->horizon, 50);
  EXPECT_EQ(got->action_dim, 7);
  EXPECT_EQ(got->execute_steps, 5);
  EXPECT_EQ(got->num_steps, 10);
  EXPECT_EQ(got->methods, m.methods);
  EXPECT_EQ(got->robot_profile, "libero");
  EXPECT_EQ(got->max_batch, 16);
  EXPECT_DOUBLE_EQ(got->seam_defaults.lambda, 0.3);
  EXPECT_EQ(got->seam_defaults.window_start, 1);
  EXPECT_EQ(got->seam_defaults.row_profile, "exp");
  EXPECT_EQ(got->seam_defaults.schedule, "late");
  EXPECT_EQ(got->seam_defaults.late_steps, 4);
  EXPECT_DOUBLE_EQ(got->seam_defaults.gate, 0.25);
  ASSERT_EQ(got->observation_keys.size(), 2u);
  EXPECT_EQ(got->observation_keys[0].shape, (std::vector<int64_t>{-1, -1, 3}));
  EXPECT_EQ(got->observation_keys[1].dtype, "str");
  EXPECT_FALSE(got->observation_keys[1].required);

  const std::string wrong = Packed([](Packer& pk) {
    pk.pack_map(1);
    PackStr(pk, "horizon");
    PackStr(pk, "fifty");
  });
  Result<OpenpiMetadataFrame> bad = DecodeOpenpiMetadataFrame(wrong);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInternal);
  EXPECT_NE(bad.status().message().find("\"horizon\": expected an integer, got str"), std::string::npos);
}

TEST(OpenpiFrameTest, ResultsRoundTripSingleAndBatched) {
  OpenpiResultFrame single;
  single.action_shape = {2, 1};
  single.actions = Bytes(std::vector<float>{1.5f, -2.0f});
  single.infer_ms = 3.5;
  single.rows.push_back({9, 4, {"seam", "baseline", "no tail", 0.25, 3, "seam/reset"}});
  Result<OpenpiResultFrame> got = DecodeOpenpiResultFrame(EncodeOpenpiResultFrame(single));
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_FALSE(got->batched);
  EXPECT_EQ(got->actions, single.actions);
  EXPECT_EQ(got->action_shape, single.action_shape);
  EXPECT_DOUBLE_EQ(got->infer_ms, 3.5);
  EXPECT_FALSE(got->prev_total_ms.has_value());
  ASSERT_EQ(got->rows.size(), 1u);
  EXPECT_EQ(got->rows[0].chunk_id, 9u);
  EXPECT_EQ(got->rows[0].model_batch, 4);
  EXPECT_EQ(got->rows[0].seam.applied, "baseline");
  EXPECT_EQ(got->rows[0].seam.episode, "seam/reset");
  EXPECT_DOUBLE_EQ(got->rows[0].seam.lambda, 0.25);

  OpenpiResultFrame batch;
  batch.batched = true;
  batch.action_shape = {3, 1, 2};
  batch.actions = Bytes(std::vector<float>{1, 2, 3, 4, 5, 6});
  batch.prev_total_ms = 8.0;
  for (uint64_t i = 0; i < 3; ++i) batch.rows.push_back({i + 1, 3, {"seam", "seam", "", 0.1, 5, "continue"}});
  batch.rows[2].seam.episode = "the prompt changed";
  got = DecodeOpenpiResultFrame(EncodeOpenpiResultFrame(batch));
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_TRUE(got->batched);
  EXPECT_EQ(got->action_shape, batch.action_shape);
  EXPECT_EQ(got->prev_total_ms, 8.0);
  ASSERT_EQ(got->rows.size(), 3u);
  EXPECT_EQ(got->rows[1].chunk_id, 2u);
  EXPECT_EQ(got->rows[2].seam.episode, "the prompt changed");

  // A batched result whose per-row lists do not have B entries is the server's fault.
  const std::string short_list = Packed([&](Packer& pk) {
    pk.pack_map(2);
    PackStr(pk, "actions");
    PackNumpyArray(pk, "<f4", {3, 1, 2}, batch.actions);
    PackStr(pk, "chunk_id");
    pk.pack_array(2).pack(1).pack(2);
  });
  Result<OpenpiResultFrame> bad = DecodeOpenpiResultFrame(short_list);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInternal);
  EXPECT_NE(bad.status().message().find("\"chunk_id\": expected a list of 3 (one per row)"), std::string::npos)
      << bad.status().message();
}

}  // namespace
}  // namespace seam
