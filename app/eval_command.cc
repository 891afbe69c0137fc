#include <cstdio>

#include "app/commands.h"
#include "app/plots.h"
#include "core/error.h"
#include "eval/reports.h"
#include "eval/surface_eval.h"
#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "io/ply.h"
#include "io/trajectory_io.h"

namespace dg::cli {

void AddEvalCommand(CLI::App* app, EvalArgs* args) {
  CLI::App* eval = app->add_subcommand(
      "eval", "Evaluate a reconstruction (surface) or a trajectory (traj); docs/evaluation.md");
  eval->require_subcommand(1);
  CLI::App* surface = eval->add_subcommand(
      "surface", "Cloud-to-mesh accuracy and completeness of a mesh against a GT mesh");
  surface->add_option("--gt", args->gt, "Ground-truth mesh (PLY)")->required();
  surface->add_option("--mesh", args->mesh, "Reconstruction (PLY mesh or point cloud)")->required();
  surface->add_option("--out", args->out, "Output folder")->required();
  surface->add_option("--samples", args->samples, "Area-weighted samples on the GT mesh")
      ->capture_default_str();
  surface
      ->add_option("--max-error", args->max_error_m, "Histogram range and heat-map saturation, m")
      ->capture_default_str();
  surface->add_option("--seed", args->seed, "Sampling seed")->capture_default_str();
  surface->add_flag("--no-plots", args->no_plots, "Do not render PNG plots");

  CLI::App* traj =
      eval->add_subcommand("traj", "ATE, RPE and KITTI t_rel / r_rel of an estimated trajectory");
  traj->add_option("--gt", args->gt, "Ground-truth trajectory file")->required();
  traj->add_option("--est", args->est, "Estimated trajectory file")->required();
  traj->add_option("--out", args->out, "Output folder")->required();
  traj->add_option("--format", args->format,
                   "File format of both: auto | kitti | kitti_stamped | tum | euroc")
      ->capture_default_str();
  traj->add_option("--align", args->align, "Alignment before ATE: se3 | sim3 | none")
      ->capture_default_str();
  traj->add_option("--gt-times", args->gt_times, "Times file for a plain KITTI ground truth");
  traj->add_option("--est-times", args->est_times, "Times file for a plain KITTI estimate");
  traj->add_option("--max-dt", args->max_dt_s, "Association tolerance for time-stamped files, s")
      ->capture_default_str();
  traj->add_flag("--no-plots", args->no_plots, "Do not render PNG plots");
  args->surface = surface;
  args->traj = traj;
}

int RunEval(const EvalArgs& args) {
  if (args.surface->parsed()) {
    const Mesh gt = ReadPly(args.gt);
    const Mesh rec = ReadPly(args.mesh);
    if (gt.faces.empty()) throw InputError(args.gt, "ground-truth mesh has no faces");
    if (rec.vertices.empty()) throw InputError(args.mesh, "reconstruction has no vertices");
    if (args.samples < 1000) {
      throw InputError(ErrorContext{"--samples", 0, ""}, "must be at least 1000");
    }
    eval::SurfaceEvalOptions options;
    options.gt_samples = static_cast<std::size_t>(args.samples);
    options.seed = args.seed;
    const eval::SurfaceEvalResult result = eval::EvaluateSurface(gt, rec, options);
    eval::WriteSurfaceReport(args.out, result, rec, args.max_error_m);
    if (!args.no_plots) RunPlotScript("surface", args.out);
    std::printf("%s", eval::SurfaceSummary(result).c_str());
    std::printf(
        "written: %s/surface.json, heatmap.ply, surface_histogram.csv/.png, "
        "surface_cdf.csv/.png\n",
        args.out.c_str());
    return kExitOk;
  }
  TrajectoryReadOptions gt_options, est_options;
  gt_options.format = est_options.format = ParseTrajectoryFormat(args.format);
  gt_options.times_path = args.gt_times;
  gt_options.drop_duplicate_timestamps = est_options.drop_duplicate_timestamps = true;
  // The readers' tolerance: real pose files (7-Scenes: |R^T R - I| up to ~5e-4) are rounded to a
  // few decimals, and a trajectory the dataset reader accepts must evaluate too.
  gt_options.rotation_tolerance = est_options.rotation_tolerance = kDatasetRotationTolerance;
  est_options.times_path = args.est_times;
  TrajectoryFileInfo gt_info, est_info;
  const Trajectory gt = ReadTrajectory(args.gt, gt_options, &gt_info);
  const Trajectory est = ReadTrajectory(args.est, est_options, &est_info);
  for (const auto* file : {&gt_info, &est_info}) {
    if (file->duplicates_dropped > 0) {
      std::printf("note: %s: %zu poses with a repeated timestamp dropped (first kept)\n",
                  (file == &gt_info ? args.gt : args.est).c_str(), file->duplicates_dropped);
    }
  }
  // Files with real timestamps are associated in time (TUM / evo), others frame by frame (KITTI).
  const bool by_time = gt_info.has_timestamps && est_info.has_timestamps;
  const eval::AssociatedPoses pairs =
      by_time ? eval::AssociateByTime(gt, est, SecondsToNs(args.max_dt_s))
              : eval::AssociateByIndex(gt, est, false);
  if (pairs.gt.size() < 2) {
    throw InputError(args.est, "fewer than 2 poses could be associated with " + args.gt);
  }
  const eval::Alignment alignment = eval::ParseAlignment(args.align);
  const eval::TrajectoryErrors errors = eval::EvaluateTrajectory(pairs, alignment);
  eval::WriteTrajectoryReport(args.out, errors, pairs, alignment);
  if (!args.no_plots) RunPlotScript("traj", args.out);
  std::printf("association: %s, %zu of %zu estimated poses paired\n",
              by_time ? "by timestamp" : "by index", pairs.gt.size(), est.size());
  std::printf("%s", eval::TrajectorySummary(errors).c_str());
  std::printf("written: %s/traj.json, traj_pairs.csv, traj_top.png, traj_error.png\n",
              args.out.c_str());
  return kExitOk;
}

}  // namespace dg::cli
