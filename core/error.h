#pragma once
// Errors for bad input (DESIGN.md "Errors"): an exception that names where the problem is.
// Programmer errors use assert/CHECK instead; expected runtime failures use status values.

#include <stdexcept>
#include <string>

namespace dg {

/// Where in the input a problem was found. Empty / zero fields are omitted from messages.
struct ErrorContext {
  std::string file;  ///< file or folder the problem is in
  int line = 0;      ///< 1-based line number, 0 if not applicable
  std::string key;   ///< config / manifest key, or a field name, if applicable
};

/// Thrown for bad configuration, missing files and malformed input. `what()` is one line:
/// "<file>:<line>: key '<key>': <reason>", with the absent parts left out.
class InputError : public std::runtime_error {
 public:
  InputError(ErrorContext context, const std::string& reason);
  InputError(const std::string& file, const std::string& reason);
  InputError(const std::string& file, int line, const std::string& reason);

  const ErrorContext& context() const { return context_; }
  const std::string& reason() const { return reason_; }

 private:
  ErrorContext context_;
  std::string reason_;
};

/// Formats the one-line message used by InputError.
std::string FormatErrorMessage(const ErrorContext& context, const std::string& reason);

}  // namespace dg
