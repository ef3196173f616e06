// QuantileNormalizer: π0.5's quantile normalization between robot units and model space.
//
// Contract (openpi's Normalize/Unnormalize with use_quantiles=True)
// - Normalize:   y = (x − q01) / (q99 − q01 + 1e-6) · 2 − 1
//   Unnormalize: x = (y + 1) / 2 · (q99 − q01 + 1e-6) + q01
//   per dim, in float32 with exactly these operations in this order (as numpy does on
//   float32 arrays), so values match openpi bit for bit. q01 -> −1, q99 -> +1 (up to the
//   1e-6); values outside the quantiles map outside [−1, 1] and are not clipped.
// - Only the first dims() values are transformed; any further values (padded action dims)
//   are left as they are, as openpi's Unnormalize does.
// - Inputs must be finite, every one of them (padding included); an error names the index
//   as "<field>[i]". A finite input whose result overflows is refused too. On error the
//   values are left unchanged.
// - Stats: q01 and q99 of equal length, finite, q99 ≥ q01 in every dim (the manifest's rule).
// - CreateLeRobot: LeRobot's QUANTILES (processor/normalize_processor.py), whose denominator
//   is d = q99 − q01, or eps only where q99 == q01 (no 1e-6 elsewhere):
//     Normalize: y = (x − q01) / d · 2 − 1,   Unnormalize: x = (y + 1) / 2 · d + q01.
//   LeRobot writes 2·(x − q01)/d − 1 and (y + 1)·d/2 + q01 in float32; multiplying or dividing
//   by 2 is exact, so both orders give the same bits. eps must be finite and > 0.
// Thread-safety: immutable after Create; const methods are safe to call concurrently.
#pragma once

#include <cstddef>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include "common/status.h"

namespace seam {

class QuantileNormalizer {
 public:
  static constexpr float kEpsilon = 1e-6f;

  // Errors name the field as "q01"/"q99" with the dim.
  static Result<QuantileNormalizer> Create(std::vector<float> q01, std::vector<float> q99);
  static Result<QuantileNormalizer> CreateLeRobot(std::vector<float> q01, std::vector<float> q99, float eps);
  // As a bundle states it: openpi's formula without `lerobot_eps`, LeRobot's with it.
  static Result<QuantileNormalizer> Create(std::vector<float> q01, std::vector<float> q99,
                                           std::optional<float> lerobot_eps);

  size_t dims() const { return q01_.size(); }
  const std::vector<float>& q01() const { return q01_; }
  const std::vector<float>& q99() const { return q99_; }

  // In place on values[0, n). `field` names the values in errors, e.g. "observation.state".
  Status Normalize(float* values, size_t n, std::string_view field) const;
  Status Unnormalize(float* values, size_t n, std::string_view field) const;

  Status Normalize(std::vector<float>& values, std::string_view field) const {
    return Normalize(values.data(), values.size(), field);
  }
  Status Unnormalize(std::vector<float>& values, std::string_view field) const {
    return Unnormalize(values.data(), values.size(), field);
  }

 private:
  QuantileNormalizer(std::vector<float> q01, std::vector<float> q99, std::vector<float> range)
      : q01_(std::move(q01)), q99_(std::move(q99)), range_(std::move(range)) {}

  static Result<QuantileNormalizer> Build(std::vector<float> q01, std::vector<float> q99,
                                          std::optional<float> lerobot_eps);

  std::vector<float> q01_;
  std::vector<float> q99_;
  std::vector<float> range_;  // the denominator per dim: q99 − q01 + 1e-6 (openpi), or LeRobot's
};

}  // namespace seam
