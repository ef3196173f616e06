#include "server/openpi/openpi_observation.h"
#include "server/openpi/openpi_wire.h"

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

// Observations are built the way openpi-client packs them (msgpack_numpy: byte-string keys
// inside ndarray maps, str keys at the top), packed to bytes and unpacked again, so Decode
// always sees what msgpack::unpack really produces.
using Packer = msgpack::packer<msgpack::sbuffer>;
// msgpack-c++'s pack_double writes a whole-valued double as an int; Python's msgpack never
// does, so Float() writes the float64 bytes itself.
class Writer : public Packer {
 public:
  explicit Writer(msgpack::sbuffer& buffer) : Packer(buffer), buffer_(buffer) {}
  void PackFloat64(double v) {
    uint64_t bits;
    std::memcpy(&bits, &v, sizeof(bits));
    char bytes[9] = {static_cast<char>(0xcb)};
    for (int i = 0; i < 8; ++i) bytes[1 + i] = static_cast<char>(bits >> (56 - 8 * i));
    buffer_.write(bytes, sizeof(bytes));
  }

 private:
  msgpack::sbuffer& buffer_;
};
using Value = std::function<void(Writer&)>;
using Entries = std::vector<std::pair<std::string, Value>>;

void PackStr(Writer& pk, std::string_view s) { PackMsgpackStr(pk, s); }
void PackBin(Writer& pk, std::string_view s) { PackMsgpackBin(pk, s); }

Value Str(std::string s) {
  return [s = std::move(s)](Writer& pk) { PackStr(pk, s); };
}
Value Bin(std::string s) {
  return [s = std::move(s)](Writer& pk) { PackBin(pk, s); };
}
Value Int(int64_t v) {
  return [v](Writer& pk) { pk.pack_int64(v); };
}
Value UInt(uint64_t v) {
  return [v](Writer& pk) { pk.pack_uint64(v); };
}
Value Float(double v) {
  return [v](Writer& pk) { pk.PackFloat64(v); };
}
Value Bool(bool v) {
  return [v](Writer& pk) { v ? pk.pack_true() : pk.pack_false(); };
}
Value Nil() {
  return [](Writer& pk) { pk.pack_nil(); };
}
Value List(std::vector<Value> items) {
  return [items = std::move(items)](Writer& pk) {
    pk.pack_array(static_cast<uint32_t>(items.size()));
    for (const Value& item : items) item(pk);
  };
}
Value Map(Entries entries) {
  return [entries = std::move(entries)](Writer& pk) {
    pk.pack_map(static_cast<uint32_t>(entries.size()));
    for (const auto& [key, value] : entries) {
      PackStr(pk, key);
      value(pk);
    }
  };
}

// An ndarray map with explicit bytes, for malformed cases. `bin_keys` false sends STR keys.
Value ArrayBytes(std::string dtype, std::vector<int64_t> shape, std::string data, bool bin_keys = true) {
  return [dtype = std::move(dtype), shape = std::move(shape), data = std::move(data), bin_keys](Writer& pk) {
    if (bin_keys) return PackNumpyArray(pk, dtype, shape, data);  // the wire library's encoder
    auto key = [&](std::string_view k) { PackStr(pk, k); };
    pk.pack_map(4);
    key("__ndarray__");
    pk.pack_true();
    key("data");
    PackBin(pk, data);
    key("dtype");
    PackStr(pk, dtype);
    key("shape");
    pk.pack_array(static_cast<uint32_t>(shape.size()));
    for (int64_t d : shape) pk.pack_int64(d);
  };
}

template <typename T>
std::string Bytes(const std::vector<T>& values) {
  std::string s(values.size() * sizeof(T), '\0');
  if (!values.empty()) std::memcpy(s.data(), values.data(), s.size());  // data() may be null
  return s;
}

template <typename T>
Value Array(std::string dtype, std::vector<int64_t> shape, std::vector<T> values) {
  return ArrayBytes(std::move(dtype), std::move(shape), Bytes(values));
}

Value NpScalar(std::string dtype, Value data) {
  return [dtype = std::move(dtype), data = std::move(data)](Writer& pk) {
    pk.pack_map(3);
    PackBin(pk, "__npgeneric__");
    pk.pack_true();
    PackBin(pk, "data");
    data(pk);
    PackBin(pk, "dtype");
    PackStr(pk, dtype);
  };
}

