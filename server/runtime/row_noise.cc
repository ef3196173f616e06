#include "server/runtime/row_noise.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

namespace seam {

at::Tensor RowNoise(uint64_t seed, int horizon, int action_dim) {
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  return torch::randn({horizon, action_dim}, generator, torch::dtype(torch::kFloat32));
}

at::Tensor BatchNoise(const std::vector<uint64_t>& seeds, int horizon, int action_dim) {
  at::Tensor batch =
      torch::empty({static_cast<int64_t>(seeds.size()), horizon, action_dim}, torch::dtype(torch::kFloat32));
  for (size_t i = 0; i < seeds.size(); ++i) {
    batch[static_cast<int64_t>(i)].copy_(RowNoise(seeds[i], horizon, action_dim));
  }
  return batch;
}

}  // namespace seam
