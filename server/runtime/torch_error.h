// The one place LibTorch exceptions become Status values.
//
// Contract
// - GuardTorch runs `fn` and converts any c10::Error, TorchScript interpreter error or
//   std::exception into INTERNAL (or the code given), with `what` naming the operation
//   and the model file: "expert.pt forward: injected fault".
// - TorchScript errors carry a long interpreter traceback; only the final error line
//   is kept, since that is what an operator can act on.
// Thread-safety: stateless.
#pragma once

#include <exception>
#include <string>
#include <string_view>
#include <utility>

#include "server/common/status.h"

namespace seam {

// The actionable part of a LibTorch / TorchScript exception message.
std::string SummarizeTorchError(std::string_view message);

// Converts the exception currently being handled (call only inside a catch block).
Status CurrentExceptionToStatus(std::string_view what, StatusCode code);

template <typename Fn>
Status GuardTorch(std::string_view what, Fn&& fn, StatusCode code = StatusCode::kInternal) {
  try {
    std::forward<Fn>(fn)();
    return Status::Ok();
  } catch (...) {
    return CurrentExceptionToStatus(what, code);
  }
}

}  // namespace seam
