#include "client/client_lib/tensor_codec.h"

#include <cstring>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string>

// The wire is little-endian and the codec copies memory as is; a big-endian port would
// need byte swapping here, so refuse to build rather than send garbage.
#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "tensor_codec assumes a little-endian host"
#endif

namespace seam {
namespace {

std::string Named(std::string_view field, const std::string& what) { return std::string(field) + ": " + what; }

// Validates the tensor, its dtype against `allowed` and its shape against `expected`.
Status CheckReadable(const seam::v1::Tensor& tensor, std::string_view field, const std::vector<int64_t>& expected,
                     std::initializer_list<seam::v1::DataType> allowed) {
  SEAM_RETURN_IF_ERROR(ValidateTensor(tensor, field));
  bool dtype_ok = false;
  std::string names;
  for (seam::v1::DataType d : allowed) {
    dtype_ok = dtype_ok || tensor.dtype() == d;
    if (!names.empty()) names += " or ";
    names += DataTypeName(d);
  }
  if (!dtype_ok) {
    return InvalidArgumentError(
        Named(field, "dtype is " + std::string(DataTypeName(tensor.dtype())) + ", expected " + names));
  }
  if (!expected.empty()) SEAM_RETURN_IF_ERROR(CheckShape(tensor, expected, field));
  return Status::Ok();
}

}  // namespace

size_t DataTypeSize(seam::v1::DataType dtype) {
  switch (dtype) {
    case seam::v1::DATA_TYPE_UINT8: return 1;
    case seam::v1::DATA_TYPE_FLOAT32: return 4;
    case seam::v1::DATA_TYPE_FLOAT64:
    case seam::v1::DATA_TYPE_INT64: return 8;
    default: return 0;
  }
}

std::string_view DataTypeName(seam::v1::DataType dtype) {
  switch (dtype) {
    case seam::v1::DATA_TYPE_UNSPECIFIED: return "unspecified";
    case seam::v1::DATA_TYPE_UINT8: return "uint8";
    case seam::v1::DATA_TYPE_FLOAT32: return "float32";
    case seam::v1::DATA_TYPE_FLOAT64: return "float64";
    case seam::v1::DATA_TYPE_INT64: return "int64";
    default: return "unknown";
  }
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  std::ostringstream out;
  out << '[';
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) out << ", ";
    if (shape[i] == kAnyDim) {
      out << '*';
    } else {
      out << shape[i];
    }
  }
  out << ']';
  return out.str();
}

std::vector<int64_t> ShapeOf(const seam::v1::Tensor& tensor) {
  return std::vector<int64_t>(tensor.shape().begin(), tensor.shape().end());
}

Result<int64_t> ElementCount(const std::vector<int64_t>& shape, std::string_view field) {
  int64_t count = 1;
  for (int64_t dim : shape) {
    if (dim < 0) {
      return InvalidArgumentError(Named(field, "shape " + ShapeString(shape) + " has a negative dim"));
    }
    if (dim != 0 && count > std::numeric_limits<int64_t>::max() / dim) {
      return InvalidArgumentError(Named(field, "shape " + ShapeString(shape) + " overflows the element count"));
    }
    count *= dim;
  }
  return count;
}

Status ValidateTensor(const seam::v1::Tensor& tensor, std::string_view field) {
  const size_t element_size = DataTypeSize(tensor.dtype());
  if (element_size == 0) {
    return InvalidArgumentError(Named(field, "dtype " + std::string(DataTypeName(tensor.dtype())) + " (" +
                                                 std::to_string(static_cast<int>(tensor.dtype())) +
                                                 ") is not a tensor dtype"));
  }
  const std::vector<int64_t> shape = ShapeOf(tensor);
  SEAM_ASSIGN_OR_RETURN(const int64_t count, ElementCount(shape, field));
  const int64_t limit = std::numeric_limits<int64_t>::max() / static_cast<int64_t>(element_size);
  if (count > limit) {
    return InvalidArgumentError(Named(field, "shape " + ShapeString(shape) + " is too large"));
  }
  const uint64_t expected = static_cast<uint64_t>(count) * element_size;
  if (tensor.data().size() != expected) {
    return InvalidArgumentError(
        Named(field, "data has " + std::to_string(tensor.data().size()) + " bytes but shape " + ShapeString(shape) +
                         " of " + std::string(DataTypeName(tensor.dtype())) + " needs " + std::to_string(expected)));
  }
  return Status::Ok();
}

