#include "client/client_lib/retry_policy.h"

#include <chrono>

#include <gtest/gtest.h>

namespace seam {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

TEST(RetryPolicyTest, OnlyUnavailableIsRetryable) {
  for (int code = 0; code <= 16; ++code) {
    EXPECT_EQ(IsRetryable(static_cast<StatusCode>(code)), code == 14) << code;
  }
}

TEST(RetryPolicyTest, OnlyRepeatableCallsAreRetriedOnUnavailable) {
  for (int code = 0; code <= 16; ++code) {
    EXPECT_EQ(IsRetryable(static_cast<StatusCode>(code), true), code == 14) << code;
    EXPECT_FALSE(IsRetryable(static_cast<StatusCode>(code), false)) << code;
  }
}

TEST(RetryPolicyTest, InferIsIdempotentExactlyWhenItCarriesExplicitNoise) {
  seam::v1::InferRequest request;
  request.mutable_observation()->set_prompt("pick");
  EXPECT_FALSE(IsIdempotentInfer(request));  // the server would draw the seed

  request.set_seed(0);  // presence, not value: seed 0 is a seed
  EXPECT_TRUE(IsIdempotentInfer(request));
  request.set_seed(42);
  EXPECT_TRUE(IsIdempotentInfer(request));

  request.mutable_initial_noise()->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  EXPECT_TRUE(IsIdempotentInfer(request));

  request.clear_noise();
  EXPECT_FALSE(IsIdempotentInfer(request));

  // A session request: chunk_id pins its prior; the noise still decides.
  request.mutable_session()->set_session_id("robot-1");
  request.mutable_session()->set_chunk_id(3);
  EXPECT_FALSE(IsIdempotentInfer(request));
  request.set_seed(9);
  EXPECT_TRUE(IsIdempotentInfer(request));
}

TEST(RetryPolicyTest, DelaysGrowGeometricallyUpToTheCap) {
  RetryOptions options;  // 50 ms, x2, 1 s
  EXPECT_EQ(BackoffDelay(options, 0, 0.0), microseconds(50000));
  EXPECT_EQ(BackoffDelay(options, 1, 0.0), microseconds(100000));
  EXPECT_EQ(BackoffDelay(options, 2, 0.0), microseconds(200000));
  EXPECT_EQ(BackoffDelay(options, 4, 0.0), microseconds(800000));
  EXPECT_EQ(BackoffDelay(options, 5, 0.0), microseconds(1000000));
  EXPECT_EQ(BackoffDelay(options, 1000, 0.0), microseconds(1000000));  // no overflow
}

TEST(RetryPolicyTest, JitterScalesWithinItsBandAndNeverPassesTheCap) {
  RetryOptions options;
  EXPECT_EQ(BackoffDelay(options, 0, -1.0), microseconds(40000));
  EXPECT_EQ(BackoffDelay(options, 0, 1.0), microseconds(60000));
  EXPECT_EQ(BackoffDelay(options, 10, 1.0), microseconds(1000000));
  EXPECT_EQ(BackoffDelay(options, 10, -1.0), microseconds(800000));
}

TEST(RetryPolicyTest, BackoffDrawsDistinctJitteredDelays) {
  RetryOptions options;
  Backoff a(options, 1);
  Backoff b(options, 2);
  const auto a0 = a.Next();
  const auto b0 = b.Next();
  EXPECT_GE(a0, microseconds(40000));
  EXPECT_LE(a0, microseconds(60000));
  EXPECT_NE(a0, b0);  // different seeds, different jitter
  EXPECT_EQ(a.retries(), 1);
  const auto a1 = a.Next();
  EXPECT_GE(a1, microseconds(80000));
  EXPECT_LE(a1, microseconds(120000));
}

TEST(RetryPolicyTest, ValidationNamesTheField) {
  RetryOptions options;
  EXPECT_TRUE(ValidateRetryOptions(options).ok());
  options.max_retries = -1;
  EXPECT_NE(ValidateRetryOptions(options).message().find("max_retries"), std::string::npos);
  options = RetryOptions();
  options.backoff_multiplier = 0.5;
  EXPECT_NE(ValidateRetryOptions(options).message().find("backoff_multiplier"), std::string::npos);
  options = RetryOptions();
  options.max_backoff = milliseconds(10);
  EXPECT_NE(ValidateRetryOptions(options).message().find("max_backoff"), std::string::npos);
  options = RetryOptions();
  options.jitter = 1.5;
  EXPECT_NE(ValidateRetryOptions(options).message().find("jitter"), std::string::npos);
}

}  // namespace
}  // namespace seam
