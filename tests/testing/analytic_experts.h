// Test doubles for ActionExpert: analytic velocity fields with known exact solutions,
// and experts that fail on purpose, so sampler tests need no model files.
// Thread-safety: the fields are immutable; RecordingField and the failing experts record
// calls and are for single-threaded tests only.
#pragma once

#include <vector>

#include <c10/core/InferenceMode.h>
#include <c10/util/Exception.h>
#include <torch/torch.h>

#include "server/runtime/action_expert.h"

namespace seam::testing {

// How the sampler called an expert: batch size and whether autograd could record it.
struct ExpertCall {
  int64_t batch = 0;
  bool inference_mode = false;  // c10::InferenceMode was on
  bool records_graph = false;   // x_t requires grad
};

// v(x, t) = slope·x + offset: constant field for slope 0, and for slope 1 the Euler
// product x_N = x_0·(1 − 1/N)^N. Its Jacobian is slope·I, so RTC's correction is
// g = (1 − t·slope)·r; the default autograd pullback computes it (torch ops only).
class AffineVelocityField : public ActionExpert {
 public:
  AffineVelocityField(ExpertShape shape, float slope, float offset) : shape_(shape), slope_(slope), offset_(offset) {}
  ExpertShape shape() const override { return shape_; }
  c10::Device device() const override { return c10::kCPU; }
  Result<at::Tensor> Velocity(const at::Tensor& x_t, const at::Tensor& t, const PrefixCache&) const override {
    times_.push_back(t[0].item<float>());
    calls_.push_back({x_t.size(0), c10::InferenceMode::is_enabled(), x_t.requires_grad()});
    return x_t * slope_ + offset_;
  }
  const std::vector<float>& times_seen() const { return times_; }
  const std::vector<ExpertCall>& calls() const { return calls_; }

 private:
  ExpertShape shape_;
  float slope_;
  float offset_;
  mutable std::vector<float> times_;
  mutable std::vector<ExpertCall> calls_;
};

// Fails with a Status on call number `fail_at` (0-based).
class FailingExpert : public AffineVelocityField {
 public:
  FailingExpert(ExpertShape shape, int fail_at) : AffineVelocityField(shape, 0.f, 1.f), fail_at_(fail_at) {}
  Result<at::Tensor> Velocity(const at::Tensor& x_t, const at::Tensor& t, const PrefixCache& p) const override {
    if (calls_++ == fail_at_) return InternalError("expert exploded on purpose");
    return AffineVelocityField::Velocity(x_t, t, p);
  }

 private:
  int fail_at_;
  mutable int calls_ = 0;
};

// Throws a c10::Error as a misbehaving LibTorch call would.
class ThrowingExpert : public AffineVelocityField {
 public:
  explicit ThrowingExpert(ExpertShape shape) : AffineVelocityField(shape, 0.f, 1.f) {}
  Result<at::Tensor> Velocity(const at::Tensor&, const at::Tensor&, const PrefixCache&) const override {
    TORCH_CHECK(false, "shape mismatch deep inside LibTorch");
  }
};

// A prefix cache with the right batch and nothing else, for analytic experts.
inline PrefixCache EmptyPrefix(int64_t batch) {
  return PrefixCache{torch::zeros({1, batch, 1, 1}), torch::zeros({1, batch, 1, 1}),
                     torch::ones({batch, 1}, torch::kBool)};
}

}  // namespace seam::testing
