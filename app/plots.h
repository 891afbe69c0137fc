#pragma once
// PNG plots through scripts/plot_eval.py (matplotlib via /usr/bin/python3).

#include <string>

namespace dg::cli {

/// Runs `plot_eval.py <kind> <dir>`. Returns true on success; on failure (no python3 or
/// matplotlib) logs a warning naming what is missing and returns false; CSV and JSON stay valid.
bool RunPlotScript(const std::string& kind, const std::string& dir);

/// `dualgrid run` previews: DIR/preview.png (scripts/render_mesh.py on DIR/mesh.ply) and
/// DIR/trajectory.png (plot_eval.py run DIR). Warns and returns false when one failed.
bool RunPreviewScripts(const std::string& dir);

}  // namespace dg::cli
