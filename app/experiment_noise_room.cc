// `dualgrid experiment noise-room` (ALGORITHMS.md §9, thesis Table 6.1; docs/experiments.md):
// the synthetic living room (io/synth) rendered along the built-in trajectories with clean,
// ICL-NUIM Kinect-like and stereo-like (sigma_z = z^2 sigma_d / (f B)) depth, fused by each
// integrator at the same voxel size with IntegratorOptions defaults (or --set), meshed, and
// compared with the ground-truth mesh (eval/surface_eval.h): accuracy (mesh vertices -> GT: mean,
// median, p90) and completeness (GT samples -> mesh: median distance, share within 2 voxels).

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>
#include <random>
#include <sstream>
#include <vector>

#include "app/experiment_internal.h"
#include "app/mapping_setup.h"
#include "core/camera.h"
#include "core/error.h"
#include "eval/surface_eval.h"
#include "io/atomic_file.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/depth_noise.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/tsdf_grid.h"

namespace dg::cli::experiment {

namespace {

synth::TrajectoryKind ParseTrajectory(const std::string& name) {
  if (name == "orbit") return synth::TrajectoryKind::kOrbit;
  if (name == "walk") return synth::TrajectoryKind::kWalk;
  if (name == "loop") return synth::TrajectoryKind::kLoop;
  return synth::TrajectoryKind::kFast;
}

synth::DepthNoise ParseNoise(const std::string& name) {
  if (name == "kinect") return synth::DepthNoise::kKinect;
  if (name == "stereo") return synth::DepthNoise::kStereo;
  return synth::DepthNoise::kNone;
}

Camera ParseResolution(const std::string& text) {
  int w = 0, h = 0;
  char x = 0, rest = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &rest) != 3 || x != 'x' || w < 16 ||
      h < 12 || w > 4096 || h > 4096) {
    throw InputError(ErrorContext{"", 0, "--resolution"},
                     "expected WxH with 16 <= W, 12 <= H <= 4096, got '" + text + "'");
  }
  const double f = 525.0 * w / 640.0;
  return Camera{f, f, 0.5 * (w - 1), 0.5 * (h - 1), w, h};
}

struct Result {
  std::string noise, trajectory, integrator;
  int frames = 0;
  double acc_mean = 0, acc_median = 0, acc_p90 = 0;  // metres
  double comp_median = 0, comp_within_2vox = 0;      // metres, share
  std::size_t vertices = 0;
  double integrate_ms = 0;  // per frame
};

std::string Mm(double m) { return Format("%.2f", 1e3 * m); }

}  // namespace