// A uint8 HWC image whose bytes are start, start + 1, ... (mod 256).
Value Image(int64_t h, int64_t w, uint8_t start = 0) {
  std::vector<uint8_t> px(static_cast<size_t>(h * w * 3));
  for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint8_t>(start + i);
  return Array("|u1", {h, w, 3}, px);
}

std::vector<double> Iota(size_t n, double start) {
  std::vector<double> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = start + static_cast<double>(i);
  return v;
}

struct Obs {
  Entries entries;
  Obs& Set(const std::string& key, Value value) {
    for (auto& [k, v] : entries) {
      if (k == key) {
        v = std::move(value);
        return *this;
      }
    }
    entries.emplace_back(key, std::move(value));
    return *this;
  }
  Obs& Erase(const std::string& key) {
    for (auto it = entries.begin(); it != entries.end(); ++it) {
      if (it->first == key) {
        entries.erase(it);
        break;
      }
    }
    return *this;
  }
};

Result<OpenpiDecoded> DecodeValue(const OpenpiObservationSpec& spec, const Value& value) {
  msgpack::sbuffer buffer;
  Writer pk(buffer);
  value(pk);
  msgpack::object_handle handle = msgpack::unpack(buffer.data(), buffer.size());
  return spec.Decode(handle.get());
}

Result<OpenpiDecoded> Decode(const OpenpiObservationSpec& spec, const Obs& obs) {
  return DecodeValue(spec, Map(obs.entries));
}

const std::vector<std::string> kCameras = {"base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"};

OpenpiObservationSpec Spec(OpenpiProfile profile, int state_dim, const std::vector<std::string>& cameras = kCameras) {
  Result<OpenpiObservationSpec> spec = OpenpiObservationSpec::Create(profile, cameras, state_dim);
  EXPECT_TRUE(spec.ok()) << spec.status().ToString();
  return std::move(spec).value();
}

// What openpi's LIBERO example sends: uint8 224-ish images, a float64 state, a str prompt.
Obs LiberoObs() {
  Obs obs;
  obs.Set("observation/image", Image(4, 5, 0))
      .Set("observation/wrist_image", Image(2, 3, 100))
      .Set("observation/state", Array("<f8", {8}, Iota(8, 0.5)))
      .Set("prompt", Str("put the bowl on the plate"));
  return obs;
}

std::vector<float> StateOf(const OpenpiDecoded& d) {
  const v1::Tensor& t = d.observation.state();
  std::vector<float> v(t.data().size() / sizeof(float));
  std::memcpy(v.data(), t.data().data(), v.size() * sizeof(float));
  return v;
}

std::string PixelsOf(const v1::CameraImage& image) { return image.pixels().data(); }

std::vector<int64_t> ShapeOf(const v1::Tensor& t) { return {t.shape().begin(), t.shape().end()}; }

// The message of a failed decode, or a marker that makes the comparison fail.
std::string ErrorOf(const Result<OpenpiDecoded>& r) {
  if (r.ok()) return "<decoded OK>";
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().ToString();
  return r.status().message();
}

// --- profiles and specs ---------------------------------------------------------------

TEST(OpenpiProfileTest, ParsesKnownNamesAndRefusesOthers) {
  EXPECT_EQ(*ParseOpenpiProfile(""), OpenpiProfile::kGeneric);
  EXPECT_EQ(*ParseOpenpiProfile("generic"), OpenpiProfile::kGeneric);
  EXPECT_EQ(*ParseOpenpiProfile("libero"), OpenpiProfile::kLibero);
  EXPECT_EQ(*ParseOpenpiProfile("droid"), OpenpiProfile::kDroid);
  EXPECT_EQ(*ParseOpenpiProfile("aloha"), OpenpiProfile::kAloha);
  for (OpenpiProfile p :
       {OpenpiProfile::kGeneric, OpenpiProfile::kLibero, OpenpiProfile::kDroid, OpenpiProfile::kAloha}) {
    EXPECT_EQ(*ParseOpenpiProfile(OpenpiProfileName(p)), p);
  }
  Result<OpenpiProfile> bad = ParseOpenpiProfile("Libero");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message(), "unknown openpi profile 'Libero' (known: generic, libero, droid, aloha)");
}

TEST(OpenpiSpecTest, LiberoNeedsAnEightValueState) {
  Result<OpenpiObservationSpec> spec = OpenpiObservationSpec::Create(OpenpiProfile::kLibero, kCameras, 7);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(spec.status().message(),
            "openpi profile 'libero' sends a state of 8 values (observation/state [8]); this bundle's state_dim is 7");
}

