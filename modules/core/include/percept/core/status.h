// Status / StatusOr<T> for expected failures (bad input, no solution).
// Exceptions are reserved for programming errors and caught at the CLI.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace percept {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // bad usage or configuration: exit code 2
  kNotFound,            // a file or entity that should exist does not
  kParseError,          // malformed input data (file, position, expectation)
  kIoError,             // the OS refused a read or a write
  kFailedPrecondition,  // the inputs are valid but the work cannot proceed
  kCancelled,           // interrupted (SIGINT)
  kUnimplemented,
  kInternal,
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message)
      : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  std::string ToString() const;

  // Prepends context ("while reading X: ") to the message.
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status ParseError(std::string m) { return {StatusCode::kParseError, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status Cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }
inline Status Unimplemented(std::string m) { return {StatusCode::kUnimplemented, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

// Process exit code for a status: 0 ok, 2 usage/config, 130 cancelled, else 1.
int ExitCodeFor(const Status& status);

template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT
    if (status_.ok()) status_ = Internal("StatusOr constructed from an OK status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace percept

#define PERCEPT_CONCAT_INNER(a, b) a##b
#define PERCEPT_CONCAT(a, b) PERCEPT_CONCAT_INNER(a, b)

// Returns from the enclosing function when `expr` (a Status) is not OK.
#define PERCEPT_RETURN_IF_ERROR(expr)              \
  do {                                             \
    ::percept::Status _percept_status = (expr);    \
    if (!_percept_status.ok()) return _percept_status; \
  } while (0)

#define PERCEPT_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return tmp.status();                 \
  lhs = std::move(tmp).value()

// PERCEPT_ASSIGN_OR_RETURN(auto x, Foo()); returns Foo()'s status on error.
#define PERCEPT_ASSIGN_OR_RETURN(lhs, expr) \
  PERCEPT_ASSIGN_OR_RETURN_IMPL(PERCEPT_CONCAT(_percept_or_, __LINE__), lhs, expr)
