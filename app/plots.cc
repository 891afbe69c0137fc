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

std::string ScriptPath(const std::string& name) {
  const char* env = std::getenv("DG_SCRIPTS_DIR");
  return std::string(env && *env ? env : DG_SCRIPTS_DIR) + "/" + name;
}

bool RunScript(const std::string& name, const std::string& arguments) {
  const std::string script = ScriptPath(name);
  if (!std::filesystem::exists(script)) {
    Log().warn("plots skipped: {} not found (set DG_SCRIPTS_DIR)", script);
    return false;
  }
  const std::string command = "/usr/bin/python3 " + Quote(script) + " " + arguments;
  const int rc = std::system(command.c_str());
  if (rc != 0) {
    Log().warn("plots skipped: '{}' failed (needs /usr/bin/python3 with python3-matplotlib)",
               command);
    return false;
  }
  return true;
}

}  // namespace

bool RunPlotScript(const std::string& kind, const std::string& dir) {
  return RunScript("plot_eval.py", kind + " " + Quote(dir));
}

bool RunPreviewScripts(const std::string& dir) {
  const bool mesh =
      RunScript("render_mesh.py", Quote(dir + "/mesh.ply") + " " + Quote(dir + "/preview.png") +
                                      " --max-faces 150000");
  const bool traj = RunPlotScript("run", dir);
  return mesh && traj;
}

}  // namespace dg::cli