TEST(OpenpiSpecTest, AlohaNeedsThreeCameras) {
  Result<OpenpiObservationSpec> spec =
      OpenpiObservationSpec::Create(OpenpiProfile::kAloha, {"base_0_rgb", "left_wrist_0_rgb"}, 14);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().message(),
            "openpi profile 'aloha' fills 3 cameras (images/cam_high, images/cam_left_wrist, images/cam_right_wrist); "
            "this bundle has 2 (base_0_rgb, left_wrist_0_rgb)");
}

TEST(OpenpiSpecTest, RefusesOtherMismatches) {
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kDroid, {"base_0_rgb"}, 8).ok());
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kDroid, kCameras, 7).ok());
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kAloha, kCameras, 8).ok());
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, kCameras, 0).ok());
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {"a", "a"}, 4).ok());
  EXPECT_FALSE(OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {""}, 4).ok());
  EXPECT_TRUE(OpenpiObservationSpec::Create(OpenpiProfile::kGeneric, {}, 4).ok());
}

TEST(OpenpiSpecTest, KeysDescribeWhatClientsSend) {
  OpenpiObservationSpec droid = Spec(OpenpiProfile::kDroid, 8);
  const std::vector<OpenpiKey>& keys = droid.keys();
  ASSERT_EQ(keys.size(), 5u);
  EXPECT_EQ(keys[0].name, "observation/exterior_image_1_left");
  EXPECT_EQ(keys[0].kind, OpenpiKey::Kind::kImage);
  EXPECT_EQ(keys[0].camera, "base_0_rgb");
  EXPECT_EQ(keys[0].shape, (std::vector<int64_t>{-1, -1, 3}));
  EXPECT_EQ(keys[0].dtype, "|u1");
  EXPECT_TRUE(keys[0].required);
  EXPECT_EQ(keys[1].camera, "left_wrist_0_rgb");
  EXPECT_EQ(keys[2].name, "observation/joint_position");
  EXPECT_EQ(keys[2].shape, std::vector<int64_t>{7});
  EXPECT_EQ(keys[2].state_offset, 0);
  EXPECT_EQ(keys[2].dtype, "<f4");
  EXPECT_EQ(keys[3].name, "observation/gripper_position");
  EXPECT_EQ(keys[3].state_offset, 7);
  EXPECT_EQ(keys[4].name, "prompt");
  EXPECT_EQ(keys[4].kind, OpenpiKey::Kind::kPrompt);
  EXPECT_EQ(keys[4].dtype, "str");
  EXPECT_TRUE(keys[4].shape.empty());

  OpenpiObservationSpec aloha = Spec(OpenpiProfile::kAloha, 14);
  ASSERT_EQ(aloha.keys().size(), 6u);
  EXPECT_EQ(aloha.keys()[0].name, "images/cam_high");
  EXPECT_EQ(aloha.keys()[0].path, (std::vector<std::string>{"images", "cam_high"}));
  EXPECT_EQ(aloha.keys()[3].name, "images/cam_low");
  EXPECT_FALSE(aloha.keys()[3].required);
  EXPECT_TRUE(aloha.keys()[3].camera.empty());
  EXPECT_EQ(aloha.keys()[4].name, "state");

  OpenpiObservationSpec generic = Spec(OpenpiProfile::kGeneric, 5);
  ASSERT_EQ(generic.keys().size(), 5u);
  EXPECT_EQ(generic.keys()[2].name, "observation/right_wrist_0_rgb");
  EXPECT_FALSE(generic.keys()[2].required);
  EXPECT_EQ(generic.keys()[3].shape, std::vector<int64_t>{5});
}

// --- layouts ---------------------------------------------------------------------------