int RunNoiseRoom(const NoiseRoomArgs& args) {
  const std::vector<int> frame_counts = ParsePositiveInts(args.frames, "--frames");
  const std::vector<std::string> trajectories = SplitList(args.trajectories, "--trajectories");
  CheckItems(trajectories, {"orbit", "walk", "loop", "fast"}, "--trajectories");
  const std::vector<std::string> noises = SplitList(args.noise, "--noise");
  CheckItems(noises, {"none", "kinect", "stereo"}, "--noise");
  const std::vector<std::string> names = SplitList(args.integrators, "--integrators");
  const mapping::IntegratorOptions integrator_options =
      pipeline::IntegratorOptionsFrom(pipeline::MappingConfigFromSets(args.sets));
  CheckItems(names, {"weighted", "rls", "rfusion"}, "--integrators");
  const Camera camera = ParseResolution(args.resolution);
  if (!(args.voxel_size_m >= 0.002 && args.voxel_size_m <= 0.2)) {
    throw InputError(ErrorContext{"", 0, "--voxel-size"}, "must be in [0.002, 0.2] m");
  }
  if (!(args.truncation_voxels == 0.0 || args.truncation_voxels >= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--truncation-voxels"}, "must be 0 (auto) or >= 1");
  }
  if (!(args.stereo_sigma_px >= 0.0)) {
    throw InputError(ErrorContext{"", 0, "--stereo-sigma-px"}, "must be >= 0 (0 = auto)");
  }
  const double stereo_sigma_px =
      args.stereo_sigma_px > 0.0 ? args.stereo_sigma_px : 0.3 * camera.width / 640.0;
  if (!(args.stereo_baseline_m > 0.0)) {
    throw InputError(ErrorContext{"", 0, "--baseline"}, "must be > 0");
  }
  if (args.samples < 1000 || args.samples > 100'000'000) {
    throw InputError(ErrorContext{"", 0, "--samples"}, "must be in [1000, 1e8]");
  }
  EnsureDirectory(args.out);

  const double tau = args.voxel_size_m;
  const synth::Scene scene = synth::BuildRoom(1);
  const Mesh gt = scene.GroundTruthMesh();
  synth::RenderOptions render_options;
  render_options.render_color = false;
  mapping::TsdfGridOptions grid_options;
  grid_options.voxel_size_m = tau;
  grid_options.truncation_m = args.truncation_voxels * tau;
  mapping::MeshOptions mesh_options;
  mesh_options.compute_normals = false;
  mesh_options.compute_colors = false;
  eval::SurfaceEvalOptions eval_options;
  eval_options.gt_samples = static_cast<std::size_t>(args.samples);
  eval_options.seed = args.seed;

  const std::size_t runs = noises.size() * trajectories.size() * frame_counts.size();
  std::size_t run = 0;
  std::vector<Result> results;
  std::vector<double> stereo_sigma_voxels;  // sigma_z / tau of every valid stereo pixel
  const auto t0 = std::chrono::steady_clock::now();
  for (const std::string& noise_name : noises) {
    for (const std::string& trajectory_name : trajectories) {
      for (int frames : frame_counts) {
        ++run;
        const Trajectory traj = synth::MakeTrajectory(
            synth::SceneKind::kRoom, ParseTrajectory(trajectory_name), frames, 30.0);
        synth::DepthNoiseOptions noise;
        noise.model = ParseNoise(noise_name);
        noise.stereo_sigma_px = stereo_sigma_px;
        noise.stereo_baseline_m = args.stereo_baseline_m;
        std::vector<cv::Mat> depth(traj.size());
        for (std::size_t i = 0; i < traj.size(); ++i) {
          synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c, render_options);
          if (noise.model == synth::DepthNoise::kStereo && frames == frame_counts.front()) {
            const double k = stereo_sigma_px / (camera.fx * args.stereo_baseline_m) / tau;
            for (int v = 0; v < view.depth.rows; v += 4) {
              for (int u = 0; u < view.depth.cols; u += 4) {
                const float z = view.depth.at<float>(v, u);
                if (std::isfinite(z)) stereo_sigma_voxels.push_back(k * z * z);
              }
            }
          }
          std::seed_seq seq{static_cast<std::uint32_t>(args.seed),
                            static_cast<std::uint32_t>(noise.model == synth::DepthNoise::kKinect),
                            static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(frames)};
          std::mt19937_64 rng(seq);
          synth::ApplyDepthNoise(noise, camera, view.cos_incidence, &rng, &view.depth);
          depth[i] = view.depth;
        }
        std::string line = Format("[noise-room %zu/%zu] %-6s %-5s %3d frames:", run, runs,
                                  noise_name.c_str(), trajectory_name.c_str(), frames);
        for (const std::string& name : names) {
          const auto integrator = mapping::MakeIntegrator(name, integrator_options);
          mapping::TsdfGridOptions run_grid = grid_options;
          if (args.truncation_voxels == 0.0) {  // auto: from the first frame's noise estimate
            mapping::DepthNoiseEstimateOptions eo;
            run_grid.truncation_m = mapping::TruncationForNoise(
                mapping::EstimateDepthNoise(depth.front(), eo).sigma_m, tau);
          }
          mapping::TsdfGrid grid(run_grid);
          const auto start = std::chrono::steady_clock::now();
          for (std::size_t i = 0; i < traj.size(); ++i) {
            integrator->Integrate(depth[i], camera, traj[i].T_w_c, &grid);
          }
          const double ms =
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                  .count();
          const Mesh mesh = mapping::ExtractMesh(grid, mesh_options);
          Result r{noise_name, trajectory_name, name, frames};
          r.integrate_ms = ms / traj.size();
          r.vertices = mesh.vertices.size();
          if (mesh.vertices.empty()) {
            r.acc_mean = r.acc_median = r.acc_p90 = r.comp_median =
                std::numeric_limits<double>::quiet_NaN();
          } else {
            const eval::SurfaceEvalResult e = eval::EvaluateSurface(gt, mesh, eval_options);
            r.acc_mean = e.accuracy.mean_m;
            r.acc_median = e.accuracy.median_m;
            r.acc_p90 = e.accuracy.p90_m;
            r.comp_median = e.completeness.median_m;
            std::size_t within = 0;
            for (double d : e.completeness_distances_m) within += d <= 2.0 * tau;
            r.comp_within_2vox = static_cast<double>(within) /
                                 std::max<std::size_t>(1, e.completeness_distances_m.size());
          }
          line +=
              Format(" %s %s/%s mm", name.c_str(), Mm(r.acc_mean).c_str(), Mm(r.acc_p90).c_str());
          results.push_back(r);
        }
        const double elapsed_s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::fprintf(stderr, "%s (mean/p90; %.0f s)\n", line.c_str(), elapsed_s);
      }
    }
  }

  // noise_room.csv: one row per run.
  std::ostringstream csv;
  csv << "noise,trajectory,frames,integrator,accuracy_mean_m,accuracy_median_m,accuracy_p90_m,"
         "completeness_median_m,completeness_within_2_voxels,vertices,integrate_ms_per_frame\n";
  for (const Result& r : results) {
    csv << r.noise << "," << r.trajectory << "," << r.frames << "," << r.integrator
        << Format(",%.6f,%.6f,%.6f,%.6f,%.5f,%zu,%.2f\n", r.acc_mean, r.acc_median, r.acc_p90,
                  r.comp_median, r.comp_within_2vox, r.vertices, r.integrate_ms);
  }
  WriteText(args.out + "/noise_room.csv", csv.str());

  // Aggregates per (noise, frames, integrator): means over the trajectories; ratios to weighted
  // are ratios of those means.
  struct Aggregate {
    double mean = 0, median = 0, p90 = 0, comp = 0, comp_median = 0, ms = 0;
    int n = 0;
  };
  std::map<std::string, Aggregate> agg;
  auto key = [](const std::string& noise, int frames, const std::string& integrator) {
    return noise + "/" + std::to_string(frames) + "/" + integrator;
  };
  for (const Result& r : results) {
    Aggregate& a = agg[key(r.noise, r.frames, r.integrator)];
    a.mean += r.acc_mean;
    a.median += r.acc_median;
    a.p90 += r.acc_p90;
    a.comp += r.comp_within_2vox;
    a.comp_median += r.comp_median;
    a.ms += r.integrate_ms;
    ++a.n;
  }
  for (auto& [k, a] : agg) {
    a.mean /= a.n;
    a.median /= a.n;
    a.p90 /= a.n;
    a.comp /= a.n;
    a.comp_median /= a.n;
    a.ms /= a.n;
  }
  const double stereo_p10 = Percentile(stereo_sigma_voxels, 10);
  const double stereo_p50 = Percentile(stereo_sigma_voxels, 50);
  const double stereo_p90 = Percentile(stereo_sigma_voxels, 90);

  std::ostringstream md;
  md << "# noise-room: accuracy and completeness (thesis Table 6.1, dualgrid version)\n\n";
  md << Format(
      "Room scene, %dx%d camera (f = %.1f px), voxel %.1f mm, truncation %.1f voxels, "
      "integrator options `%s`, trajectories: %s. Accuracy = "
      "mesh vertices -> GT mesh; completeness = %ld GT samples -> mesh.",
      camera.width, camera.height, camera.fx, 1e3 * tau, args.truncation_voxels,
      mapping::DescribeOptions(integrator_options).c_str(), args.trajectories.c_str(),
      args.samples);
  if (!stereo_sigma_voxels.empty()) {
    md << Format(
        " Stereo noise sigma_z = z^2 sigma_d/(f B), sigma_d = %.2f px, B = %.3f m: "
        "p10 / median / p90 over the pixels = %.2f / %.2f / %.2f voxels.",
        stereo_sigma_px, args.stereo_baseline_m, stereo_p10, stereo_p50, stereo_p90);
  }
  md << "\n\n## Means over the trajectories\n\n";
  md << "| noise | frames | integrator | acc. mean mm | acc. median mm | acc. p90 mm | "
        "compl. median mm | compl. within 2 voxels | mean / weighted | p90 / weighted | "
        "ms per frame |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  nlohmann::json summary_rows = nlohmann::json::array();
  for (const std::string& noise_name : noises) {
    for (int frames : frame_counts) {
      const auto w = agg.find(key(noise_name, frames, "weighted"));
      for (const std::string& name : names) {
        const Aggregate& a = agg[key(noise_name, frames, name)];
        std::string ratio_mean = "-", ratio_p90 = "-";
        nlohmann::json row = {{"noise", noise_name},
                              {"frames", frames},
                              {"integrator", name},
                              {"accuracy_mean_m", a.mean},
                              {"accuracy_median_m", a.median},
                              {"accuracy_p90_m", a.p90},
                              {"completeness_median_m", a.comp_median},
                              {"completeness_within_2_voxels", a.comp},
                              {"integrate_ms_per_frame", a.ms}};
        if (w != agg.end() && w->second.mean > 0) {
          ratio_mean = Format("%.3f", a.mean / w->second.mean);
          ratio_p90 = Format("%.3f", a.p90 / w->second.p90);
          row["mean_ratio_to_weighted"] = a.mean / w->second.mean;
          row["p90_ratio_to_weighted"] = a.p90 / w->second.p90;
        }
        md << "| " << noise_name << " | " << frames << " | " << name << " | " << Mm(a.mean) << " | "
           << Mm(a.median) << " | " << Mm(a.p90) << " | " << Mm(a.comp_median) << " | "
           << Format("%.3f", a.comp) << " | " << ratio_mean << " | " << ratio_p90 << " | "
           << Format("%.1f", a.ms) << " |\n";
        summary_rows.push_back(row);
      }
    }
  }
  md << "\n## Every run (accuracy mean / p90, mm)\n\n| noise | trajectory | frames |";
  for (const std::string& name : names) md << " " << name << " |";
  md << "\n|---|---|---|";
  for (std::size_t i = 0; i < names.size(); ++i) md << "---|";
  md << "\n";
  for (std::size_t i = 0; i < results.size(); i += names.size()) {
    md << "| " << results[i].noise << " | " << results[i].trajectory << " | " << results[i].frames
       << " |";
    for (std::size_t j = 0; j < names.size(); ++j) {
      md << " " << Mm(results[i + j].acc_mean) << " / " << Mm(results[i + j].acc_p90) << " |";
    }
    md << "\n";
  }
  WriteText(args.out + "/noise_room.md", md.str());
  std::printf("%s", md.str().c_str());

  UpdateSummary(
      args.out, "noise_room",
      {{"resolution", args.resolution},
       {"voxel_size_m", tau},
       {"truncation_m", grid_options.truncation_m},
       {"frames", frame_counts},
       {"trajectories", trajectories},
       {"noise", noises},
       {"integrators", names},
       {"samples", args.samples},
       {"stereo_sigma_px", stereo_sigma_px},
       {"stereo_baseline_m", args.stereo_baseline_m},
       {"seed", args.seed},
       {"integrator_options", mapping::DescribeOptions(integrator_options)},
       {"stereo_sigma_voxels", {{"p10", stereo_p10}, {"median", stereo_p50}, {"p90", stereo_p90}}},
       {"rows", summary_rows}});
  return kExitOk;
}

}  // namespace dg::cli::experiment
