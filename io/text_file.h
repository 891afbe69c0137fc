#pragma once
// Line-oriented parsing of the text files datasets ship (lists, calibration, poses), with the
// file and line in every error.

#include <string>
#include <vector>

namespace dg {

/// One non-empty, non-comment line of a text file, split into whitespace-separated tokens.
struct TextLine {
  int number = 0;                   ///< 1-based line number in the file
  std::vector<std::string> tokens;  ///< whitespace (or comma, if requested) separated fields
};

struct TextFileOptions {
  bool skip_comments = true;     ///< drop lines whose first non-blank character is '#'
  bool comma_separated = false;  ///< also split on ',' (EuRoC csv)
};

/// Reads `path` into its non-empty lines. Accepts LF and CRLF endings and a missing final newline.
/// Throws InputError when the file is missing or unreadable.
std::vector<TextLine> ReadTextLines(const std::string& path, const TextFileOptions& options = {});

/// Parses token `index` of `line` as a finite double; throws InputError(path, line) naming the
/// field ("field 3 'abc' is not a number", "field 3 is NaN or inf", "expected N fields").
double ParseDouble(const std::string& path, const TextLine& line, std::size_t index);
/// As ParseDouble for an integer.
long long ParseInt(const std::string& path, const TextLine& line, std::size_t index);
/// Throws unless `line` has exactly `count` tokens (or at least, when `at_least`).
void RequireFieldCount(const std::string& path, const TextLine& line, std::size_t count,
                       bool at_least = false);

/// Parses a whole string as a finite double (no trailing garbage); nullopt-free: throws
/// InputError(context) with `what` on failure.
double ParseDoubleToken(const std::string& token, const std::string& path, int line,
                        const std::string& what);

}  // namespace dg
