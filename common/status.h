// Status and Result<T>: how errors cross module boundaries in SEAM Server.
//
// Contract
// - A Status is a code plus a human-readable message that names what was wrong
//   (the field, the file, the tensor). Status::Ok() carries no message.
// - Codes mirror gRPC's canonical codes one-to-one so the service converts them in
//   one place without guessing; nothing below the service depends on gRPC.
// - Result<T> holds either a T or a non-OK Status. Reading the value of an error
//   Result is a programming error (checked by assert in debug builds).
// - No exceptions cross a module boundary: LibTorch exceptions are caught at the
//   runtime boundary and become a Status there.
// Thread-safety: value types; distinct objects may be used from any thread.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

namespace seam {

enum class StatusCode {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,
  kDeadlineExceeded = 4,
  kNotFound = 5,
  kAlreadyExists = 6,
  kPermissionDenied = 7,
  kResourceExhausted = 8,
  kFailedPrecondition = 9,
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,
  kUnavailable = 14,
  kDataLoss = 15,
  kUnauthenticated = 16,
};

// Upper-snake name of a code, e.g. "INVALID_ARGUMENT", as gRPC spells it.
std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

  // "INVALID_ARGUMENT: manifest field 'horizon' ..." ; "OK" for success.
  std::string ToString() const;

  // Returns a copy whose message is "<context>: <message>", for adding where an error
  // happened without losing what it was.
  Status WithContext(std::string_view context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

Status InvalidArgumentError(std::string message);
Status NotFoundError(std::string message);
Status FailedPreconditionError(std::string message);
Status InternalError(std::string message);
Status UnavailableError(std::string message);
Status DataLossError(std::string message);
Status UnimplementedError(std::string message);
Status ResourceExhaustedError(std::string message);
Status DeadlineExceededError(std::string message);
Status CancelledError(std::string message);
Status UnauthenticatedError(std::string message);

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}         // NOLINT(google-explicit-constructor)
  Result(Status status) : status_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    assert(!status_.ok() && "a Result built from a Status must carry an error");
    if (status_.ok()) status_ = InternalError("Result constructed from an OK status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  T& value() & {
    assert(ok());
    return *value_;
  }
  const T& value() const& {
    assert(ok());
    return *value_;
  }
  T&& value() && {
    assert(ok());
    return std::move(*value_);
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::optional<T> value_;
  Status status_;  // OK whenever value_ is set
};

}  // namespace seam

#define SEAM_STATUS_CONCAT_INNER(a, b) a##b
#define SEAM_STATUS_CONCAT(a, b) SEAM_STATUS_CONCAT_INNER(a, b)

// Returns the Status from the enclosing function if `expr` is not OK.
#define SEAM_RETURN_IF_ERROR(expr)                       \
  do {                                                   \
    ::seam::Status seam_status_tmp_ = (expr);            \
    if (!seam_status_tmp_.ok()) return seam_status_tmp_; \
  } while (false)

// `lhs` = value of the Result `expr`, or return its Status from the enclosing function.
#define SEAM_ASSIGN_OR_RETURN(lhs, expr) \
  SEAM_ASSIGN_OR_RETURN_IMPL(SEAM_STATUS_CONCAT(seam_result_, __LINE__), lhs, expr)
#define SEAM_ASSIGN_OR_RETURN_IMPL(result, lhs, expr) \
  auto result = (expr);                               \
  if (!result.ok()) return result.status();           \
  lhs = std::move(result).value()
