#include "app/plots.h"

#include <cstdlib>
#include <filesystem>

#include "core/log.h"

namespace dg::cli {

namespace {
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}
}  // namespace

bool RunPlotScript(const std::string& kind, const std::string& dir) {
  const char* env = std::getenv("DG_SCRIPTS_DIR");
  const std::string script = std::string(env && *env ? env : DG_SCRIPTS_DIR) + "/plot_eval.py";
  if (!std::filesystem::exists(script)) {
    Log().warn("plots skipped: {} not found (set DG_SCRIPTS_DIR)", script);
    return false;
  }
  const std::string command = "/usr/bin/python3 " + Quote(script) + " " + kind + " " + Quote(dir);
  const int rc = std::system(command.c_str());
  if (rc != 0) {
    Log().warn("plots skipped: '{}' failed (needs /usr/bin/python3 with python3-matplotlib)",
               command);
    return false;
  }
  return true;
}

}  // namespace dg::cli
