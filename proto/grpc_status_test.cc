#include "proto/grpc_status.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(GrpcStatusTest, OkMapsToOk) {
  EXPECT_TRUE(FromGrpcStatus(grpc::Status::OK).ok());
  EXPECT_TRUE(ToGrpcStatus(Status::Ok()).ok());
}

TEST(GrpcStatusTest, EveryCodeAndMessageSurviveBothWays) {
  for (int code = 1; code <= 16; ++code) {
    const grpc::Status wire(static_cast<grpc::StatusCode>(code), "field 'x' is bad");
    const Status ours = FromGrpcStatus(wire);
    EXPECT_EQ(static_cast<int>(ours.code()), code);
    EXPECT_EQ(ours.message(), "field 'x' is bad");
    const grpc::Status back = ToGrpcStatus(ours);
    EXPECT_EQ(back.error_code(), wire.error_code());
    EXPECT_EQ(back.error_message(), wire.error_message());
  }
  EXPECT_EQ(StatusCodeName(FromGrpcStatus(grpc::Status(grpc::StatusCode::UNAVAILABLE, "")).code()), "UNAVAILABLE");
}

TEST(GrpcStatusTest, UnknownCodeBecomesUnknownAndKeepsTheNumber) {
  const Status ours = FromGrpcStatus(grpc::Status(static_cast<grpc::StatusCode>(20), "odd"));
  EXPECT_EQ(ours.code(), StatusCode::kUnknown);
  EXPECT_NE(ours.message().find("20"), std::string::npos);
  EXPECT_NE(ours.message().find("odd"), std::string::npos);
}

}  // namespace
}  // namespace seam
