#include "server/guidance/bid_selection.h"

#include <cmath>
#include <string>

namespace seam {

Result<std::unique_ptr<BidSelector>> BidSelector::Create(const BidOptions& options, const ChunkGeometry& geometry,
                                                         std::vector<float> tail, int tail_rows) {
  SEAM_RETURN_IF_ERROR(CheckGeometry(geometry));
  if (options.num_candidates < 1 || options.num_candidates > kMaxCandidates) {
    return InvalidArgumentError("guidance.num_candidates must be in [1, " + std::to_string(kMaxCandidates) + "], got " +
                                std::to_string(options.num_candidates));
  }
  SEAM_ASSIGN_OR_RETURN(PrefixTarget prefix, MakePrefixTarget(geometry, tail, tail_rows, options.dims,
                                                              options.inference_delay, options.schedule));
  std::unique_ptr<BidSelector> bid(new BidSelector());
  bid->num_candidates_ = options.num_candidates;
  bid->prefix_ = std::move(prefix);
  return bid;
}

uint64_t BidSelector::CandidateSeed(uint64_t seed, int candidate) {
  if (candidate == 0) return seed;
  // SplitMix64's finalizer over a Weyl sequence: well mixed, and cheap.
  uint64_t z = seed + static_cast<uint64_t>(candidate) * 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double BidSelector::BackwardCoherence(const float* chunk, int action_dim) const {
  const int real_dims = prefix_.geometry.real_action_dim;
  double score = 0.0;
  for (int h = 0; h < prefix_.guided_end; ++h) {
    const double w = prefix_.weights[static_cast<size_t>(h)];
    if (w == 0.0) continue;
    const float* a = chunk + static_cast<ptrdiff_t>(h) * action_dim;
    const float* y = prefix_.target.data() + static_cast<ptrdiff_t>(h) * real_dims;
    double squared = 0.0;
    for (const int d : prefix_.dims) {
      const double diff = static_cast<double>(a[d]) - static_cast<double>(y[d]);
      squared += diff * diff;
    }
    score += w * std::sqrt(squared);
  }
  return score;
}

BidChoice BidSelector::Choose(const float* candidates, int count, int action_dim) const {
  BidChoice choice;
  choice.scores.resize(static_cast<size_t>(count));
  const ptrdiff_t stride = static_cast<ptrdiff_t>(prefix_.geometry.horizon) * action_dim;
  for (int j = 0; j < count; ++j) {
    choice.scores[static_cast<size_t>(j)] = BackwardCoherence(candidates + j * stride, action_dim);
    if (choice.scores[static_cast<size_t>(j)] < choice.scores[static_cast<size_t>(choice.index)]) choice.index = j;
  }
  return choice;
}

}  // namespace seam