Status CheckShape(const seam::v1::Tensor& tensor, const std::vector<int64_t>& expected, std::string_view field) {
  const std::vector<int64_t> shape = ShapeOf(tensor);
  bool match = shape.size() == expected.size();
  for (size_t i = 0; match && i < shape.size(); ++i) {
    match = expected[i] == kAnyDim || expected[i] == shape[i];
  }
  if (!match) {
    return InvalidArgumentError(Named(field, "shape is " + ShapeString(shape) + ", expected " + ShapeString(expected)));
  }
  return Status::Ok();
}

Result<seam::v1::Tensor> MakeFloatTensor(const float* values, size_t count, const std::vector<int64_t>& shape,
                                         std::string_view field) {
  SEAM_ASSIGN_OR_RETURN(const int64_t expected, ElementCount(shape, field));
  if (static_cast<uint64_t>(expected) != count) {
    return InvalidArgumentError(Named(field, std::to_string(count) + " values for shape " + ShapeString(shape) + " (" +
                                                 std::to_string(expected) + " elements)"));
  }
  seam::v1::Tensor tensor;
  tensor.set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  for (int64_t dim : shape) tensor.add_shape(dim);
  tensor.mutable_data()->assign(reinterpret_cast<const char*>(values), count * sizeof(float));
  return tensor;
}

Result<seam::v1::Tensor> MakeFloatTensor(const std::vector<float>& values, const std::vector<int64_t>& shape,
                                         std::string_view field) {
  return MakeFloatTensor(values.data(), values.size(), shape, field);
}

Result<seam::v1::Tensor> MakeImageTensor(const std::vector<uint8_t>& rgb, int64_t height, int64_t width,
                                         std::string_view field) {
  if (height <= 0 || width <= 0) {
    return InvalidArgumentError(
        Named(field, "image size " + std::to_string(height) + "x" + std::to_string(width) + " must be positive"));
  }
  const std::vector<int64_t> shape = {height, width, 3};
  SEAM_ASSIGN_OR_RETURN(const int64_t expected, ElementCount(shape, field));
  if (static_cast<uint64_t>(expected) != rgb.size()) {
    return InvalidArgumentError(Named(field, std::to_string(rgb.size()) + " bytes for an RGB image of shape " +
                                                 ShapeString(shape) + " (" + std::to_string(expected) + " bytes)"));
  }
  seam::v1::Tensor tensor;
  tensor.set_dtype(seam::v1::DATA_TYPE_UINT8);
  for (int64_t dim : shape) tensor.add_shape(dim);
  tensor.mutable_data()->assign(reinterpret_cast<const char*>(rgb.data()), rgb.size());
  return tensor;
}

Result<std::vector<float>> ReadFloatTensor(const seam::v1::Tensor& tensor, std::string_view field,
                                           const std::vector<int64_t>& expected_shape) {
  SEAM_RETURN_IF_ERROR(
      CheckReadable(tensor, field, expected_shape, {seam::v1::DATA_TYPE_FLOAT32, seam::v1::DATA_TYPE_FLOAT64}));
  const std::string& bytes = tensor.data();
  if (tensor.dtype() == seam::v1::DATA_TYPE_FLOAT32) {
    std::vector<float> values(bytes.size() / sizeof(float));
    if (!values.empty()) std::memcpy(values.data(), bytes.data(), bytes.size());
    return values;
  }
  std::vector<double> wide(bytes.size() / sizeof(double));
  if (!wide.empty()) std::memcpy(wide.data(), bytes.data(), bytes.size());
  return std::vector<float>(wide.begin(), wide.end());
}

Result<std::vector<uint8_t>> ReadUint8Tensor(const seam::v1::Tensor& tensor, std::string_view field,
                                             const std::vector<int64_t>& expected_shape) {
  SEAM_RETURN_IF_ERROR(CheckReadable(tensor, field, expected_shape, {seam::v1::DATA_TYPE_UINT8}));
  return std::vector<uint8_t>(tensor.data().begin(), tensor.data().end());
}

}  // namespace seam
