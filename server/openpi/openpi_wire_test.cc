#include "server/openpi/openpi_arrays.h"

#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

using Packer = msgpack::packer<msgpack::sbuffer>;

void PackStr(Packer& pk, std::string_view s) {
  pk.pack_str(static_cast<uint32_t>(s.size()));
  pk.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

void PackBin(Packer& pk, std::string_view s) {
  pk.pack_bin(static_cast<uint32_t>(s.size()));
  pk.pack_bin_body(s.data(), static_cast<uint32_t>(s.size()));
}

// Packs with `fill` and unpacks, so tests read what msgpack::unpack really produces.
msgpack::object_handle Roundtrip(const std::function<void(Packer&)>& fill) {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  fill(pk);
  return msgpack::unpack(buffer.data(), buffer.size());
}

// An openpi-style ndarray (byte-string keys); the shape is packed as given, sign included.
msgpack::object_handle Ndarray(const std::string& dtype, const std::vector<int64_t>& shape, const std::string& data) {
  return Roundtrip([&](Packer& pk) {
    pk.pack_map(4);
    PackBin(pk, "__ndarray__");
    pk.pack_true();
    PackBin(pk, "data");
    PackBin(pk, data);
    PackBin(pk, "dtype");
    PackStr(pk, dtype);
    PackBin(pk, "shape");
    pk.pack_array(static_cast<uint32_t>(shape.size()));
    for (int64_t d : shape) pk.pack_int64(d);
  });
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

}  // namespace
}  // namespace seam