TEST(OpenpiDecodeTest, Libero) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("extra/ignored", Str("whatever")));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  const v1::Observation& obs = d->observation;
  ASSERT_EQ(obs.images_size(), 2);
  EXPECT_EQ(obs.images(0).camera(), "base_0_rgb");
  EXPECT_EQ(obs.images(0).pixels().dtype(), v1::DATA_TYPE_UINT8);
  EXPECT_EQ(ShapeOf(obs.images(0).pixels()), (std::vector<int64_t>{4, 5, 3}));
  EXPECT_EQ(PixelsOf(obs.images(0))[7], 7);
  EXPECT_EQ(obs.images(1).camera(), "left_wrist_0_rgb");
  EXPECT_EQ(ShapeOf(obs.images(1).pixels()), (std::vector<int64_t>{2, 3, 3}));
  EXPECT_EQ(static_cast<uint8_t>(PixelsOf(obs.images(1))[0]), 100);
  EXPECT_EQ(obs.state().dtype(), v1::DATA_TYPE_FLOAT32);
  EXPECT_EQ(ShapeOf(obs.state()), std::vector<int64_t>{8});
  EXPECT_EQ(StateOf(*d), (std::vector<float>{0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f, 7.5f}));
  EXPECT_EQ(obs.prompt(), "put the bowl on the plate");
  EXPECT_FALSE(d->seam.executed.has_value());
  EXPECT_FALSE(d->seam.reset);
}

TEST(OpenpiDecodeTest, GenericLeavesOutCamerasNotSent) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kGeneric, 3);
  Obs obs;
  obs.Set("observation/right_wrist_0_rgb", Image(2, 2, 9))
      .Set("observation/base_0_rgb", Image(3, 2, 1))
      .Set("observation/state", List({Int(1), Float(2.5), Int(-3)}))
      .Set("prompt", Str("go"));
  Result<OpenpiDecoded> d = Decode(spec, obs);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  ASSERT_EQ(d->observation.images_size(), 2);
  EXPECT_EQ(d->observation.images(0).camera(), "base_0_rgb");  // bundle order, not map order
  EXPECT_EQ(d->observation.images(1).camera(), "right_wrist_0_rgb");
  EXPECT_EQ(StateOf(*d), (std::vector<float>{1.0f, 2.5f, -3.0f}));
}

TEST(OpenpiDecodeTest, DroidConcatenatesJointsThenGripper) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kDroid, 8);
  Obs obs;
  obs.Set("observation/gripper_position", Array("<f8", {1}, std::vector<double>{0.25}))
      .Set("observation/wrist_image_left", Image(2, 2, 50))
      .Set("observation/joint_position", Array("<f4", {7}, std::vector<float>{1, 2, 3, 4, 5, 6, 7}))
      .Set("observation/exterior_image_1_left", Image(2, 2, 10))
      .Set("prompt", Str("pick"));
  Result<OpenpiDecoded> d = Decode(spec, obs);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(StateOf(*d), (std::vector<float>{1, 2, 3, 4, 5, 6, 7, 0.25f}));
  ASSERT_EQ(d->observation.images_size(), 2);
  EXPECT_EQ(d->observation.images(0).camera(), "base_0_rgb");
  EXPECT_EQ(static_cast<uint8_t>(PixelsOf(d->observation.images(0))[0]), 10);
  EXPECT_EQ(d->observation.images(1).camera(), "left_wrist_0_rgb");
  EXPECT_EQ(static_cast<uint8_t>(PixelsOf(d->observation.images(1))[0]), 50);

  // openpi lifts a scalar gripper position to [1]: a NumPy scalar, a float, a 0-d array.
  for (const Value& gripper :
       {NpScalar("<f8", Float(0.75)), Float(0.75), Array("<f8", {}, std::vector<double>{0.75})}) {
    Result<OpenpiDecoded> s = Decode(spec, Obs(obs).Set("observation/gripper_position", gripper));
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    EXPECT_EQ(StateOf(*s).back(), 0.75f);
  }
}

TEST(OpenpiDecodeTest, AlohaNestedImagesAndCamLowIgnored) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kAloha, 14);
  Obs obs;
  obs.Set("images", Map({{"cam_low", Str("not even an image")},
                         {"cam_right_wrist", Image(2, 2, 30)},
                         {"cam_high", Image(2, 2, 10)},
                         {"cam_left_wrist", Image(2, 2, 20)}}))
      .Set("state", Array("<f4", {14}, std::vector<float>(14, 1.5f)))
      .Set("prompt", Str("fold"));
  Result<OpenpiDecoded> d = Decode(spec, obs);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  ASSERT_EQ(d->observation.images_size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(d->observation.images(i).camera(), kCameras[static_cast<size_t>(i)]);
    EXPECT_EQ(static_cast<uint8_t>(PixelsOf(d->observation.images(i))[0]), 10 * (i + 1));
  }
  EXPECT_EQ(StateOf(*d), std::vector<float>(14, 1.5f));

  EXPECT_EQ(
      ErrorOf(Decode(spec, Obs(obs).Set("images", Map({{"cam_high", Image(2, 2)}, {"cam_left_wrist", Image(2, 2)}})))),
      "images/cam_right_wrist: missing (this bundle expects an image, |u1 [H, W, 3])");
  EXPECT_EQ(ErrorOf(Decode(spec, Obs(obs).Set("images", List({Image(2, 2)})))),
            "images: expected a map of name to image; got array of 1");
  EXPECT_EQ(ErrorOf(Decode(spec, Obs(obs).Erase("images"))),
            "images/cam_high: missing (this bundle expects an image, |u1 [H, W, 3])");
}

