#include "io/json_io.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "core/error.h"
#include "io/atomic_file.h"

namespace dg {

void WriteJson(const std::string& path, const nlohmann::json& j) {
  const std::string text =
      j.dump(2, ' ', /*ensure_ascii=*/false, nlohmann::json::error_handler_t::replace) + "\n";
  WriteFileAtomically(path, [&](std::ostream& out) { out << text; });
}

nlohmann::json ReadJson(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputError(path, "file not found");
  if (std::filesystem::is_directory(path, ec))
    throw InputError(path, "is a folder, not a JSON file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open file (unreadable)");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path, "read error");
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // e.byte is the 1-based position of the character at which the error was found; the line
    // is the one that character is on.
    const std::size_t before = std::min<std::size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
    const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<long>(before), '\n');
    std::string detail = e.what();  // "[json.exception.parse_error.101] parse error at line ..."
    if (const std::size_t bracket = detail.find("] "); bracket != std::string::npos) {
      detail.erase(0, bracket + 2);
    }
    std::ostringstream reason;
    reason << "invalid JSON at byte " << e.byte << ": " << detail;
    throw InputError(path, static_cast<int>(line), reason.str());
  }
}

nlohmann::json TimingJson(const TimingSummary& s) {
  return {{"count", s.count},
          {"mean", s.mean_ms},
          {"p50", s.p50_ms},
          {"p95", s.p95_ms},
          {"p99", s.p99_ms}};
}

}  // namespace dg
