// make_seed_corpus: writes the fuzz targets' seed corpora, so the fuzzers start from valid
// inputs and explore near-valid ones instead of rediscovering the protobuf and file formats.
//
// Usage: make_seed_corpus <dir>   writes <dir>/fuzz_infer_request/*.pb (serialized
// seam.v1.InferRequest messages, one per guidance method and image encoding, all accepted
// by the fuzz target's tiny-bundle manifest) and <dir>/fuzz_image_decoder/* (small JPEG and
// PNG files in every colour layout the decoder handles). Deterministic; every file is a few
// KB at most. Exits non-zero if a file cannot be written or an image cannot be encoded.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "seam/v1/policy.pb.h"
#include "server/preprocess/test_images.h"

namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<uint8_t>;

bool WriteFile(const fs::path& path, const void* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) {
    std::fprintf(stderr, "make_seed_corpus: cannot write %s\n", path.c_str());
    return false;
  }
  return true;
}

Bytes Require(seam::Result<Bytes> encoded, const char* what) {
  if (!encoded.ok()) {
    std::fprintf(stderr, "make_seed_corpus: %s: %s\n", what, encoded.status().ToString().c_str());
    std::exit(1);
  }
  return std::move(encoded).value();
}

// One channel of the RGB test pattern, or the pattern with an alpha ramp appended.
Bytes WithChannels(const Bytes& rgb, int channels) {
  Bytes out;
  const size_t pixels = rgb.size() / 3;
  for (size_t i = 0; i < pixels; ++i) {
    if (channels == 1 || channels == 2) out.push_back(rgb[3 * i]);
    if (channels >= 3) out.insert(out.end(), rgb.begin() + 3 * i, rgb.begin() + 3 * i + 3);
    if (channels == 2 || channels == 4) out.push_back(static_cast<uint8_t>(i * 7));
  }
  return out;
}

template <typename T>
void SetTensor(seam::v1::Tensor* t, seam::v1::DataType dtype, std::initializer_list<int64_t> shape,
               const std::vector<T>& values) {
  t->set_dtype(dtype);
  for (int64_t d : shape) t->add_shape(d);
  t->set_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T)));
}

void AddPixels(seam::v1::Observation* obs, const std::string& camera, int width, int height, uint32_t seed) {
  auto* image = obs->add_images();
  image->set_camera(camera);
  SetTensor(image->mutable_pixels(), seam::v1::DATA_TYPE_UINT8, {height, width, 3},
            seam::test_images::TestPattern(width, height, seed));
}

void AddEncoded(seam::v1::Observation* obs, const std::string& camera, const Bytes& file) {
  auto* image = obs->add_images();
  image->set_camera(camera);
  image->set_encoded(std::string(file.begin(), file.end()));
}

void SetState(seam::v1::Observation* obs, bool float64) {
  std::vector<double> state = {0.1, -1.5, 0.0, 0.25, 0.5, -2.0, 15.0, 0.9};
  if (float64) {
    SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT64, {8}, state);
  } else {
    SetTensor(obs->mutable_state(), seam::v1::DATA_TYPE_FLOAT32, {8}, std::vector<float>(state.begin(), state.end()));
  }
}

std::vector<float> Ramp(size_t n, float scale) {
  std::vector<float> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = scale * static_cast<float>(static_cast<int>(i % 13) - 6) / 6.0f;
  return v;
}

