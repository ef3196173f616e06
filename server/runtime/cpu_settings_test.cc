#include "server/runtime/cpu_settings.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

CpuFeatures Avx512() {
  CpuFeatures f;
  f.avx2 = f.avx512f = f.avx512bw = f.avx512vl = f.avx512dq = true;
  return f;
}

TEST(CpuSettingsTest, AtenCapabilityIsAvx512OnlyWithEverySubsetItsKernelsUse) {
  EXPECT_EQ(ChooseAtenCapability(Avx512(), nullptr).capability, "avx512");
  CpuFeatures no_bw = Avx512();
  no_bw.avx512bw = false;
  EXPECT_EQ(ChooseAtenCapability(no_bw, nullptr).capability, "");
  CpuFeatures avx2;
  avx2.avx2 = true;
  const CpuCapabilityChoice plain = ChooseAtenCapability(avx2, nullptr);
  EXPECT_EQ(plain.capability, "");
  EXPECT_NE(plain.reason.find("AVX2"), std::string::npos) << plain.reason;
}

TEST(CpuSettingsTest, TheUsersEnvironmentWins) {
  const CpuCapabilityChoice chosen = ChooseAtenCapability(Avx512(), "avx2");
  EXPECT_EQ(chosen.capability, "avx2");
  EXPECT_NE(chosen.reason.find("set by the user"), std::string::npos);
  EXPECT_EQ(ChooseAtenCapability(Avx512(), "").capability, "avx512") << "an empty variable is unset";
}

TEST(CpuSettingsTest, Bf16NeedsItsInstructions) {
  CpuFeatures f = Avx512();
  EXPECT_FALSE(SupportsBf16(f)) << "AVX-512 alone only emulates bf16";
  f.avx512_bf16 = true;
  EXPECT_TRUE(SupportsBf16(f));
  CpuFeatures amx;
  amx.amx_bf16 = true;
  EXPECT_TRUE(SupportsBf16(amx));
  EXPECT_NE(f.ToString().find("avx512_bf16"), std::string::npos);
}

TEST(CpuSettingsTest, ThreadDefaultsFollowTheComputeDtype) {
  const ThreadSettings fp32 = DefaultThreadsFor("float32", 8);
  EXPECT_EQ(fp32.intra_op_threads, 1);
  EXPECT_EQ(fp32.blas_threads, 8);
  const ThreadSettings bf16 = DefaultThreadsFor("bfloat16", 8);
  EXPECT_EQ(bf16.intra_op_threads, 8);
  EXPECT_EQ(bf16.blas_threads, 1);
  EXPECT_EQ(DefaultThreadsFor("bfloat16", 0).intra_op_threads, 1);
}

}  // namespace
}  // namespace seam
