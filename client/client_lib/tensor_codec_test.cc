#include "client/client_lib/tensor_codec.h"

#include <cstring>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(TensorCodecTest, FloatRoundTripKeepsValuesAndShape) {
  const std::vector<float> values = {1.0f, -2.5f, 3.25f, 0.0f, 1e-7f, 7.0f};
  auto tensor = MakeFloatTensor(values, {2, 3}, "state");
  ASSERT_TRUE(tensor.ok()) << tensor.status().ToString();
  EXPECT_EQ(tensor->dtype(), seam::v1::DATA_TYPE_FLOAT32);
  EXPECT_EQ(ShapeOf(*tensor), (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(tensor->data().size(), 6 * sizeof(float));

  auto read = ReadFloatTensor(*tensor, "state", {2, 3});
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(*read, values);
}

TEST(TensorCodecTest, BytesAreLittleEndianRowMajor) {
  auto tensor = MakeFloatTensor(std::vector<float>{1.0f}, {1}, "x");
  ASSERT_TRUE(tensor.ok());
  // 1.0f = 0x3f800000, least significant byte first.
  const std::string& b = tensor->data();
  ASSERT_EQ(b.size(), 4u);
  EXPECT_EQ(static_cast<unsigned char>(b[0]), 0x00);
  EXPECT_EQ(static_cast<unsigned char>(b[3]), 0x3f);
}

TEST(TensorCodecTest, ValueCountMustMatchShape) {
  auto tensor = MakeFloatTensor(std::vector<float>{1, 2, 3}, {2, 2}, "observation.state");
  ASSERT_FALSE(tensor.ok());
  EXPECT_EQ(tensor.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(tensor.status().message().find("observation.state"), std::string::npos);
  EXPECT_NE(tensor.status().message().find("[2, 2]"), std::string::npos);
}

TEST(TensorCodecTest, NegativeDimIsRejected) {
  auto tensor = MakeFloatTensor(std::vector<float>{}, {-1, 3}, "tail");
  ASSERT_FALSE(tensor.ok());
  EXPECT_NE(tensor.status().message().find("negative"), std::string::npos);
}

TEST(TensorCodecTest, ByteLengthMustMatchShapeTimesDtypeSize) {
  seam::v1::Tensor tensor;
  tensor.set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  tensor.add_shape(2);
  tensor.add_shape(2);
  tensor.set_data(std::string(15, '\0'));
  Status status = ValidateTensor(tensor, "InferResponse.actions");
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("InferResponse.actions"), std::string::npos);
  EXPECT_NE(status.message().find("15 bytes"), std::string::npos);
  EXPECT_NE(status.message().find("needs 16"), std::string::npos);
  EXPECT_FALSE(ReadFloatTensor(tensor, "InferResponse.actions").ok());
}

TEST(TensorCodecTest, UnspecifiedDtypeIsRejected) {
  seam::v1::Tensor tensor;
  tensor.add_shape(1);
  tensor.set_data(std::string(4, '\0'));
  Status status = ValidateTensor(tensor, "t");
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("unspecified"), std::string::npos);
}

TEST(TensorCodecTest, ReaderChecksDtypeAndShape) {
  auto image = MakeImageTensor(std::vector<uint8_t>(2 * 3 * 3, 7), 2, 3, "images[0]");
  ASSERT_TRUE(image.ok());
  auto as_float = ReadFloatTensor(*image, "images[0]");
  ASSERT_FALSE(as_float.ok());
  EXPECT_NE(as_float.status().message().find("uint8"), std::string::npos);

  auto floats = MakeFloatTensor(std::vector<float>(6, 0.0f), {3, 2}, "tail");
  ASSERT_TRUE(floats.ok());
  auto wrong = ReadFloatTensor(*floats, "tail", {kAnyDim, 7});
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("shape is [3, 2], expected [*, 7]"), std::string::npos);
  EXPECT_TRUE(ReadFloatTensor(*floats, "tail", {kAnyDim, 2}).ok());
  EXPECT_FALSE(ReadFloatTensor(*floats, "tail", {6}).ok());  // rank matters
}

TEST(TensorCodecTest, Float64IsReadAsFloat32) {
  const std::vector<double> wide = {0.5, -1.25};
  seam::v1::Tensor tensor;
  tensor.set_dtype(seam::v1::DATA_TYPE_FLOAT64);
  tensor.add_shape(2);
  tensor.set_data(std::string(reinterpret_cast<const char*>(wide.data()), 16));
  auto read = ReadFloatTensor(tensor, "state", {2});
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(*read, (std::vector<float>{0.5f, -1.25f}));
}

TEST(TensorCodecTest, ImageTensorIsUint8HeightWidthThree) {
  std::vector<uint8_t> rgb(4 * 5 * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<uint8_t>(i);
  auto image = MakeImageTensor(rgb, 4, 5, "images[0].pixels");
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->dtype(), seam::v1::DATA_TYPE_UINT8);
  EXPECT_EQ(ShapeOf(*image), (std::vector<int64_t>{4, 5, 3}));
  auto back = ReadUint8Tensor(*image, "images[0].pixels", {kAnyDim, kAnyDim, 3});
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(*back, rgb);
}

TEST(TensorCodecTest, ImageSizeErrorsNameTheField) {
  auto short_buffer = MakeImageTensor(std::vector<uint8_t>(10), 2, 2, "images[1].pixels");
  ASSERT_FALSE(short_buffer.ok());
  EXPECT_NE(short_buffer.status().message().find("images[1].pixels"), std::string::npos);
  EXPECT_NE(short_buffer.status().message().find("12 bytes"), std::string::npos);
  EXPECT_FALSE(MakeImageTensor({}, 0, 2, "img").ok());
}

TEST(TensorCodecTest, EmptyTensorIsValid) {
  auto tensor = MakeFloatTensor(std::vector<float>{}, {0, 7}, "tail");
  ASSERT_TRUE(tensor.ok());
  auto read = ReadFloatTensor(*tensor, "tail", {0, 7});
  ASSERT_TRUE(read.ok());
  EXPECT_TRUE(read->empty());
}

TEST(TensorCodecTest, DataTypeSizes) {
  EXPECT_EQ(DataTypeSize(seam::v1::DATA_TYPE_UINT8), 1u);
  EXPECT_EQ(DataTypeSize(seam::v1::DATA_TYPE_FLOAT32), 4u);
  EXPECT_EQ(DataTypeSize(seam::v1::DATA_TYPE_FLOAT64), 8u);
  EXPECT_EQ(DataTypeSize(seam::v1::DATA_TYPE_INT64), 8u);
  EXPECT_EQ(DataTypeSize(seam::v1::DATA_TYPE_UNSPECIFIED), 0u);
}

}  // namespace
}  // namespace seam
