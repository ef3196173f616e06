// The one place LibTorch exceptions become Status values.
//
// Contract
// - GuardTorch runs `fn` and converts any c10::Error, TorchScript interpreter error or
//   std::exception into INTERNAL (or the code given), with `what` naming the operation
//   and the model file: "expert.pt forward: injected fault".
// - `fn` may return nothing (GuardTorch returns OK when it does not throw), a Status, or a
//   Result<T>: GuardTorch then returns what `fn` returned, or the converted exception as
//   that type, so a guarded block reports its own errors without a side variable.
// - TorchScript errors carry a long interpreter traceback; only the final error line
//   is kept, since that is what an operator can act on.
// Thread-safety: stateless.
#pragma once

#include <exception>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

#include "common/status.h"

namespace seam {

// The actionable part of a LibTorch / TorchScript exception message.
std::string SummarizeTorchError(std::string_view message);

// Converts the exception currently being handled (call only inside a catch block).
Status CurrentExceptionToStatus(std::string_view what, StatusCode code);

namespace torch_error_internal {

template <typename T>
struct IsResult : std::false_type {};
template <typename T>
struct IsResult<Result<T>> : std::true_type {};

// What GuardTorch returns for a callable returning R: Status for void, R otherwise.
template <typename R>
using GuardedType = std::conditional_t<std::is_void_v<R>, Status, R>;

}  // namespace torch_error_internal

template <typename Fn, typename R = std::invoke_result_t<Fn&&>>
torch_error_internal::GuardedType<R> GuardTorch(std::string_view what, Fn&& fn,
                                                StatusCode code = StatusCode::kInternal) {
  static_assert(std::is_void_v<R> || std::is_same_v<R, Status> || torch_error_internal::IsResult<R>::value,
                "GuardTorch: the guarded callable must return void, Status or Result<T>");
  try {
    if constexpr (std::is_void_v<R>) {
      std::forward<Fn>(fn)();
      return Status::Ok();
    } else {
      return std::forward<Fn>(fn)();
    }
  } catch (...) {
    return CurrentExceptionToStatus(what, code);
  }
}

}  // namespace seam
