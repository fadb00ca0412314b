#pragma once
/// Errors in three tiers (STYLE.md):
///  - InputError: bad input or I/O (missing file, corrupt data, bad key). The message names the
///    file/field and what was expected. The CLI exits with code 2.
///  - FailureError: the work itself failed (no grid found, solver did not converge). CLI exit 1.
///  - DRAPELAB_CHECK: internal invariants (programming errors); throws std::logic_error.
#include <sstream>
#include <stdexcept>
#include <string>

namespace drapelab {

/// Base class of all drapelab exceptions.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad input: unreadable/invalid file, wrong size, NaN, unknown key. CLI exit code 2.
class InputError : public Error {
 public:
  using Error::Error;
};

/// The computation failed for a reason that is not the caller's bad input. CLI exit code 1.
class FailureError : public Error {
 public:
  using Error::Error;
};

namespace internal {
[[noreturn]] void ThrowCheckFailure(const char* file, int line, const char* condition,
                                    const std::string& message);
}  // namespace internal

}  // namespace drapelab

/// Internal invariant; throws std::logic_error with file:line and the message.
#define DRAPELAB_CHECK(condition, message)                                    \
  do {                                                                        \
    if (!(condition)) {                                                       \
      std::ostringstream drapelab_check_stream_;                              \
      drapelab_check_stream_ << message;                                      \
      ::drapelab::internal::ThrowCheckFailure(__FILE__, __LINE__, #condition, \
                                              drapelab_check_stream_.str());  \
    }                                                                         \
  } while (false)

/// Input validation; throws drapelab::InputError with the streamed message.
#define DRAPELAB_CHECK_INPUT(condition, message)                  \
  do {                                                            \
    if (!(condition)) {                                           \
      std::ostringstream drapelab_check_stream_;                  \
      drapelab_check_stream_ << message;                          \
      throw ::drapelab::InputError(drapelab_check_stream_.str()); \
    }                                                             \
  } while (false)
