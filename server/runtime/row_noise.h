// Seeded initial noise for the Euler loop.
//
// Contract
// - RowNoise(seed, H, D) is torch.randn(H, D, generator=torch.Generator().manual_seed(seed))
//   in float32 on CPU: bit-identical to Python's, and independent of which batch the row
//   lands in, so an A/B pair (same seed, different method) differs only by the method.
// - BatchNoise stacks one RowNoise per seed into [B, H, D].
// Thread-safety: each call uses its own generator; safe from any thread.
#pragma once

#include <cstdint>
#include <vector>

#include <ATen/core/Tensor.h>

namespace seam {

at::Tensor RowNoise(uint64_t seed, int horizon, int action_dim);
at::Tensor BatchNoise(const std::vector<uint64_t>& seeds, int horizon, int action_dim);

}  // namespace seam
