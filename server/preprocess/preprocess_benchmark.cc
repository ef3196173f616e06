// Microbenchmarks of observation preprocessing (Google Benchmark), against the issue's
// target of <= 1 ms per observation. Run:
//   build/server/preprocess/preprocess_benchmark [--benchmark_format=json]
// The full-observation cases run three cameras through ObservationPreprocessor at π0.5's
// sizes (224², 200 tokens, 8-dim state in the prompt); the stage cases split that cost.
#include <benchmark/benchmark.h>

#include <memory>
#include <vector>

#include "server/preprocess/image_decoder.h"
#include "server/preprocess/image_resize.h"
#include "server/preprocess/observation_preprocessor.h"
#include "server/preprocess/test_images.h"

namespace seam {
namespace {

constexpr const char* kCameras[3] = {"base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"};

std::unique_ptr<ObservationPreprocessor> Pi05Preprocessor() {
  PreprocessorConfig config;
  config.cameras = {kCameras[0], kCameras[1], kCameras[2]};
  config.image_size = 224;
  config.max_tokens = 200;
  config.state_dim = 8;
  config.state_input = "discrete_in_prompt";
  config.state_q01.assign(8, -1.0f);
  config.state_q99.assign(8, 1.0f);
  return ObservationPreprocessor::Create(config, std::make_shared<ByteTokenizer>()).value();
}

// Three distinct frames so no cache effect flatters the numbers.
struct Frames {
  Frames(int width, int height, bool jpeg) {
    for (uint32_t k = 0; k < 3; ++k) {
      pixels[k] = test_images::TestPattern(width, height, k);
      if (jpeg) encoded[k] = test_images::EncodeJpeg(pixels[k].data(), width, height, 3, 90).value();
    }
    for (size_t k = 0; k < 3; ++k) {
      RawImage image;
      image.camera = kCameras[k];
      if (jpeg) {
        image.encoded = encoded[k].data();
        image.encoded_size = encoded[k].size();
      } else {
        image.pixels = pixels[k].data();
        image.pixels_size = pixels[k].size();
        image.height = height;
        image.width = width;
        image.channels = 3;
      }
      observation.images.push_back(image);
    }
    observation.state = {0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, 1.0};
    observation.prompt = "pick up the red block and put it in the bowl";
  }
  std::vector<uint8_t> pixels[3];
  std::vector<uint8_t> encoded[3];
  RawObservation observation;
};

void RunObservation(benchmark::State& state, int width, int height, bool jpeg) {
  const auto preprocessor = Pi05Preprocessor();
  const Frames frames(width, height, jpeg);
  PreprocessedObservation out;  // reused, as a batching caller would
  for (auto _ : state) {
    const Status status = preprocessor->PreprocessInto(frames.observation, &out);
    if (!status.ok()) {
      state.SkipWithError(status.ToString().c_str());
      return;
    }
    benchmark::DoNotOptimize(out.images.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());  // observations
}

void BM_Observation_3x224x224_Raw(benchmark::State& state) { RunObservation(state, 224, 224, false); }
void BM_Observation_3x640x480_Raw(benchmark::State& state) { RunObservation(state, 640, 480, false); }
void BM_Observation_3x640x480_Jpeg(benchmark::State& state) { RunObservation(state, 640, 480, true); }
// Frames resized client-side to 224², as openpi's client does before sending.
void BM_Observation_3x224x224_Jpeg(benchmark::State& state) { RunObservation(state, 224, 224, true); }
BENCHMARK(BM_Observation_3x224x224_Raw)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Observation_3x224x224_Jpeg)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Observation_3x640x480_Raw)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Observation_3x640x480_Jpeg)->Unit(benchmark::kMicrosecond);

// Stages, one image each; and a request with no cameras (state, prompt, three black slots).
void BM_ResizeWithPad(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  const int height = static_cast<int>(state.range(1));
  const auto rgb = test_images::TestPattern(width, height, 0);
  std::vector<float> out(3 * 224 * 224);
  for (auto _ : state) {
    ResizeWithPad(rgb.data(), width, height, 224, out.data());
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ResizeWithPad)->Args({224, 224})->Args({640, 480})->Args({1280, 720})->Unit(benchmark::kMicrosecond);

void BM_DecodeJpeg640x480(benchmark::State& state) {
  const auto rgb = test_images::TestPattern(640, 480, 0);
  const auto jpeg = test_images::EncodeJpeg(rgb.data(), 640, 480, 3, 90).value();
  RgbImage image;
  for (auto _ : state) {
    const Status status = DecodeImageInto(jpeg.data(), jpeg.size(), &image);
    if (!status.ok()) {
      state.SkipWithError(status.ToString().c_str());
      return;
    }
    benchmark::DoNotOptimize(image.pixels.data());
  }
  state.counters["jpeg_kB"] = static_cast<double>(jpeg.size()) / 1024.0;
}
BENCHMARK(BM_DecodeJpeg640x480)->Unit(benchmark::kMicrosecond);

void BM_Observation_NoCameras(benchmark::State& state) {
  const auto preprocessor = Pi05Preprocessor();
  RawObservation observation;
  observation.state = {0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, 1.0};
  observation.prompt = "pick up the red block and put it in the bowl";
  PreprocessedObservation out;
  for (auto _ : state) {
    benchmark::DoNotOptimize(preprocessor->PreprocessInto(observation, &out));
  }
}
BENCHMARK(BM_Observation_NoCameras)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace seam

BENCHMARK_MAIN();
