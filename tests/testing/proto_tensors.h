// Test helper: fills a seam.v1.Tensor from raw bytes, for building requests by hand.
// Thread-safety: stateless.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "seam/v1/policy.pb.h"

namespace seam::testing {

inline void SetTensor(seam::v1::Tensor* t, seam::v1::DataType dtype, const std::vector<int64_t>& shape,
                      const void* data, size_t bytes) {
  t->set_dtype(dtype);
  for (int64_t d : shape) t->add_shape(d);
  t->set_data(std::string(static_cast<const char*>(data), bytes));
}

}  // namespace seam::testing
