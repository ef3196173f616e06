#include "server/runtime/torch_error.h"

#include <stdexcept>
#include <string>
#include <type_traits>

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
  Status std_error = GuardTorch(
      "load", [] { throw std::runtime_error("disk"); }, StatusCode::kDataLoss);
  EXPECT_EQ(std_error.code(), StatusCode::kDataLoss);
  EXPECT_EQ(std_error.message(), "load: disk");
}

// A guarded callable that returns a Status or a Result<T> hands it back as it is; an
// exception becomes that type's error, with the operation named and the code given.
TEST(TorchErrorTest, GuardTorchReturnsTheCallablesStatusOrResult) {
  Status ok = GuardTorch("noop", [] { return Status::Ok(); });
  EXPECT_TRUE(ok.ok());
  Status own = GuardTorch("step", [] { return InvalidArgumentError("noise has shape []"); });
  EXPECT_EQ(own.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(own.message(), "noise has shape []");  // the callable's own error, untouched
  Status thrown = GuardTorch("denoising loop", []() -> Status { TORCH_CHECK(false, "boom"); });
  EXPECT_EQ(thrown.code(), StatusCode::kInternal);
  EXPECT_EQ(thrown.message(), "denoising loop: boom");

  Result<int> value = GuardTorch("sum", [] { return Result<int>(42); });
  ASSERT_TRUE(value.ok());
  EXPECT_EQ(*value, 42);
  Result<std::string> error = GuardTorch("load", [] { return Result<std::string>(NotFoundError("no file")); });
  EXPECT_EQ(error.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(error.status().message(), "no file");
  Result<std::string> from_exception = GuardTorch(
      "load", []() -> Result<std::string> { throw std::runtime_error("disk"); }, StatusCode::kDataLoss);
  EXPECT_EQ(from_exception.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(from_exception.status().message(), "load: disk");
  const auto nothing = [] {};
  const auto result = [] { return Result<float>(1.0f); };
  static_assert(std::is_same_v<decltype(GuardTorch("x", nothing)), Status>);
  static_assert(std::is_same_v<decltype(GuardTorch("x", result)), Result<float>>);
}

}  // namespace
}  // namespace seam
