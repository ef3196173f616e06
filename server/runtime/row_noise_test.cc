#include "server/runtime/row_noise.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace seam {
namespace {

TEST(RowNoiseTest, SameSeedSameNoiseOtherSeedDifferent) {
  EXPECT_TRUE(torch::equal(RowNoise(42, 50, 32), RowNoise(42, 50, 32)));
  EXPECT_FALSE(torch::equal(RowNoise(42, 50, 32), RowNoise(43, 50, 32)));
}

TEST(RowNoiseTest, RowDoesNotDependOnItsBatch) {
  at::Tensor batch = BatchNoise({5, 42, 9}, 50, 32);
  EXPECT_TRUE(torch::equal(batch[1], RowNoise(42, 50, 32)));
  at::Tensor other = BatchNoise({42}, 50, 32);
  EXPECT_TRUE(torch::equal(other[0], batch[1]));
}

TEST(RowNoiseTest, IsStandardNormal) {
  at::Tensor n = RowNoise(7, 400, 32);  // 12 800 samples
  EXPECT_NEAR(n.mean().item<double>(), 0.0, 0.05);
  EXPECT_NEAR(n.std().item<double>(), 1.0, 0.05);
  EXPECT_EQ(n.scalar_type(), torch::kFloat32);
}

}  // namespace
}  // namespace seam