// --- images ----------------------------------------------------------------------------

TEST(OpenpiImageTest, ChwIsTransposedToHwc) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  // [3, H=2, W=2]: channel c, row y, column x holds 100 c + 10 y + x.
  std::vector<uint8_t> chw;
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) chw.push_back(static_cast<uint8_t>(100 * c + 10 * y + x));
  Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("observation/image", Array("|u1", {3, 2, 2}, chw)));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  const v1::CameraImage& image = d->observation.images(0);
  EXPECT_EQ(ShapeOf(image.pixels()), (std::vector<int64_t>{2, 2, 3}));
  const std::string px = PixelsOf(image);
  ASSERT_EQ(px.size(), 12u);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x)
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(static_cast<uint8_t>(px[static_cast<size_t>((y * 2 + x) * 3 + c)]), 100 * c + 10 * y + x)
            << "y " << y << " x " << x << " c " << c;
      }
}

TEST(OpenpiImageTest, ThreeByThreeEndsIsTakenAsHwc) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  std::vector<uint8_t> px(3 * 4 * 3);
  for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint8_t>(i);
  Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("observation/image", Array("|u1", {3, 4, 3}, px)));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(ShapeOf(d->observation.images(0).pixels()), (std::vector<int64_t>{3, 4, 3}));
  EXPECT_EQ(PixelsOf(d->observation.images(0)), Bytes(px));
}

TEST(OpenpiImageTest, FloatImagesAreScaledRoundedAndClamped) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  const std::vector<double> values = {0.0, 1.0, 0.5, -0.25, 1.75, 0.0019};  // [1, 2, 3]
  const std::string expected = {0, static_cast<char>(255), static_cast<char>(127), 0, static_cast<char>(255), 0};
  std::vector<float> as_f4(values.begin(), values.end());
  for (const Value& image : {Array("<f8", {1, 2, 3}, values), Array("<f4", {1, 2, 3}, as_f4)}) {
    Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("observation/image", image));
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    EXPECT_EQ(d->observation.images(0).pixels().dtype(), v1::DATA_TYPE_UINT8);
    EXPECT_EQ(PixelsOf(d->observation.images(0)), expected);
  }
  // A float CHW image is transposed too: [3, 1, 2].
  Result<OpenpiDecoded> chw =
      Decode(spec, LiberoObs().Set("observation/image", Array("<f4", {3, 1, 2}, std::vector<float>{0, 1, 0, 1, 0, 1})));
  ASSERT_TRUE(chw.ok()) << chw.status().ToString();
  const std::string hwc = {0, 0, 0, static_cast<char>(255), static_cast<char>(255), static_cast<char>(255)};
  EXPECT_EQ(PixelsOf(chw->observation.images(0)), hwc);
}

TEST(OpenpiImageTest, Errors) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  const std::string expectation =
      "observation/image: expected an image, uint8 or float in [0, 1], shaped [H, W, 3] or [3, H, W]; got ";
  auto error = [&](Value image) {
    return ErrorOf(Decode(spec, LiberoObs().Set("observation/image", std::move(image))));
  };

  EXPECT_EQ(error(Array("<f4", {224, 224, 4}, std::vector<float>(224 * 224 * 4))), expectation + "<f4 [224, 224, 4]");
  EXPECT_EQ(error(Array("<i8", {2, 2, 3}, std::vector<int64_t>(12))), expectation + "<i8 [2, 2, 3]");
  EXPECT_EQ(error(Array("|u1", {4, 3}, std::vector<uint8_t>(12))), expectation + "|u1 [4, 3]");
  EXPECT_EQ(error(Array("|u1", {0, 4, 3}, std::vector<uint8_t>())), expectation + "|u1 [0, 4, 3]");
  EXPECT_EQ(error(Str("jpeg?")), expectation + "str");
  EXPECT_EQ(error(ArrayBytes(">f4", {1, 1, 3}, std::string(12, '\0'))),
            "observation/image: big-endian dtype '>f4' is not supported; send little-endian ('<f4', e.g. "
            "arr.astype('<f4'))");
  EXPECT_EQ(error(ArrayBytes("|u1", {2, 2, 3}, std::string(11, '\0'))),
            "observation/image: ndarray |u1 [2, 2, 3] has 11 data bytes; it needs 12");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(error(Array("<f8", {1, 1, 3}, std::vector<double>{nan, 0.5, -inf})),
            "observation/image: 2 pixel values are not finite");
  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Erase("observation/wrist_image"))),
            "observation/wrist_image: missing (this bundle expects an image, |u1 [H, W, 3])");
}

