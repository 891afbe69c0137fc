#pragma once
// Files written by `dualgrid eval` (docs/evaluation.md): JSON summaries, CSV tables for plots,
// and the error heat-map mesh. All writes are atomic.

#include <string>

#include "core/mesh.h"
#include "eval/surface_eval.h"
#include "eval/trajectory_eval.h"

namespace dg::eval {

/// DIR/surface.json ({"accuracy": {...}, "completeness": {...}}), DIR/surface_histogram.csv
/// (1 mm bins up to `max_error_m`, last bin open), DIR/surface_cdf.csv and DIR/heatmap.ply (the
/// reconstruction coloured by accuracy, saturating at `max_error_m`).
void WriteSurfaceReport(const std::string& dir, const SurfaceEvalResult& result,
                        const Mesh& reconstruction, double max_error_m);

/// DIR/traj.json and DIR/traj_pairs.csv (t_s, distance_m, gt xyz, aligned estimate xyz, ate_m).
void WriteTrajectoryReport(const std::string& dir, const TrajectoryErrors& errors,
                           const AssociatedPoses& pairs, Alignment alignment);

/// One-paragraph human summaries for the terminal.
std::string SurfaceSummary(const SurfaceEvalResult& result);
std::string TrajectorySummary(const TrajectoryErrors& errors);

}  // namespace dg::eval
