#include "tools/seam_bench/load_generator.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <thread>
#include <utility>

#include "client/client_lib/default_observation.h"
#include "client/client_lib/tensor_codec.h"
#include "common/host_port.h"
#include "common/strings.h"
#include "proto/guidance_methods.h"
#include "tools/seam_bench/openpi_transport.h"

namespace seam::load {
namespace {

using Clock = std::chrono::steady_clock;

constexpr LoadMethod kAllMethods[] = {LoadMethod::kBaseline, LoadMethod::kSeam,          LoadMethod::kSeamPaper,
                                      LoadMethod::kRtc,      LoadMethod::kRtcNoJacobian, LoadMethod::kBid};
constexpr int kMaxCameras = 3;
constexpr double kMixTolerance = 1e-6;

std::vector<std::string_view> SplitCommas(std::string_view text) {
  std::vector<std::string_view> out;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    out.push_back(Trim(text.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

std::optional<LoadMethod> MethodByName(std::string_view name) {
  const GuidanceMethodInfo* info = FindServerGuidanceMethod(name);
  for (LoadMethod m : kAllMethods) {
    if (info != nullptr && ToGuidanceMethod(m) == info->method) return m;
  }
  return std::nullopt;
}

// SplitMix64's finalizer: decorrelates the per-robot seeds drawn from one --seed.
uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// The seed of a robot's own RNG (method draws and noise seeds).
uint64_t RobotSeed(uint64_t seed, int level, int robot) {
  return Mix64(Mix64(Mix64(seed) + static_cast<uint64_t>(level)) + static_cast<uint64_t>(robot));
}

// Separates the version stream from the robot's RNG: "VERSIONS" in ASCII.
constexpr uint64_t kVersionStreamSalt = 0x56455253494f4e53ULL;

// A uniform double in [0, 1) from 53 random bits: the same on every standard library.
double UnitDouble(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// What all robots of one level share. Counters are atomics; the window fields are
// guarded by `mutex`.
struct LevelState {
  LevelState(PolicyClient& c, const seam::v1::ModelMetadata& m, const LoadOptions& o, int level, int robot_count)
      : client(c), metadata(m), options(o), level_index(level), robots(robot_count) {}

  PolicyClient& client;
  const seam::v1::ModelMetadata& metadata;
  const LoadOptions& options;
  const int level_index;
  const int robots;

  std::mutex mutex;
  std::condition_variable window_cv;
  int warmed = 0;
  bool window_open = false;
  Clock::time_point window_start;
  Clock::time_point window_end;  // duration mode

  std::condition_variable finished_cv;
  int finished = 0;

  std::atomic<int64_t> claimed{0};
  std::atomic<int64_t> warmup_done{0};
  std::atomic<int64_t> warmup_errors{0};
  std::atomic<int64_t> measured_done{0};
  std::atomic<int64_t> ok{0};
  std::atomic<int64_t> errors{0};
  ErrorDigest failures;  // every failed request's code, and the first message of each

  // Waits until every robot has warmed up; the last to arrive opens the window.
  void ArriveAndWait() {
    std::unique_lock<std::mutex> lock(mutex);
    if (++warmed == robots) {
      window_open = true;
      window_start = Clock::now();
      window_end =
          window_start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.duration_s));
      window_cv.notify_all();
      return;
    }
    window_cv.wait(lock, [&] { return window_open; });
  }

  void MarkFinished() {
    std::lock_guard<std::mutex> lock(mutex);
    ++finished;
    finished_cv.notify_all();
  }
};

struct RobotResult {
  Status status;
  std::vector<RequestSample> samples;
  Clock::time_point stop;
};

class Robot {
 public:
  Robot(LevelState& level, int index)
      : level_(level),
        options_(level.options),
        index_(index),
        horizon_(level.metadata.horizon()),
        real_dims_(level.metadata.real_action_dim()),
        execute_steps_(EffectiveExecuteSteps(level.options, level.metadata)),
        image_size_(EffectiveImageSize(level.options, level.metadata)),
        rng_(RobotSeed(options_.seed, level.level_index, index)),
        versions_(options_.version_mix, VersionDrawSeed(options_.seed, level.level_index, index)) {}

  RobotResult Run() {
    RobotResult result;
    result.status = Prepare();
    if (result.status.ok()) {
      for (int i = 0; i < options_.warmup && result.status.ok(); ++i) {
        result.status = Step(/*measured=*/false, nullptr);
      }
    }
    level_.ArriveAndWait();  // even after a failure, so the other robots are not stuck
    if (result.status.ok()) result.status = MeasuredLoop(result);
    result.stop = stop_;
    if (options_.mode == ChainMode::kSession && !session_id_.empty()) {
      (void)level_.client.EndSession(session_id_, options_.deadline);
    }
    openpi_.reset();  // closes the connection, ending its server session
    level_.MarkFinished();
    return result;
  }

 private:
  Status Prepare() {
    ApplyModelSelector(options_.model, &request_);
    auto* obs = request_.mutable_observation();
    obs->set_prompt(EffectivePrompt(options_, level_.metadata));
    const int size = image_size_;
    const int cameras = std::min(kMaxCameras, level_.metadata.cameras_size());
    std::vector<uint8_t> pixels(static_cast<size_t>(size) * static_cast<size_t>(size) * 3);
    for (int c = 0; c < cameras; ++c) {
      for (size_t i = 0; i < pixels.size(); ++i) {
        pixels[i] =
            static_cast<uint8_t>((i * 31 + static_cast<size_t>(c) * 71 + static_cast<size_t>(index_) * 17) % 253);
      }
      auto* image = obs->add_images();
      image->set_camera(level_.metadata.cameras(c));
      SEAM_ASSIGN_OR_RETURN(*image->mutable_pixels(), MakeImageTensor(pixels, size, size, "observation.images"));
    }
    state_.assign(static_cast<size_t>(std::max(0, level_.metadata.state_dim())), 0.0f);
    if (openpi()) return ConnectOpenpi();
    if (options_.mode == ChainMode::kSession) return StartNewSession();
    return Status::Ok();
  }

  bool openpi() const { return options_.protocol == LoadProtocol::kOpenpi; }

  // A new connection is a new server session: its first request is not joined.
  Status ConnectOpenpi() {
    openpi_.reset();
    SEAM_ASSIGN_OR_RETURN(const HostPort target, SplitHostPort(options_.openpi_target, "--openpi-target"));
    OpenpiConnectOptions connect;
    connect.host = target.host;
    connect.port = target.port;
    connect.query = "execute=" + std::to_string(execute_steps_);
    if (options_.control_hz > 0) {
      // The robot pauses K / control_hz between a reply and its next request; tell the
      // server that this is not an episode boundary (twice the pause, at least its 2 s).
      const double pause_ms = 1000.0 * static_cast<double>(execute_steps_) / options_.control_hz;
      connect.query += "&gap_ms=" + std::to_string(std::max<int64_t>(2000, static_cast<int64_t>(2.0 * pause_ms)));
    }
    connect.api_key = options_.openpi_api_key;
    connect.timeout = options_.deadline;
    Result<std::unique_ptr<OpenpiTransport>> transport = OpenpiTransport::Connect(connect);
    if (!transport.ok()) return transport.status().WithContext("robot " + std::to_string(index_));
    openpi_ = std::move(transport).value();
    if (options_.openpi_batch > openpi_->server_info().max_batch) {
      return FailedPreconditionError("robot " + std::to_string(index_) + ": --openpi-batch " +
                                     std::to_string(options_.openpi_batch) + " is more than the server takes (" +
                                     std::to_string(openpi_->server_info().max_batch) + " rows per frame)");
    }
    return Status::Ok();
  }

  Status StartNewSession() {
    if (!session_id_.empty()) (void)level_.client.EndSession(session_id_, options_.deadline);
    session_id_.clear();
    Result<seam::v1::StartSessionResponse> session = level_.client.StartSession("", options_.deadline);
    if (!session.ok()) {
      return session.status().WithContext("robot " + std::to_string(index_) + ": StartSession");
    }
    session_id_ = session->session_id();
    last_chunk_id_ = 0;
    has_chunk_ = false;
    return Status::Ok();
  }

  // Changes a few pixels of every image and the state, so no two requests are equal.
  Status VaryObservation() {
    const uint64_t n = request_counter_;
    auto* obs = request_.mutable_observation();
    const size_t size = static_cast<size_t>(image_size_);
    const size_t row = n % size;
    const size_t pixels_changed = std::min<size_t>(size, 8);
    for (int c = 0; c < obs->images_size(); ++c) {
      std::string* data = obs->mutable_images(c)->mutable_pixels()->mutable_data();
      for (size_t k = 0; k < pixels_changed * 3; ++k) {
        (*data)[row * size * 3 + k] =
            static_cast<char>(static_cast<uint8_t>(n * 37 + static_cast<uint64_t>(c) * 11 + k));
      }
    }
    for (size_t i = 0; i < state_.size(); ++i) {
      state_[i] = 0.1f + 0.05f * static_cast<float>(std::sin(0.3 * static_cast<double>(n) + static_cast<double>(i)));
    }
    SEAM_ASSIGN_OR_RETURN(*obs->mutable_state(),
                          MakeFloatTensor(state_, {static_cast<int64_t>(state_.size())}, "observation.state"));
    return Status::Ok();
  }

  void SetPrior() {
    if (openpi()) {
      request_.clear_prior();
      return;
    }
    if (options_.mode == ChainMode::kTail) {
      if (tail_.has_value()) {
        *request_.mutable_previous_tail() = *tail_;
      } else {
        request_.clear_prior();
      }
      return;
    }
    seam::v1::SessionProgress* s = request_.mutable_session();
    s->set_session_id(session_id_);
    s->set_chunk_id(has_chunk_ ? last_chunk_id_ : 0);
    s->set_executed_actions(has_chunk_ ? execute_steps_ : 0);
  }

  // Keeps what the next request sends about this reply's chunk (over openpi, nothing: the
  // server keeps it).
  Status TakeChunk(const seam::v1::InferResponse& response) {
    if (openpi()) return Status::Ok();
    if (options_.mode == ChainMode::kSession) {
      last_chunk_id_ = response.chunk_id();
      has_chunk_ = true;
      return Status::Ok();
    }
    const int rows = horizon_ - execute_steps_;
    if (rows <= 0) {
      tail_.reset();
      return Status::Ok();
    }
    SEAM_ASSIGN_OR_RETURN(std::vector<float> actions,
                          ReadFloatTensor(response.actions(), "InferResponse.actions", {horizon_, real_dims_}));
    const size_t offset = static_cast<size_t>(execute_steps_) * static_cast<size_t>(real_dims_);
    SEAM_ASSIGN_OR_RETURN(seam::v1::Tensor tail, MakeFloatTensor(actions.data() + offset, actions.size() - offset,
                                                                 {rows, real_dims_}, "previous_tail"));
    tail_ = std::move(tail);
    return Status::Ok();
  }

  // When the next request may go out: K / control_hz after the last reply.
  std::optional<Clock::time_point> PacedSend() const {
    if (options_.control_hz <= 0 || !last_reply_.has_value()) return std::nullopt;
    return *last_reply_ + std::chrono::duration_cast<Clock::duration>(
                              std::chrono::duration<double>(static_cast<double>(execute_steps_) / options_.control_hz));
  }

  // One request and reply, recorded in `samples` when measured.
  Status Step(bool measured, std::vector<RequestSample>* samples) {
    if (std::optional<Clock::time_point> send = PacedSend()) std::this_thread::sleep_until(*send);
    const LoadMethod method = DrawMethod(options_.mix, UnitDouble(rng_));
    const seam::v1::GuidanceMethod guidance = ToGuidanceMethod(method);
    request_.mutable_guidance()->set_method(guidance);
    request_.set_seed(rng_());
    request_.set_request_id("load-l" + std::to_string(level_.level_index) + "-r" + std::to_string(index_) + "-" +
                            std::to_string(request_counter_));
    SEAM_RETURN_IF_ERROR(VaryObservation());
    ++request_counter_;
    RequestSample sample;
    sample.method = std::string(LoadMethodName(method));
    if (!options_.version_mix.empty()) request_.set_model_version(versions_.Next());
    sample.requested_version = request_.model_version();

    // A robot whose session (over openpi: connection) could not be started again tries once
    // more per request; while it has none, its requests fail with that call's code.
    const bool reconnect =
        openpi() ? !openpi_ || !openpi_->connected() : options_.mode == ChainMode::kSession && session_id_.empty();
    if (reconnect) {
      const Clock::time_point start = Clock::now();
      const Status started = openpi() ? ConnectOpenpi() : StartNewSession();
      if (!started.ok()) {
        last_reply_ = Clock::now();
        level_.failures.Record(started);
        sample.code = started.code();
        sample.latency_ms = std::chrono::duration<double, std::milli>(*last_reply_ - start).count();
        Record(measured, samples, std::move(sample));
        return Status::Ok();
      }
    }
    SetPrior();
    if (openpi() && options_.openpi_batch > 1) return StepBatch(measured, samples, sample, guidance);

    const Clock::time_point start = Clock::now();
    Result<seam::v1::InferResponse> response =
        openpi() ? openpi_->Infer(request_, options_.deadline) : level_.client.Infer(request_, options_.deadline);
    const Clock::time_point end = Clock::now();
    last_reply_ = end;

    sample.latency_ms = std::chrono::duration<double, std::milli>(end - start).count();
    if (response.ok()) {
      const seam::v1::ServerTiming& t = response->timing();
      sample.server = ServerTimingUs{t.queue_us(),    t.preprocess_us(), t.prefix_us(), t.denoise_us(),
                                     t.guidance_us(), t.total_us(),      t.batch_size()};
      sample.guidance_skipped =
          response->guidance().applied() != guidance || !response->guidance().skipped_reason().empty();
      sample.model_version = response->model_version();
      SEAM_RETURN_IF_ERROR(TakeChunk(*response).WithContext("robot " + std::to_string(index_)));
    } else {
      level_.failures.Record(response.status());
      sample.code = response.status().code();
      // The server no longer has the chunk this robot reports against (the session was
      // evicted, another replica answered, or a reply the client gave up on moved it on):
      // start over with a new session, as a robot would.
      if (!openpi() && options_.mode == ChainMode::kSession &&
          (sample.code == StatusCode::kNotFound || sample.code == StatusCode::kFailedPrecondition)) {
        (void)StartNewSession();
      }
    }
    Record(measured, samples, std::move(sample));
    return Status::Ok();
  }

  // --openpi-batch N: N copies of the request, each with its own seed and id, as one
  // batched frame; each row is a sample with the frame's latency.
  Status StepBatch(bool measured, std::vector<RequestSample>* samples, const RequestSample& base,
                   seam::v1::GuidanceMethod guidance) {
    std::vector<seam::v1::InferRequest> rows(static_cast<size_t>(options_.openpi_batch), request_);
    for (size_t i = 1; i < rows.size(); ++i) {
      rows[i].set_seed(rng_());
      rows[i].set_request_id(request_.request_id() + "-" + std::to_string(i));
    }
    const Clock::time_point start = Clock::now();
    Result<std::vector<seam::v1::InferResponse>> responses = openpi_->InferBatch(rows, options_.deadline);
    const Clock::time_point end = Clock::now();
    last_reply_ = end;
    for (size_t i = 0; i < rows.size(); ++i) {
      RequestSample sample = base;
      sample.latency_ms = std::chrono::duration<double, std::milli>(end - start).count();
      if (responses.ok()) {
        const seam::v1::InferResponse& r = (*responses)[i];
        const seam::v1::ServerTiming& t = r.timing();
        sample.server = ServerTimingUs{0, 0, 0, 0, 0, t.total_us(), t.batch_size()};
        sample.guidance_skipped = r.guidance().applied() != guidance || !r.guidance().skipped_reason().empty();
      } else {
        sample.code = responses.status().code();
      }
      Record(measured, samples, std::move(sample));
    }
    return Status::Ok();
  }

  void Record(bool measured, std::vector<RequestSample>* samples, RequestSample sample) {
    const bool ok = sample.code == StatusCode::kOk;
    if (measured) {
      level_.measured_done.fetch_add(1);
      (ok ? level_.ok : level_.errors).fetch_add(1);
      samples->push_back(std::move(sample));
    } else {
      level_.warmup_done.fetch_add(1);
      if (!ok) level_.warmup_errors.fetch_add(1);
    }
  }

  Status MeasuredLoop(RobotResult& result) {
    const bool by_count = options_.requests_per_level > 0;
    Clock::time_point window_end;
    {
      std::lock_guard<std::mutex> lock(level_.mutex);
      window_end = level_.window_end;
    }
    while (true) {
      if (by_count) {
        // A batched openpi frame claims its rows.
        const int64_t rows = openpi() ? options_.openpi_batch : 1;
        if (level_.claimed.fetch_add(rows) >= options_.requests_per_level) break;
      } else {
        const std::optional<Clock::time_point> send = PacedSend();
        if (send.has_value() && *send >= window_end) {
          std::this_thread::sleep_until(window_end);
          break;
        }
        if (Clock::now() >= window_end) break;
      }
      SEAM_RETURN_IF_ERROR(Step(/*measured=*/true, &result.samples));
    }
    stop_ = Clock::now();
    return Status::Ok();
  }

  LevelState& level_;
  const LoadOptions& options_;
  const int index_;
  const int horizon_;
  const int real_dims_;
  const int execute_steps_;
  const int image_size_;
  std::mt19937_64 rng_;
  VersionSampler versions_;  // --version-mix draws, a stream apart from rng_

  seam::v1::InferRequest request_;
  std::vector<float> state_;
  uint64_t request_counter_ = 0;
  std::optional<Clock::time_point> last_reply_;
  Clock::time_point stop_ = Clock::now();
  // Tail mode.
  std::optional<seam::v1::Tensor> tail_;
  // Session mode.
  std::string session_id_;
  uint64_t last_chunk_id_ = 0;
  bool has_chunk_ = false;
  // openpi: this robot's connection, and with it its server session.
  std::unique_ptr<OpenpiTransport> openpi_;
};

}  // namespace

std::string_view LoadMethodName(LoadMethod method) {
  return GuidanceMethodNameOr(ToGuidanceMethod(method), "baseline");
}

seam::v1::GuidanceMethod ToGuidanceMethod(LoadMethod method) {
  switch (method) {
    case LoadMethod::kBaseline: return seam::v1::GUIDANCE_METHOD_NONE;
    case LoadMethod::kSeam: return seam::v1::GUIDANCE_METHOD_SEAM;
    case LoadMethod::kSeamPaper: return seam::v1::GUIDANCE_METHOD_SEAM_PAPER;
    case LoadMethod::kRtc: return seam::v1::GUIDANCE_METHOD_RTC;
    case LoadMethod::kRtcNoJacobian: return seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN;
    case LoadMethod::kBid: return seam::v1::GUIDANCE_METHOD_BID;
  }
  return seam::v1::GUIDANCE_METHOD_NONE;
}

Result<std::vector<MixEntry>> ParseMix(std::string_view text) {
  const std::string whole(text);
  const auto error = [&](std::string_view token, const std::string& why) {
    return InvalidArgumentError("--mix '" + whole + "': '" + std::string(token) + "': " + why);
  };
  if (Trim(text).empty()) return InvalidArgumentError("--mix is empty");
  std::vector<MixEntry> mix;
  double sum = 0.0;
  for (std::string_view token : SplitCommas(text)) {
    if (token.empty()) return InvalidArgumentError("--mix '" + whole + "': empty entry");
    const size_t eq = token.find('=');
    const std::string_view name = Trim(token.substr(0, eq));
    const std::optional<LoadMethod> method = MethodByName(name);
    if (!method.has_value()) {
      return error(token, "unknown method '" + std::string(name) + "' (known: " + JoinedGuidanceMethodNames() + ")");
    }
    for (const MixEntry& earlier : mix) {
      if (earlier.method == *method) return error(token, "method listed twice");
    }
    double fraction = 1.0;
    if (eq != std::string_view::npos) {
      const std::string value(Trim(token.substr(eq + 1)));
      char* end = nullptr;
      errno = 0;
      fraction = std::strtod(value.c_str(), &end);
      if (value.empty() || end != value.c_str() + value.size() || errno != 0 || !std::isfinite(fraction)) {
        return error(token, "'" + value + "' is not a number");
      }
      if (fraction < 0.0 || fraction > 1.0) return error(token, "fraction must be in [0, 1]");
    }
    sum += fraction;
    mix.push_back(MixEntry{*method, fraction});
  }
  if (std::abs(sum - 1.0) > kMixTolerance) {
    return InvalidArgumentError("--mix '" + whole + "': fractions sum to " + std::to_string(sum) + ", not 1");
  }
  return mix;
}

std::string MixString(const std::vector<MixEntry>& mix) {
  std::string out;
  for (const MixEntry& e : mix) {
    if (!out.empty()) out += ',';
    char fraction[32];
    std::snprintf(fraction, sizeof(fraction), "%g", e.fraction);
    out += std::string(LoadMethodName(e.method)) + "=" + fraction;
  }
  return out;
}

LoadMethod DrawMethod(const std::vector<MixEntry>& mix, double u) {
  double cumulative = 0.0;
  const MixEntry* last_positive = nullptr;
  for (const MixEntry& e : mix) {
    if (e.fraction <= 0.0) continue;
    last_positive = &e;
    cumulative += e.fraction;
    if (u < cumulative) return e.method;
  }
  if (last_positive != nullptr) return last_positive->method;
  return mix.empty() ? LoadMethod::kBaseline : mix.front().method;
}

Result<std::vector<VersionWeight>> ParseVersionMix(std::string_view text) {
  const std::string whole(text);
  const auto error = [&](std::string_view token, const std::string& why) {
    return InvalidArgumentError("--version-mix '" + whole + "': '" + std::string(token) + "': " + why);
  };
  if (Trim(text).empty()) return InvalidArgumentError("--version-mix is empty");
  std::vector<VersionWeight> mix;
  for (std::string_view token : SplitCommas(text)) {
    if (token.empty()) return InvalidArgumentError("--version-mix '" + whole + "': empty entry");
    const size_t eq = token.find('=');
    const std::string version_text(Trim(token.substr(0, eq)));
    // Digits only: strtoll would also take "+12" or " 12", which no version directory is named.
    const bool digits = !version_text.empty() && version_text.find_first_not_of("0123456789") == std::string::npos;
    errno = 0;
    const long long version = digits ? std::strtoll(version_text.c_str(), nullptr, 10) : 0;
    if (!digits || errno != 0 || version < 1) {
      return error(token, "version '" + version_text + "' is not a positive integer");
    }
    for (const VersionWeight& earlier : mix) {
      if (earlier.version == version) return error(token, "version listed twice");
    }
    double weight = 1.0;
    if (eq != std::string_view::npos) {
      const std::string value(Trim(token.substr(eq + 1)));
      char* end = nullptr;
      errno = 0;
      weight = std::strtod(value.c_str(), &end);
      if (value.empty() || end != value.c_str() + value.size() || errno != 0 || !std::isfinite(weight)) {
        return error(token, "weight '" + value + "' is not a number");
      }
      if (weight <= 0.0) return error(token, "weight must be > 0 (leave the version out instead)");
    }
    mix.push_back(VersionWeight{static_cast<int64_t>(version), weight});
  }
  return mix;
}

std::string VersionMixString(const std::vector<VersionWeight>& mix) {
  std::string out;
  for (const VersionWeight& e : mix) {
    if (!out.empty()) out += ',';
    char weight[32];
    std::snprintf(weight, sizeof(weight), "%g", e.weight);
    out += std::to_string(e.version) + "=" + weight;
  }
  return out;
}

int64_t DrawVersion(const std::vector<VersionWeight>& mix, double u) {
  double total = 0.0;
  for (const VersionWeight& e : mix) total += e.weight;
  // Scaling u rather than each weight keeps the comparison exact for weights that sum to 1.
  const double target = u * total;
  double cumulative = 0.0;
  for (const VersionWeight& e : mix) {
    cumulative += e.weight;
    if (target < cumulative) return e.version;
  }
  return mix.empty() ? 0 : mix.back().version;
}

VersionSampler::VersionSampler(std::vector<VersionWeight> mix, uint64_t seed) : mix_(std::move(mix)), rng_(seed) {}

int64_t VersionSampler::Next() { return mix_.empty() ? 0 : DrawVersion(mix_, UnitDouble(rng_)); }

uint64_t VersionDrawSeed(uint64_t seed, int level, int robot) {
  return Mix64(RobotSeed(seed, level, robot) ^ kVersionStreamSalt);
}

Status CheckSameRequestShape(const seam::v1::ModelMetadata& first, int64_t first_version,
                             const seam::v1::ModelMetadata& other, int64_t other_version) {
  const auto differ = [&](const std::string& field, const std::string& a, const std::string& b) {
    return FailedPreconditionError("--version-mix: version " + std::to_string(other_version) + " has " + field + " " +
                                   b + " but version " + std::to_string(first_version) + " " + a +
                                   ": one load's requests cannot fit both");
  };
  if (other.horizon() != first.horizon()) {
    return differ("horizon", std::to_string(first.horizon()), std::to_string(other.horizon()));
  }
  if (other.real_action_dim() != first.real_action_dim()) {
    return differ("real_action_dim", std::to_string(first.real_action_dim()), std::to_string(other.real_action_dim()));
  }
  if (other.state_dim() != first.state_dim()) {
    return differ("state_dim", std::to_string(first.state_dim()), std::to_string(other.state_dim()));
  }
  const auto cameras = [](const seam::v1::ModelMetadata& m) {
    std::string out;
    for (const std::string& c : m.cameras()) out += (out.empty() ? "" : ",") + c;
    return "[" + out + "]";
  };
  if (cameras(other) != cameras(first)) return differ("cameras", cameras(first), cameras(other));
  return Status::Ok();
}

Result<std::vector<int>> ParseConcurrencyList(std::string_view text) {
  const std::string whole(text);
  std::vector<int> levels;
  for (std::string_view token : SplitCommas(text)) {
    const std::string value(token);
    char* end = nullptr;
    errno = 0;
    const long parsed = std::strtol(value.c_str(), &end, 10);
    if (value.empty() || end != value.c_str() + value.size() || errno != 0 || parsed < 1 || parsed > kMaxConcurrency) {
      return InvalidArgumentError("--concurrency '" + whole + "': '" + value + "' is not an integer in [1, " +
                                  std::to_string(kMaxConcurrency) + "]");
    }
    levels.push_back(static_cast<int>(parsed));
  }
  return levels;
}

std::string_view ChainModeName(ChainMode mode) { return mode == ChainMode::kSession ? "session" : "tail"; }

Result<ChainMode> ParseChainMode(std::string_view text) {
  if (text == "session") return ChainMode::kSession;
  if (text == "tail") return ChainMode::kTail;
  return InvalidArgumentError("--mode '" + std::string(text) + "': expected session or tail");
}

std::string_view LoadProtocolName(LoadProtocol protocol) {
  return protocol == LoadProtocol::kOpenpi ? "openpi" : "grpc";
}

Result<LoadProtocol> ParseLoadProtocol(std::string_view text) {
  if (text == "grpc") return LoadProtocol::kGrpc;
  if (text == "openpi") return LoadProtocol::kOpenpi;
  return InvalidArgumentError("--protocol '" + std::string(text) + "': expected grpc or openpi");
}

int EffectiveExecuteSteps(const LoadOptions& options, const seam::v1::ModelMetadata& metadata) {
  return options.execute_steps > 0 ? options.execute_steps : metadata.default_execute_steps();
}

int EffectiveImageSize(const LoadOptions& options, const seam::v1::ModelMetadata& metadata) {
  return options.image_size != 0 ? options.image_size : metadata.image_size();
}

std::string EffectivePrompt(const LoadOptions& options, const seam::v1::ModelMetadata& metadata) {
  return options.prompt.empty() ? DefaultPrompt(metadata) : options.prompt;
}

Status ValidateModelOptions(const LoadOptions& o) {
  SEAM_RETURN_IF_ERROR(ValidateModelSelector(o.model).WithContext("--model-version"));
  if (o.protocol == LoadProtocol::kOpenpi && (!o.model.is_default() || !o.version_mix.empty())) {
    return InvalidArgumentError(
        "--model-name, --model-version and --version-mix are gRPC's: openpi's protocol names no model (the "
        "endpoint serves the default one)");
  }
  if (!o.version_mix.empty()) {
    if (o.model.model_version != 0 || !o.model.version_label.empty()) {
      return InvalidArgumentError("--version-mix draws each request's version: leave out --model-version");
    }
    if (o.mode == ChainMode::kSession) {
      return InvalidArgumentError(
          "--version-mix draws a version per request, but a session's chunks belong to one version: use --mode "
          "tail");
    }
    for (const VersionWeight& e : o.version_mix) {
      if (e.version < 1 || !(e.weight > 0.0 && std::isfinite(e.weight))) {
        return InvalidArgumentError("--version-mix: version " + std::to_string(e.version) + " with weight " +
                                    std::to_string(e.weight) + ": versions must be >= 1 and weights finite and > 0");
      }
    }
  }
  return Status::Ok();
}

Status ValidateLoadOptions(const LoadOptions& o, const seam::v1::ModelMetadata& m) {
  if (o.concurrency.empty()) return InvalidArgumentError("no concurrency levels");
  for (int c : o.concurrency) {
    if (c < 1 || c > kMaxConcurrency) {
      return InvalidArgumentError("concurrency " + std::to_string(c) + " is outside [1, " +
                                  std::to_string(kMaxConcurrency) + "]");
    }
  }
  if (o.requests_per_level < 0) return InvalidArgumentError("--requests must be >= 0");
  if (o.requests_per_level == 0 && !(o.duration_s > 0 && std::isfinite(o.duration_s))) {
    return InvalidArgumentError("--duration must be a positive number of seconds");
  }
  if (o.warmup < 0) return InvalidArgumentError("--warmup must be >= 0");
  if (!(o.control_hz >= 0 && std::isfinite(o.control_hz))) {
    return InvalidArgumentError("--control-hz must be >= 0 (0 = as fast as possible)");
  }
  if (const int size = EffectiveImageSize(o, m); size < 1 || size > 4096) {
    return InvalidArgumentError("--image-size must be in [1, 4096], got " + std::to_string(size) +
                                (o.image_size == 0 ? " (the model's image_size; pass --image-size)" : ""));
  }
  if (o.deadline.count() <= 0) return InvalidArgumentError("--deadline-ms must be positive");
  if (o.mix.empty()) return InvalidArgumentError("--mix is empty");
  if (o.protocol == LoadProtocol::kOpenpi) {
    if (o.openpi_target.empty()) return InvalidArgumentError("--protocol openpi needs --openpi-target HOST:PORT");
    SEAM_RETURN_IF_ERROR(SplitHostPort(o.openpi_target, "--openpi-target '" + o.openpi_target + "'").status());
    if (o.mode == ChainMode::kSession) {
      return InvalidArgumentError(
          "--mode session is gRPC's: over openpi the connection is the session (leave --mode out)");
    }
  }
  if (o.openpi_batch < 1 || o.openpi_batch > 1024) return InvalidArgumentError("--openpi-batch must be in [1, 1024]");
  if (o.openpi_batch > 1 && o.protocol != LoadProtocol::kOpenpi) {
    return InvalidArgumentError("--openpi-batch is for --protocol openpi");
  }
  SEAM_RETURN_IF_ERROR(ValidateModelOptions(o));
  const int k = EffectiveExecuteSteps(o, m);
  if (k < 1 || k > m.horizon()) {
    return InvalidArgumentError("--execute-steps K = " + std::to_string(k) + " must be in [1, H = " +
                                std::to_string(m.horizon()) + "] for model '" + m.model_name() + "'");
  }
  if (m.guidance_methods_size() > 0) {
    std::string offered;
    for (const auto& g : m.guidance_methods()) offered += (offered.empty() ? "" : ", ") + g.name();
    for (const MixEntry& e : o.mix) {
      const std::string_view name = LoadMethodName(e.method);
      const bool listed = std::any_of(m.guidance_methods().begin(), m.guidance_methods().end(),
                                      [&](const auto& g) { return g.name() == name; });
      if (!listed) {
        return FailedPreconditionError("--mix: the server does not offer '" + std::string(name) + "' (it offers " +
                                       offered + ")");
      }
    }
  }
  return Status::Ok();
}

nlohmann::ordered_json SettingsJson(const LoadOptions& o, const seam::v1::ModelMetadata& m,
                                    const std::vector<std::string>& targets) {
  nlohmann::ordered_json mix = nlohmann::ordered_json::object();
  for (const MixEntry& e : o.mix) mix[std::string(LoadMethodName(e.method))] = e.fraction;
  nlohmann::ordered_json cameras = nlohmann::ordered_json::array();
  for (int c = 0; c < std::min(kMaxCameras, m.cameras_size()); ++c) cameras.push_back(m.cameras(c));
  const bool openpi = o.protocol == LoadProtocol::kOpenpi;
  nlohmann::ordered_json version_mix;  // null without a mix
  for (const VersionWeight& e : o.version_mix) version_mix[std::to_string(e.version)] = e.weight;
  return {{"targets", targets},
          {"protocol", std::string(LoadProtocolName(o.protocol))},
          {"openpi_target", openpi ? nlohmann::ordered_json(o.openpi_target) : nlohmann::ordered_json()},
          {"openpi_batch", openpi ? nlohmann::ordered_json(o.openpi_batch) : nlohmann::ordered_json()},
          {"mode", openpi ? std::string("connection") : std::string(ChainModeName(o.mode))},
          {"concurrency", o.concurrency},
          {"duration_s", o.requests_per_level > 0 ? nlohmann::ordered_json() : nlohmann::ordered_json(o.duration_s)},
          {"requests_per_level",
           o.requests_per_level > 0 ? nlohmann::ordered_json(o.requests_per_level) : nlohmann::ordered_json()},
          {"warmup_per_robot", o.warmup},
          {"control_hz", o.control_hz},
          {"execute_steps", EffectiveExecuteSteps(o, m)},
          {"mix", mix},
          {"deadline_ms", o.deadline.count()},
          {"seed", o.seed},
          {"image_size", EffectiveImageSize(o, m)},
          {"cameras", cameras},
          {"prompt", EffectivePrompt(o, m)},
          {"percentiles", "linear interpolation (numpy 'linear'), over OK requests"},
          {"model_name", o.model.model_name},
          {"model_version", o.model.model_version},
          {"version_mix", version_mix}};
}

nlohmann::ordered_json ModelJson(const seam::v1::ModelMetadata& m) {
  nlohmann::ordered_json cameras = nlohmann::ordered_json::array();
  for (const std::string& c : m.cameras()) cameras.push_back(c);
  return {{"name", m.model_name()},
          {"config", m.model_config()},
          {"version", m.model_version()},
          {"repository_version", m.version()},
          {"horizon", m.horizon()},
          {"real_action_dim", m.real_action_dim()},
          {"state_dim", m.state_dim()},
          {"default_num_steps", m.default_num_steps()},
          {"default_execute_steps", m.default_execute_steps()},
          {"image_size", m.image_size()},
          {"cameras", cameras},
          {"server_version", m.server_version()}};
}

Result<LevelStats> RunLevel(PolicyClient& client, const seam::v1::ModelMetadata& metadata, const LoadOptions& options,
                            int level_index, const RunHooks& hooks) {
  SEAM_RETURN_IF_ERROR(ValidateLoadOptions(options, metadata));
  if (level_index < 0 || level_index >= static_cast<int>(options.concurrency.size())) {
    return InvalidArgumentError("level " + std::to_string(level_index) + " is not in --concurrency");
  }
  const int robots = options.concurrency[static_cast<size_t>(level_index)];
  LevelState level(client, metadata, options, level_index, robots);
  std::vector<RobotResult> results(static_cast<size_t>(robots));
  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(robots));
  for (int r = 0; r < robots; ++r) {
    threads.emplace_back([&level, &results, r] {
      Robot robot(level, r);
      results[static_cast<size_t>(r)] = robot.Run();
    });
  }

  const auto snapshot = [&]() {
    LevelProgress p;
    p.level_index = level_index;
    p.concurrency = robots;
    {
      std::lock_guard<std::mutex> lock(level.mutex);
      p.warming_up = !level.window_open;
      if (level.window_open) p.measured_s = Seconds(Clock::now() - level.window_start);
    }
    p.warmup_done = level.warmup_done.load();
    p.measured_done = level.measured_done.load();
    p.ok = level.ok.load();
    p.errors = level.errors.load();
    return p;
  };
  {
    std::unique_lock<std::mutex> lock(level.mutex);
    while (level.finished < robots) {
      level.finished_cv.wait_for(lock, hooks.progress_interval, [&] { return level.finished == robots; });
      if (hooks.progress && level.finished < robots) {
        lock.unlock();
        hooks.progress(snapshot());
        lock.lock();
      }
    }
  }
  for (std::thread& t : threads) t.join();
  if (hooks.progress) hooks.progress(snapshot());

  std::vector<RequestSample> samples;
  Clock::time_point stop = level.window_start;
  for (RobotResult& r : results) {
    if (!r.status.ok()) return r.status.WithContext("concurrency " + std::to_string(robots));
    stop = std::max(stop, r.stop);
    samples.insert(samples.end(), std::make_move_iterator(r.samples.begin()), std::make_move_iterator(r.samples.end()));
  }
  std::vector<std::string> method_order;
  for (const MixEntry& e : options.mix) method_order.emplace_back(LoadMethodName(e.method));
  LevelStats stats = SummarizeLevel(robots, samples, Seconds(stop - level.window_start), method_order);
  stats.warmup_requests = level.warmup_done.load();
  stats.warmup_errors = level.warmup_errors.load();
  for (const ErrorDigest::Entry& e : level.failures.Entries()) {
    stats.first_errors.push_back({std::string(StatusCodeName(e.code)), e.count, e.first_message});
  }
  return stats;
}

Result<std::vector<LevelStats>> RunLoad(PolicyClient& client, const seam::v1::ModelMetadata& metadata,
                                        const LoadOptions& options, const RunHooks& hooks) {
  SEAM_RETURN_IF_ERROR(ValidateLoadOptions(options, metadata));
  std::vector<LevelStats> levels;
  for (int i = 0; i < static_cast<int>(options.concurrency.size()); ++i) {
    SEAM_ASSIGN_OR_RETURN(LevelStats level, RunLevel(client, metadata, options, i, hooks));
    levels.push_back(std::move(level));
  }
  return levels;
}

}  // namespace seam::load