TEST(OpenpiImageTest, NdarrayWithStrKeysIsAccepted) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  Result<OpenpiDecoded> d =
      Decode(spec, LiberoObs().Set("observation/image", ArrayBytes("|u1", {1, 1, 3}, "abc", /*bin_keys=*/false)));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(PixelsOf(d->observation.images(0)), "abc");
}

// --- state -----------------------------------------------------------------------------

TEST(OpenpiStateTest, AcceptsNumericDtypesAndLists) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  const std::vector<float> expected = {0, 1, 2, 3, 4, 5, 6, 7};
  for (const Value& state :
       {Array("<f4", {8}, expected), Array("=f8", {8}, Iota(8, 0)),
        Array("<i8", {8}, std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6, 7}),
        Array("|u1", {8}, std::vector<uint8_t>{0, 1, 2, 3, 4, 5, 6, 7}),
        List({Int(0), Int(1), Float(2), UInt(3), Int(4), Float(5), NpScalar("<f8", Float(6)), Int(7)})}) {
    Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("observation/state", state));
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    EXPECT_EQ(StateOf(*d), expected);
  }
}

TEST(OpenpiStateTest, Errors) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  auto error = [&](Value state) {
    return ErrorOf(Decode(spec, LiberoObs().Set("observation/state", std::move(state))));
  };
  const std::string expectation =
      "observation/state: expected 8 numbers (an ndarray [8] of a float or int dtype, or a list); got ";

  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Erase("observation/state"))),
            "observation/state: missing (this bundle expects <f4 [8])");
  EXPECT_EQ(error(Array("<f4", {7}, std::vector<float>(7))), expectation + "<f4 [7]");
  EXPECT_EQ(error(Array("<f4", {1, 8}, std::vector<float>(8))), expectation + "<f4 [1, 8]");
  EXPECT_EQ(error(Array("|b1", {8}, std::vector<uint8_t>(8))), expectation + "|b1 [8]");
  EXPECT_EQ(error(List({Int(1), Int(2)})), expectation + "array of 2");
  EXPECT_EQ(error(List({Int(0), Int(1), Int(2), Int(3), Int(4), Int(5), Int(6), Str("7")})),
            expectation + "array of 8");
  EXPECT_EQ(error(Float(1.0)), expectation + "float");
  EXPECT_EQ(error(ArrayBytes(">f8", {8}, std::string(64, '\0'))),
            "observation/state: big-endian dtype '>f8' is not supported; send little-endian ('<f8', e.g. "
            "arr.astype('<f8'))");
  EXPECT_EQ(error(ArrayBytes("<f4", {8}, std::string(28, '\0'))),
            "observation/state: ndarray <f4 [8] has 28 data bytes; it needs 32");

  std::vector<double> v = Iota(8, 0);
  v[2] = std::numeric_limits<double>::quiet_NaN();
  v[5] = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(error(Array("<f8", {8}, v)), "observation/state: 2 values are not finite");
  v = Iota(8, 0);
  v[0] = 1e300;
  EXPECT_EQ(error(Array("<f8", {8}, v)), "observation/state: 1 value is too large for float32");

  OpenpiObservationSpec droid = Spec(OpenpiProfile::kDroid, 8);
  Obs obs;
  obs.Set("observation/exterior_image_1_left", Image(2, 2))
      .Set("observation/wrist_image_left", Image(2, 2))
      .Set("observation/joint_position", Array("<f4", {7}, std::vector<float>(7)))
      .Set("prompt", Str("x"));
  EXPECT_EQ(ErrorOf(Decode(droid, obs)), "observation/gripper_position: missing (this bundle expects <f4 [1])");
  EXPECT_EQ(ErrorOf(Decode(droid, Obs(obs).Set("observation/gripper_position", Bool(true)))),
            "observation/gripper_position: expected 1 number (an ndarray [1] of a float or int dtype, or a list); "
            "got bool");
}

