#include "core/error.h"

#include <utility>

namespace dg {

std::string FormatErrorMessage(const ErrorContext& context, const std::string& reason) {
  std::string message;
  if (!context.file.empty()) {
    message += context.file;
    if (context.line > 0) message += ":" + std::to_string(context.line);
    message += ": ";
  }
  if (!context.key.empty()) message += "key '" + context.key + "': ";
  message += reason;
  // Keep the message one line, whatever the reason contained.
  for (char& c : message) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return message;
}

InputError::InputError(ErrorContext context, const std::string& reason)
    : std::runtime_error(FormatErrorMessage(context, reason)),
      context_(std::move(context)),
      reason_(reason) {}

InputError::InputError(const std::string& file, const std::string& reason)
    : InputError(ErrorContext{file, 0, ""}, reason) {}

InputError::InputError(const std::string& file, int line, const std::string& reason)
    : InputError(ErrorContext{file, line, ""}, reason) {}

}  // namespace dg
