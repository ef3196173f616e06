#include "server/preprocess/quantile_normalizer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

namespace seam {
namespace {

std::string FloatText(float v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char text[32];
  std::snprintf(text, sizeof text, "%.9g", static_cast<double>(v));
  return text;
}

std::string Indexed(std::string_view field, size_t i) { return std::string(field) + "[" + std::to_string(i) + "]"; }

// Applies `op` to values[0, n) (dims beyond `dims` pass through), validating every input
// and every result before writing any, so an error leaves the values untouched.
template <typename Op>
Status Transform(float* values, size_t n, size_t dims, std::string_view field, const char* what, Op op) {
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgumentError(Indexed(field, i) + " must be finite, got " + FloatText(values[i]));
    }
  }
  const size_t m = std::min(n, dims);
  for (size_t i = 0; i < m; ++i) {
    const float y = op(values[i], i);
    if (!std::isfinite(y)) {
      return InvalidArgumentError(Indexed(field, i) + " = " + FloatText(values[i]) + " " + what +
                                  " to a non-finite value");
    }
  }
  for (size_t i = 0; i < m; ++i) values[i] = op(values[i], i);
  return Status::Ok();
}

}  // namespace

Result<QuantileNormalizer> QuantileNormalizer::Create(std::vector<float> q01, std::vector<float> q99) {
  return Build(std::move(q01), std::move(q99), std::nullopt);
}

Result<QuantileNormalizer> QuantileNormalizer::CreateLeRobot(std::vector<float> q01, std::vector<float> q99,
                                                             float eps) {
  if (!std::isfinite(eps) || !(eps > 0.0f)) {
    return InvalidArgumentError("eps must be finite and > 0, got " + FloatText(eps));
  }
  return Build(std::move(q01), std::move(q99), eps);
}

Result<QuantileNormalizer> QuantileNormalizer::Create(std::vector<float> q01, std::vector<float> q99,
                                                      std::optional<float> lerobot_eps) {
  if (lerobot_eps.has_value()) return CreateLeRobot(std::move(q01), std::move(q99), *lerobot_eps);
  return Create(std::move(q01), std::move(q99));
}

Result<QuantileNormalizer> QuantileNormalizer::Build(std::vector<float> q01, std::vector<float> q99,
                                                     std::optional<float> lerobot_eps) {
  if (q01.size() != q99.size()) {
    return InvalidArgumentError("q01 has " + std::to_string(q01.size()) + " dims but q99 has " +
                                std::to_string(q99.size()));
  }
  std::vector<float> range(q01.size());
  for (size_t i = 0; i < q01.size(); ++i) {
    if (!std::isfinite(q01[i])) {
      return InvalidArgumentError(Indexed("q01", i) + " must be finite, got " + FloatText(q01[i]));
    }
    if (!std::isfinite(q99[i])) {
      return InvalidArgumentError(Indexed("q99", i) + " must be finite, got " + FloatText(q99[i]));
    }
    if (!(q99[i] >= q01[i])) {
      return InvalidArgumentError(Indexed("q99", i) + " = " + FloatText(q99[i]) +
                                  " must be >= q01 = " + FloatText(q01[i]));
    }
    const float spread = q99[i] - q01[i];
    if (lerobot_eps.has_value()) {
      range[i] = spread == 0.0f ? *lerobot_eps : spread;
    } else {
      range[i] = spread + kEpsilon;
    }
    if (!std::isfinite(range[i])) {
      return InvalidArgumentError("q99 - q01 overflows float in dim " + std::to_string(i));
    }
  }
  return QuantileNormalizer(std::move(q01), std::move(q99), std::move(range));
}

Status QuantileNormalizer::Normalize(float* values, size_t n, std::string_view field) const {
  return Transform(values, n, dims(), field, "normalizes",
                   [this](float x, size_t i) { return (x - q01_[i]) / range_[i] * 2.0f - 1.0f; });
}

Status QuantileNormalizer::Unnormalize(float* values, size_t n, std::string_view field) const {
  return Transform(values, n, dims(), field, "unnormalizes",
                   [this](float y, size_t i) { return (y + 1.0f) / 2.0f * range_[i] + q01_[i]; });
}

}  // namespace seam