// --- prompt ----------------------------------------------------------------------------

TEST(OpenpiPromptTest, StrBytesAndNumpyStr) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  const std::string text = "open the dr\xc3\xa1wer";  // "á" in UTF-8
  for (const Value& prompt : {Str(text), Bin(text), NpScalar("<U15", Str(text))}) {
    Result<OpenpiDecoded> d = Decode(spec, LiberoObs().Set("prompt", prompt));
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    EXPECT_EQ(d->observation.prompt(), text);
  }
}

TEST(OpenpiPromptTest, Errors) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Set("prompt", Bin("ab\xff")))), "prompt: not valid UTF-8 (at byte 2)");
  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Set("prompt", Str("\xc3")))), "prompt: not valid UTF-8 (at byte 0)");
  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Set("prompt", Int(3)))),
            "prompt: expected a str (or UTF-8 bytes); got int");
  EXPECT_EQ(ErrorOf(Decode(spec, LiberoObs().Erase("prompt"))), "prompt: missing (this bundle expects a str)");
}

// --- the map itself --------------------------------------------------------------------

TEST(OpenpiDecodeTest, NotAMap) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  EXPECT_EQ(ErrorOf(DecodeValue(spec, List({Int(1), Int(2)}))),
            "the observation is not a msgpack map (got array of 2)");
  EXPECT_EQ(ErrorOf(DecodeValue(spec, Nil())), "the observation is not a msgpack map (got nil)");
  // An ndarray is a map too, but not an observation: the first required key is missing.
  EXPECT_EQ(ErrorOf(DecodeValue(spec, Array("|u1", {1}, std::vector<uint8_t>{1}))),
            "observation/image: missing (this bundle expects an image, |u1 [H, W, 3])");
}

// --- SEAM keys -------------------------------------------------------------------------

TEST(OpenpiSeamKeysTest, NativeValues) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  Result<OpenpiDecoded> d = Decode(spec, LiberoObs()
                                             .Set("seam/executed", Int(5))
                                             .Set("seam/method", Str("rtc"))
                                             .Set("seam/reset", Bool(true))
                                             .Set("seam/seed", UInt(uint64_t{1} << 63)));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->seam.executed, 5);
  EXPECT_EQ(d->seam.method, "rtc");
  EXPECT_TRUE(d->seam.reset);
  EXPECT_EQ(d->seam.seed, uint64_t{1} << 63);
}

TEST(OpenpiSeamKeysTest, NumpyScalarsIntResetAndNil) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  Result<OpenpiDecoded> d = Decode(spec, LiberoObs()
                                             .Set("seam/executed", NpScalar("<i8", Int(3)))
                                             .Set("seam/method", NpScalar("<U4", Str("none")))
                                             .Set("seam/reset", NpScalar("|b1", Bool(true)))
                                             .Set("seam/seed", NpScalar("<u8", UInt(42))));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->seam.executed, 3);
  EXPECT_EQ(d->seam.method, "none");
  EXPECT_TRUE(d->seam.reset);
  EXPECT_EQ(d->seam.seed, 42u);

  d = Decode(spec, LiberoObs().Set("seam/reset", Int(1)).Set("seam/executed", Int(0)));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_TRUE(d->seam.reset);
  EXPECT_EQ(d->seam.executed, 0);
  d = Decode(spec,
             LiberoObs().Set("seam/reset", Int(0)).Set("seam/executed", Array("<i8", {}, std::vector<int64_t>{4})));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_FALSE(d->seam.reset);
  EXPECT_EQ(d->seam.executed, 4);

  d = Decode(spec, LiberoObs().Set("seam/executed", Nil()).Set("seam/seed", Nil()).Set("seam/method", Nil()));
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_FALSE(d->seam.executed.has_value());
  EXPECT_FALSE(d->seam.seed.has_value());
  EXPECT_FALSE(d->seam.method.has_value());
}

