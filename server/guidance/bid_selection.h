// BidSelector: bidirectional decoding (Liu et al. 2024) as best-of-n by backward
// coherence: of n candidate chunks sampled for one observation, pick the one that best
// continues the previous chunk.
//
// Contract
// - BackwardCoherence(a) = Σ_h W_h·‖a_h − Y_h‖₂ over the guided real dims, with the RTC
//   prefix weights W = PrefixWeights(H, d, L, schedule) and target Y = ShiftedTarget(tail)
//   (prefix_weights.h), a in the model's normalized action space, row-major [H, D].
//   Lower is more coherent; rows i ≥ L (W = 0) do not count.
// - Choose scores every candidate and returns the lowest score's index (the first one on
//   a tie), with all scores.
// - No forward contrast: the paper also rewards distance from a weaker policy's samples;
//   this server configures no weak model, so selection is by backward coherence alone.
// - Candidate noise: CandidateSeed(seed, 0) = seed, so candidate 0 is the request's own
//   sample (BID with n = 1 is the baseline with the same seed); candidate j ≥ 1 gets
//   SplitMix64(seed + j·0x9E3779B97F4A7C15), a fixed derivation, so one request seed
//   reproduces all n candidates and consecutive request seeds do not share candidates.
// - Valid parameters: 1 ≤ n ≤ 64, 0 ≤ d ≤ tail rows, the tail and dims as for RTC.
// Thread-safety: immutable after Create; Score and Choose are safe to call concurrently.
#pragma once

#include <cstdint>
#include <memory>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/guidance/guidance_inputs.h"
#include "server/guidance/prefix_weights.h"

namespace seam {

struct BidOptions {
  int num_candidates = 16;  // n, as in the Kinetix port
  PrefixSchedule schedule = PrefixSchedule::kExp;
  int inference_delay = 0;  // d
  std::vector<int> dims;    // scored real dims; empty means all real dims
};

struct BidChoice {
  int index = 0;
  std::vector<double> scores;  // per candidate, lower is more coherent
};

class BidSelector {
 public:
  static constexpr std::string_view kName = "bid";
  static constexpr int kMaxCandidates = 64;

  static Result<std::unique_ptr<BidSelector>> Create(const BidOptions& options, const ChunkGeometry& geometry,
                                                     std::vector<float> tail, int tail_rows);

  static uint64_t CandidateSeed(uint64_t seed, int candidate);

  // `chunk` is one candidate, row-major [H, action_dim].
  double BackwardCoherence(const float* chunk, int action_dim) const;
  // `candidates` is [count, H, action_dim], row-major.
  BidChoice Choose(const float* candidates, int count, int action_dim) const;

  int num_candidates() const { return num_candidates_; }
  PrefixSchedule schedule() const { return prefix_.schedule; }
  int inference_delay() const { return prefix_.inference_delay; }
  const std::vector<float>& weights() const { return prefix_.weights; }
  const std::vector<int>& dims() const { return prefix_.dims; }

 private:
  BidSelector() = default;

  int num_candidates_ = 0;
  PrefixTarget prefix_;
};

}  // namespace seam
