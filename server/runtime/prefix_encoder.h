// PrefixEncoder: observation -> PrefixCache (the vision-language prefix pass).
//
// Contract
// - Encode takes a preprocessed ObservationBatch on device() (shapes below) and returns
//   the K/V cache for every layer. Errors come back as a Status; nothing throws.
// - Shapes: images [B, C, 3, S, S] float32 in [-1, 1]; image_mask [B, C] bool;
//   tokens [B, T] int64; token_mask [B, T] bool (T = manifest max_tokens).
// Thread-safety: Encode is const and safe to call concurrently.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "common/status.h"
#include "server/runtime/prefix_cache.h"

namespace seam {

struct ObservationBatch {
  at::Tensor images;
  at::Tensor image_mask;
  at::Tensor tokens;
  at::Tensor token_mask;
};

class PrefixEncoder {
 public:
  virtual ~PrefixEncoder() = default;

  virtual c10::Device device() const = 0;
  virtual Result<PrefixCache> Encode(const ObservationBatch& observation) const = 0;
};

}  // namespace seam