TEST(OpenpiSeamKeysTest, Errors) {
  OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  auto error = [&](const std::string& key, Value v) {
    return ErrorOf(Decode(spec, LiberoObs().Set(key, std::move(v))));
  };
  EXPECT_EQ(error("seam/executed", Int(-1)),
            "seam/executed: expected an int >= 0 (actions executed of the last chunk); got int");
  EXPECT_EQ(error("seam/executed", Float(2.0)),
            "seam/executed: expected an int >= 0 (actions executed of the last chunk); got float");
  EXPECT_EQ(error("seam/executed", Int(int64_t{1} << 40)),
            "seam/executed: expected an int >= 0 (actions executed of the last chunk); got int");
  EXPECT_EQ(error("seam/executed", NpScalar("<f8", Float(1.0))),
            "seam/executed: expected an int >= 0 (actions executed of the last chunk); got numpy scalar <f8");
  EXPECT_EQ(error("seam/reset", Int(2)), "seam/reset: expected a bool (or 0 / 1); got int");
  EXPECT_EQ(error("seam/reset", Str("yes")), "seam/reset: expected a bool (or 0 / 1); got str");
  EXPECT_EQ(error("seam/seed", Int(-3)), "seam/seed: expected an int >= 0; got int");
  EXPECT_EQ(error("seam/method", Int(1)), "seam/method: expected a str (or UTF-8 bytes); got int");
  EXPECT_EQ(error("seam/excuted", Int(1)),
            "seam/excuted: unknown SEAM key (known: seam/executed, seam/method, seam/reset, seam/seed)");
}

// --- batched frames --------------------------------------------------------------------

Result<OpenpiDecodedFrame> DecodeFrame(const OpenpiObservationSpec& spec, const Value& value, int max_batch = 8) {
  msgpack::sbuffer buffer;
  Writer pk(buffer);
  value(pk);
  msgpack::object_handle handle = msgpack::unpack(buffer.data(), buffer.size());
  return spec.DecodeFrame(handle.get(), max_batch);
}

Value Batch(const std::vector<Obs>& rows) {
  std::vector<Value> items;
  for (const Obs& obs : rows) items.push_back(Map(obs.entries));
  return Map({{"batch", List(std::move(items))}});
}

TEST(OpenpiFrameDecodeTest, ABatchDecodesEveryRowInOrder) {
  const OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  std::vector<Obs> rows(4, LiberoObs());
  for (size_t i = 0; i < rows.size(); ++i) {
    rows[i].Set("prompt", Str("task " + std::to_string(i))).Set("seam/seed", UInt(i));
  }
  rows[2].Set("seam/reset", Bool(true));
  Result<OpenpiDecodedFrame> frame = DecodeFrame(spec, Batch(rows));
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_TRUE(frame->batched);
  ASSERT_EQ(frame->rows.size(), 4u);
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(frame->rows[i].observation.prompt(), "task " + std::to_string(i));
    EXPECT_EQ(frame->rows[i].seam.seed, i);
    EXPECT_EQ(frame->rows[i].seam.reset, i == 2);
  }
  // A single observation is one row, not batched.
  frame = DecodeFrame(spec, Map(LiberoObs().entries));
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_FALSE(frame->batched);
  EXPECT_EQ(frame->rows.size(), 1u);
}

TEST(OpenpiFrameDecodeTest, RefusalsNameTheElementAndTheLimit) {
  const OpenpiObservationSpec spec = Spec(OpenpiProfile::kLibero, 8);
  std::vector<Obs> rows(4, LiberoObs());
  rows[3].Erase("observation/state");
  auto error = [&](const Value& v, int max_batch = 8) {
    Result<OpenpiDecodedFrame> r = DecodeFrame(spec, v, max_batch);
    if (r.ok()) return std::string("<decoded OK>");
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    return r.status().message();
  };
  EXPECT_EQ(error(Batch(rows)), "batch[3]: observation/state: missing (this bundle expects <f4 [8])");
  rows[3] = LiberoObs();
  rows[1].Set("seam/excuted", Int(5));
  EXPECT_EQ(error(Batch(rows)).rfind("batch[1]: seam/excuted: unknown SEAM key", 0), 0u);
  rows[1] = LiberoObs();
  EXPECT_EQ(error(Batch(rows), 3), "batch: 4 observations, more than this server's --openpi-max-batch 3");
  EXPECT_EQ(error(Batch(rows), 4), "<decoded OK>");
  EXPECT_EQ(error(Batch({})), "batch: empty (send at least one observation)");
  EXPECT_EQ(error(Map({{"batch", Str("x")}})), "batch: expected a list of observation maps; got str");
  EXPECT_EQ(error(Map({{"batch", List({Map(LiberoObs().entries), Int(3)})}})),
            "batch[1]: expected an observation map; got int");
}

}  // namespace
}  // namespace seam
