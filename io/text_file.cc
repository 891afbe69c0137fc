#include "io/text_file.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace dg {

std::vector<TextLine> ReadTextLines(const std::string& path, const TextFileOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open file (missing or unreadable)");
  std::vector<TextLine> lines;
  std::string raw;
  int number = 0;
  while (std::getline(in, raw)) {
    ++number;
    if (!raw.empty() && raw.back() == '\r') raw.pop_back();
    if (options.comma_separated) {
      for (char& c : raw) {
        if (c == ',') c = ' ';
      }
    }
    std::istringstream ss(raw);
    TextLine line;
    line.number = number;
    std::string token;
    while (ss >> token) line.tokens.push_back(token);
    if (line.tokens.empty()) continue;
    if (options.skip_comments && line.tokens.front()[0] == '#') continue;
    lines.push_back(std::move(line));
  }
  if (in.bad()) throw InputError(path, "read error");
  return lines;
}

double ParseDoubleToken(const std::string& token, const std::string& path, int line,
                        const std::string& what) {
  errno = 0;
  char* end = nullptr;
  const double value = std::strtod(token.c_str(), &end);
  if (end == token.c_str() || *end != '\0') {
    throw InputError(path, line, what + " '" + token + "' is not a number");
  }
  if (!std::isfinite(value) || errno == ERANGE) {
    throw InputError(path, line, what + " '" + token + "' is NaN, inf or out of range");
  }
  return value;
}

void RequireFieldCount(const std::string& path, const TextLine& line, std::size_t count,
                       bool at_least) {
  const bool ok = at_least ? line.tokens.size() >= count : line.tokens.size() == count;
  if (!ok) {
    throw InputError(path, line.number,
                     "expected " + std::string(at_least ? "at least " : "") +
                         std::to_string(count) + " fields, found " +
                         std::to_string(line.tokens.size()));
  }
}

double ParseDouble(const std::string& path, const TextLine& line, std::size_t index) {
  if (index >= line.tokens.size()) {
    throw InputError(path, line.number,
                     "expected at least " + std::to_string(index + 1) + " fields, found " +
                         std::to_string(line.tokens.size()));
  }
  return ParseDoubleToken(line.tokens[index], path, line.number,
                          "field " + std::to_string(index + 1));
}

long long ParseInt(const std::string& path, const TextLine& line, std::size_t index) {
  if (index >= line.tokens.size()) {
    throw InputError(path, line.number,
                     "expected at least " + std::to_string(index + 1) + " fields, found " +
                         std::to_string(line.tokens.size()));
  }
  const std::string& token = line.tokens[index];
  errno = 0;
  char* end = nullptr;
  const long long value = std::strtoll(token.c_str(), &end, 10);
  if (end == token.c_str() || *end != '\0' || errno == ERANGE) {
    throw InputError(path, line.number,
                     "field " + std::to_string(index + 1) + " '" + token + "' is not an integer");
  }
  return value;
}

}  // namespace dg
