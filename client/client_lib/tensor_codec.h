// Tensor codec: builds and reads seam.v1.Tensor messages from plain C++ buffers.
//
// Contract
// - The wire format is the proto's: dtype, shape, and exactly prod(shape)·sizeof(dtype)
//   bytes of little-endian, row-major data. Every builder and reader checks that, so a
//   malformed tensor is an INVALID_ARGUMENT naming `field` (e.g. "observation.state"),
//   never a silent truncation.
// - Shapes: dims are >= 0; a reader's expected shape may use kAnyDim for a dim it does not
//   fix (e.g. {kAnyDim, 7} for a tail of any length with 7 dims).
// - Units are the caller's: the codec moves numbers, it does not normalize.
// - Images are uint8 [height, width, 3], RGB, as the server's CameraImage.pixels expects.
// Thread-safety: free functions on values; safe from any thread. Nothing blocks.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam {

inline constexpr int64_t kAnyDim = -1;

// Bytes per element of `dtype`; 0 for DATA_TYPE_UNSPECIFIED and unknown values.
size_t DataTypeSize(seam::v1::DataType dtype);

// "float32", "uint8", ...; "unspecified" for 0 and "dtype(N)" for unknown values.
std::string_view DataTypeName(seam::v1::DataType dtype);

// Number of elements of `shape`, or an error naming `field` for a negative dim or overflow.
Result<int64_t> ElementCount(const std::vector<int64_t>& shape, std::string_view field);

// Checks that `tensor` is self-consistent: a known dtype, non-negative dims and a byte
// length of exactly prod(shape)·sizeof(dtype).
Status ValidateTensor(const seam::v1::Tensor& tensor, std::string_view field);

// Checks `tensor`'s shape against `expected` (kAnyDim matches any size).
Status CheckShape(const seam::v1::Tensor& tensor, const std::vector<int64_t>& expected, std::string_view field);

// A float32 tensor of `shape` holding `values` (row-major); values.size() must equal
// prod(shape).
Result<seam::v1::Tensor> MakeFloatTensor(const std::vector<float>& values, const std::vector<int64_t>& shape,
                                         std::string_view field);
Result<seam::v1::Tensor> MakeFloatTensor(const float* values, size_t count, const std::vector<int64_t>& shape,
                                         std::string_view field);

// A uint8 [height, width, 3] RGB image tensor; rgb.size() must be height·width·3.
Result<seam::v1::Tensor> MakeImageTensor(const std::vector<uint8_t>& rgb, int64_t height, int64_t width,
                                         std::string_view field);

// The values of a float32 or float64 tensor as float32 (float64 is narrowed), after
// ValidateTensor and, when `expected_shape` is non-empty, CheckShape.
Result<std::vector<float>> ReadFloatTensor(const seam::v1::Tensor& tensor, std::string_view field,
                                           const std::vector<int64_t>& expected_shape = {});

// The bytes of a uint8 tensor, validated like ReadFloatTensor.
Result<std::vector<uint8_t>> ReadUint8Tensor(const seam::v1::Tensor& tensor, std::string_view field,
                                             const std::vector<int64_t>& expected_shape = {});

// The tensor's shape as a vector.
std::vector<int64_t> ShapeOf(const seam::v1::Tensor& tensor);

// "[50, 7]", for messages.
std::string ShapeString(const std::vector<int64_t>& shape);

}  // namespace seam
