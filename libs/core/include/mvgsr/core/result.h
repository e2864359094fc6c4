#pragma once
/// One error type for all of mvgsr: `Result<T> = tl::expected<T, Error>`.
///
/// Errors are values that cross module boundaries; exceptions from third-party code (OpenCV,
/// nlohmann-json, CLI11) are caught at the adapter and turned into an `Error`. Broken invariants
/// (bugs) are not errors: they abort through `MVGSR_CHECK` in check.h.

#include <string>
#include <string_view>
#include <tl/expected.hpp>
#include <utility>
#include <vector>

namespace mvgsr {

/// Broad category of a failure, so callers can react without parsing messages.
enum class ErrorCode {
  kInvalidArgument,  ///< an option or parameter is out of range
  kNotFound,         ///< a file or entry does not exist
  kIo,               ///< reading or writing failed at the OS level
  kParse,            ///< a file exists but its content is malformed or truncated
  kUnsupported,      ///< valid input that mvgsr does not handle (e.g. an unknown camera model)
  kInconsistent,     ///< inputs disagree with each other (counts, sizes)
  kInternal,         ///< a failure inside a dependency
};

std::string_view to_string(ErrorCode code);

/// An error with a message and a chain of context lines, innermost first.
/// `what()` renders "outer: inner: message" so the user sees where and why.
class Error {
 public:
  Error(ErrorCode code, std::string message) : code_(code), message_(std::move(message)) {}

  [[nodiscard]] ErrorCode code() const { return code_; }
  [[nodiscard]] const std::string& message() const { return message_; }
  [[nodiscard]] const std::vector<std::string>& context() const { return context_; }

  /// Adds an outer context line ("reading images.bin").
  Error& with_context(std::string ctx) & {
    context_.push_back(std::move(ctx));
    return *this;
  }
  Error&& with_context(std::string ctx) && {
    context_.push_back(std::move(ctx));
    return std::move(*this);
  }

  /// "outermost context: ...: innermost context: message".
  [[nodiscard]] std::string what() const;

 private:
  ErrorCode code_;
  std::string message_;
  std::vector<std::string> context_;
};

template <typename T>
using Result = tl::expected<T, Error>;

/// `return fail(ErrorCode::kParse, "bad header");` inside a function returning Result<T>.
inline tl::unexpected<Error> fail(ErrorCode code, std::string message) {
  return tl::unexpected<Error>(Error(code, std::move(message)));
}
inline tl::unexpected<Error> fail(Error error) {
  return tl::unexpected<Error>(std::move(error));
}

/// Success value for Result<void>.
inline Result<void> ok() {
  return {};
}

}  // namespace mvgsr

// Propagation helpers. GCC statement expressions keep call sites short, like Rust's `?`.
#define MVGSR_CONCAT_INNER(a, b) a##b
#define MVGSR_CONCAT(a, b) MVGSR_CONCAT_INNER(a, b)

// Each expansion gets its own temporary (__COUNTER__), so TRYs nest (a TRY inside a lambda inside
// a TRY) without shadowing.

/// Evaluates a Result<void> expression; on error returns it from the enclosing function.
#define MVGSR_TRY_VOID(expr) MVGSR_TRY_VOID_IMPL(expr, MVGSR_CONCAT(mvgsr_try_r_, __COUNTER__))
#define MVGSR_TRY_VOID_IMPL(expr, tmp)                                         \
  do {                                                                         \
    auto&& tmp = (expr);                                                       \
    if (!tmp) return ::tl::unexpected<::mvgsr::Error>(std::move(tmp).error()); \
  } while (false)

/// Same, adding a context line to the error.
#define MVGSR_TRY_VOID_CTX(expr, ctx) \
  MVGSR_TRY_VOID_CTX_IMPL(expr, ctx, MVGSR_CONCAT(mvgsr_try_r_, __COUNTER__))
#define MVGSR_TRY_VOID_CTX_IMPL(expr, ctx, tmp)                                                  \
  do {                                                                                           \
    auto&& tmp = (expr);                                                                         \
    if (!tmp) return ::tl::unexpected<::mvgsr::Error>(std::move(tmp).error().with_context(ctx)); \
  } while (false)

/// `auto x = MVGSR_TRY(read_thing());` — unwraps a Result<T> or returns its error.
#define MVGSR_TRY(expr) MVGSR_TRY_IMPL(expr, MVGSR_CONCAT(mvgsr_try_r_, __COUNTER__))
#define MVGSR_TRY_IMPL(expr, tmp)                                              \
  __extension__({                                                              \
    auto tmp = (expr);                                                         \
    if (!tmp) return ::tl::unexpected<::mvgsr::Error>(std::move(tmp).error()); \
    std::move(*tmp);                                                           \
  })

/// Same, adding a context line to the error.
#define MVGSR_TRY_CTX(expr, ctx) \
  MVGSR_TRY_CTX_IMPL(expr, ctx, MVGSR_CONCAT(mvgsr_try_r_, __COUNTER__))
#define MVGSR_TRY_CTX_IMPL(expr, ctx, tmp)                                                       \
  __extension__({                                                                                \
    auto tmp = (expr);                                                                           \
    if (!tmp) return ::tl::unexpected<::mvgsr::Error>(std::move(tmp).error().with_context(ctx)); \
    std::move(*tmp);                                                                             \
  })