// A previous_tail of `rows` x 7 robot-unit actions that the fuzz manifest accepts. Its
// gripper dim (6) has q01 == q99 == 0, so any value but 0 normalizes past
// kMaxNormalizedMagnitude and is refused; that refusal is for the fuzzer to find, not a seed.
std::vector<float> Tail(size_t rows, float scale) {
  constexpr size_t kDims = 7;
  std::vector<float> v = Ramp(rows * kDims, scale);
  for (size_t row = 0; row < rows; ++row) v[row * kDims + 6] = 0.0f;
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <corpus dir>\n", argv[0]);
    return 2;
  }
  const fs::path root = argv[1];
  const fs::path requests = root / "fuzz_infer_request";
  const fs::path images = root / "fuzz_image_decoder";
  fs::create_directories(requests);
  fs::create_directories(images);

  namespace ti = seam::test_images;
  const Bytes rgb = ti::TestPattern(24, 16, 1);
  const Bytes jpeg_rgb = Require(ti::EncodeJpeg(rgb.data(), 24, 16, 3, 80), "JPEG RGB");
  const Bytes jpeg_gray = Require(ti::EncodeJpeg(WithChannels(rgb, 1).data(), 24, 16, 1, 80), "JPEG gray");
  const Bytes png_rgb = Require(ti::EncodePng(rgb.data(), 24, 16, 3), "PNG RGB");
  const Bytes png_rgba = Require(ti::EncodePng(WithChannels(rgb, 4).data(), 24, 16, 4), "PNG RGBA");
  const Bytes png_gray = Require(ti::EncodePng(WithChannels(rgb, 1).data(), 24, 16, 1), "PNG gray");
  const Bytes png_gray_alpha = Require(ti::EncodePng(WithChannels(rgb, 2).data(), 24, 16, 2), "PNG GA");
  // 16-bit RGB without gAMA, 4x3: each row is a filter byte then 4·3·2 sample bytes.
  Bytes raw16;
  for (int y = 0; y < 3; ++y) {
    raw16.push_back(0);
    for (int i = 0; i < 4 * 3 * 2; ++i) raw16.push_back(static_cast<uint8_t>(y * 40 + i * 9));
  }
  const Bytes png_rgb16 = ti::HandmadePng(4, 3, 16, 2, raw16);

  bool ok = true;
  const std::pair<const char*, const Bytes*> files[] = {{"rgb.jpg", &jpeg_rgb},   {"gray.jpg", &jpeg_gray},
                                                        {"rgb.png", &png_rgb},    {"rgba.png", &png_rgba},
                                                        {"gray.png", &png_gray},  {"gray_alpha.png", &png_gray_alpha},
                                                        {"rgb16.png", &png_rgb16}};
  for (const auto& [name, bytes] : files) ok = WriteFile(images / name, bytes->data(), bytes->size()) && ok;

  std::vector<std::pair<std::string, seam::v1::InferRequest>> seeds;
  {  // Raw pixels on every camera, SEAM with a stateless tail.
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    AddPixels(obs, "base_0_rgb", 24, 16, 2);
    AddPixels(obs, "left_wrist_0_rgb", 16, 16, 3);
    AddPixels(obs, "right_wrist_0_rgb", 8, 20, 4);
    SetState(obs, false);
    obs->set_prompt("pick up the red block");
    auto* g = r.mutable_guidance();
    g->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
    g->set_lambda(0.2);
    g->set_window(10);
    g->set_dims("position");
    g->set_schedule("linear");
    SetTensor(r.mutable_previous_tail(), seam::v1::DATA_TYPE_FLOAT32, {10, 7}, Tail(10, 0.8f));
    r.set_inference_delay(2);
    r.set_seed(7);
    r.set_num_steps(5);
    r.set_request_id("seed-seam-pixels");
    seeds.emplace_back("seam_pixels_tail.pb", r);
  }
  {  // A JPEG camera, RTC against a session.
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    AddEncoded(obs, "base_0_rgb", jpeg_rgb);
    SetState(obs, true);
    obs->set_prompt("  open_the drawer\n");
    auto* g = r.mutable_guidance();
    g->set_method(seam::v1::GUIDANCE_METHOD_RTC);
    g->set_beta(2.5);
    g->set_schedule("exp");
    auto* s = r.mutable_session();
    s->set_session_id("robot-1");
    s->set_chunk_id(3);
    s->set_executed_actions(10);
    r.set_inference_delay(4);
    seeds.emplace_back("rtc_jpeg_session.pb", r);
  }
  {  // PNG with alpha, BID with explicit initial noise.
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    AddEncoded(obs, "left_wrist_0_rgb", png_rgba);
    SetState(obs, false);
    obs->set_prompt("stack the cups");
    auto* g = r.mutable_guidance();
    g->set_method(seam::v1::GUIDANCE_METHOD_BID);
    g->set_num_candidates(4);
    g->set_schedule("linear");
    SetTensor(r.mutable_initial_noise(), seam::v1::DATA_TYPE_FLOAT32, {50, 32}, Ramp(50 * 32, 1.5f));
    seeds.emplace_back("bid_png_noise.pb", r);
  }
  {  // Gray JPEG and gray PNG, the baseline, explicit dims, RTC without the Jacobian fields.
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    AddEncoded(obs, "right_wrist_0_rgb", jpeg_gray);
    AddEncoded(obs, "base_0_rgb", png_gray);
    SetState(obs, false);
    obs->set_prompt("wipe the table \xC3\xA9");
    r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_NONE);
    r.mutable_guidance()->set_dims("0,1,2");
    seeds.emplace_back("baseline_gray.pb", r);
  }
  {  // The 16-bit PNG, RTC without the Jacobian, a short tail.
    seam::v1::InferRequest r;
    auto* obs = r.mutable_observation();
    AddEncoded(obs, "base_0_rgb", png_rgb16);
    SetState(obs, true);
    obs->set_prompt("fold");
    r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN);
    SetTensor(r.mutable_previous_tail(), seam::v1::DATA_TYPE_FLOAT32, {3, 7}, Tail(3, 0.05f));
    r.set_inference_delay(3);
    seeds.emplace_back("rtcnojac_png16_tail.pb", r);
  }
  {  // Nothing but the state and a prompt: every default.
    seam::v1::InferRequest r;
    SetState(r.mutable_observation(), false);
    r.mutable_observation()->set_prompt("go");
    seeds.emplace_back("defaults.pb", r);
  }
  for (const auto& [name, request] : seeds) {
    const std::string bytes = request.SerializeAsString();
    ok = WriteFile(requests / name, bytes.data(), bytes.size()) && ok;
  }
  return ok ? 0 : 1;
}
