#include "server/runtime/torch_error.h"

#include <stdexcept>

#include <c10/util/Exception.h>
#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(TorchErrorTest, KeepsLastLineOfInterpreterTraceback) {
  const std::string message =
      "The following operation failed in the TorchScript interpreter.\n"
      "Traceback of TorchScript (most recent call last):\n"
      "  File \"code/__torch__.py\", line 9, in forward\n"
      "    raise RuntimeError(\"injected fault\")\n"
      "RuntimeError: injected fault\n\n";
  EXPECT_EQ(SummarizeTorchError(message), "RuntimeError: injected fault");
}

TEST(TorchErrorTest, StripsCppBacktrace) {
  EXPECT_EQ(SummarizeTorchError("bad shape\nException raised from foo at bar.cpp:1"), "bad shape");
}

TEST(TorchErrorTest, GuardTorchConvertsExceptionsWithCode) {
  Status ok = GuardTorch("noop", [] {});
  EXPECT_TRUE(ok.ok());
  Status c10 = GuardTorch("expert.pt forward", [] { TORCH_CHECK(false, "boom"); });
  EXPECT_EQ(c10.code(), StatusCode::kInternal);
  EXPECT_EQ(c10.message(), "expert.pt forward: boom");
  Status std_error = GuardTorch("load", [] { throw std::runtime_error("disk"); }, StatusCode::kDataLoss);
  EXPECT_EQ(std_error.code(), StatusCode::kDataLoss);
  EXPECT_EQ(std_error.message(), "load: disk");
}

}  // namespace
}  // namespace seam
