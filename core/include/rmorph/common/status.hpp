// rmorph::Status and rmorph::StatusOr<T>: the error type of every public function.
//
// Bad input is never an exception and never an assert: a function that can fail on user data returns a
// Status (or StatusOr<T>) whose message names the file, the element and what was expected, e.g.
// "scan.ply: vertex 1021 has a NaN coordinate". C++ exceptions do not reach JS with a message under
// Emscripten 3.1.6, so none crosses the public API (DESIGN.md §4).
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>

namespace rmorph {

/// What kind of failure a Status carries. Callers branch on the code, users read the message.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,  ///< the caller passed something unusable (bad option, mismatched sizes)
  kInvalidData,      ///< a file or buffer is malformed (truncated, NaN, index out of range, ...)
  kNotFound,         ///< a file does not exist or cannot be opened
  kIoError,          ///< reading or writing failed at the OS level
  kUnsupported,      ///< well-formed but of a kind rmorph does not handle (newer version, ...)
  kCancelled,        ///< a CancelToken stopped the work
  kInternal,         ///< a numerical failure that is not the user's fault
};

/// Short English name of a code ("invalid data"), used when printing a Status.
const char* status_code_name(StatusCode code);

class [[nodiscard]] Status {
 public:
  /// The OK status.
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  [[nodiscard]] bool ok() const { return code_ == StatusCode::kOk; }
  [[nodiscard]] StatusCode code() const { return code_; }
  /// The message alone, without the code: the one line a user sees.
  [[nodiscard]] const std::string& message() const { return message_; }

  /// Returns a copy whose message is `prefix + ": " + message()` (used to add a file name or element).
  [[nodiscard]] Status with_context(const std::string& prefix) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status ok_status() { return {}; }
inline Status invalid_argument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status invalid_data(std::string m) { return {StatusCode::kInvalidData, std::move(m)}; }
inline Status not_found(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status io_error(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
inline Status cancelled(std::string m = "cancelled") { return {StatusCode::kCancelled, std::move(m)}; }
inline Status internal_error(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

/// A value of type T, or the Status explaining why there is none.
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(const T& value) : value_(value) {}             // NOLINT(google-explicit-constructor)
  StatusOr(T&& value) : value_(std::move(value)) {}       // NOLINT(google-explicit-constructor)
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    assert(!status_.ok() && "StatusOr built from an OK status carries no value");
    if (status_.ok()) status_ = internal_error("StatusOr built from an OK status");
  }

  [[nodiscard]] bool ok() const { return value_.has_value(); }
  [[nodiscard]] const Status& status() const { return status_; }

  const T& value() const& { assert(ok()); return *value_; }
  T& value() & { assert(ok()); return *value_; }
  T&& value() && { assert(ok()); return std::move(*value_); }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

namespace detail {
inline Status to_status(const Status& s) { return s; }
template <typename T>
Status to_status(const StatusOr<T>& s) { return s.status(); }
}  // namespace detail

}  // namespace rmorph

#define RMORPH_CONCAT_INNER_(a, b) a##b
#define RMORPH_CONCAT_(a, b) RMORPH_CONCAT_INNER_(a, b)

/// Returns from the enclosing function if `expr` (a Status or StatusOr) is not OK.
#define RMORPH_RETURN_IF_ERROR(expr)                                              \
  do {                                                                            \
    const ::rmorph::Status rmorph_status_ = ::rmorph::detail::to_status((expr)); \
    if (!rmorph_status_.ok()) return rmorph_status_;                             \
  } while (false)

/// `RMORPH_ASSIGN_OR_RETURN(auto x, f());` binds the value of a StatusOr or returns its error. It expands
/// to several statements: never use it as the body of an unbraced `if`.
#define RMORPH_ASSIGN_OR_RETURN(lhs, expr) \
  RMORPH_ASSIGN_OR_RETURN_IMPL_(RMORPH_CONCAT_(rmorph_statusor_, __COUNTER__), lhs, expr)
#define RMORPH_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return tmp.status();                 \
  lhs = std::move(tmp).value()
