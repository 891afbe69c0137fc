// `dualgrid experiment pose-noise` (ALGORITHMS.md §13, issue 6; docs/experiments.md
// "pose-noise"): the synthetic room (io/synth) rendered along built-in trajectories, fused with
// poses that carry injected noise, once with the plain weights and once with pose-error-aware
// weights (IntegratorOptions::pose_aware_weights) given the true covariance of each frame's
// injected noise; meshed and compared with the ground-truth mesh (eval/surface_eval.h).
//
// Noise model, per trajectory: a seeded random `noisy_fraction` of the frames is "noisy" with
// translation sigma sigma_t (the level) and rotation sigma sigma_theta = k sigma_t (k =
// rotation_per_translation, rad/m), the other frames are "quiet" with quiet_ratio times both.
// Frame i is fused at T_w_c = T_true Exp(-xi_i), xi_i = (rotation, translation) in the camera
// frame, xi_i = s_i n_i, n_i ~ N(0, I6) drawn once per frame and scaled with the level (common
// random numbers: the levels differ only in scale, the depth images not at all). The covariance
// of xi_i, diag(sigma_theta^2 I3, sigma_t^2 I3), is what the pose-aware run is given
// (tracking::TrackingResult::covariance convention, T_true = T_w_c Exp(xi)).

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/core/mat.hpp>
#include <random>
#include <sstream>
#include <vector>

#include "app/experiment_internal.h"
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

constexpr double kPi = 3.14159265358979323846;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

synth::TrajectoryKind ParseTrajectory(const std::string& name) {
  if (name == "orbit") return synth::TrajectoryKind::kOrbit;
  if (name == "walk") return synth::TrajectoryKind::kWalk;
  if (name == "loop") return synth::TrajectoryKind::kLoop;
  return synth::TrajectoryKind::kFast;
}

synth::DepthNoise ParseDepthNoise(const std::string& name) {
  if (name == "kinect") return synth::DepthNoise::kKinect;
  if (name == "stereo") return synth::DepthNoise::kStereo;
  return synth::DepthNoise::kNone;
}

std::vector<double> ParseLevels(const std::string& text, const std::string& key) {
  std::vector<double> values;
  for (const std::string& item : SplitList(text, key)) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (end == item.c_str() || *end != '\0' || !std::isfinite(v) || v < 0.0 || v > 100.0) {
      throw InputError(ErrorContext{"", 0, key},
                       "'" + item + "' is not a number in [0, 100] (centimetres)");
    }
    values.push_back(v);
  }
  return values;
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

// T Exp(-xi) with xi = (omega, rho): the rotation by the angle-axis omega and the translation rho,
// both in the camera frame (to first order the SE(3) exponential; exact for the covariance).
Pose Perturb(const Pose& T_true, const Vector6d& xi) {
  const Eigen::Vector3d omega = xi.head<3>();
  const Eigen::Vector3d rho = xi.tail<3>();
  Pose delta = Pose::Identity();
  const double angle = omega.norm();
  if (angle > 0.0) delta.linear() = Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
  delta.translation() = rho;
  return T_true * delta.inverse();
}

struct Result {
  std::string trajectory, integrator, weights;
  double level_cm = 0;
  double acc_mean = 0, acc_median = 0, acc_p90 = 0;         // metres
  double comp_within_2vox = 0;                              // share
  double masked_mean = 0, masked_p90 = 0, masked_comp = 0;  // the mesh at W_min = min_weight
  std::size_t vertices = 0;
  double integrate_ms = 0;  // per frame
};

std::string Mm(double m) { return Format("%.2f", 1e3 * m); }

}  // namespace

int RunPoseNoise(const PoseNoiseArgs& args) {
  const std::vector<double> levels_cm = ParseLevels(args.levels_cm, "--levels-cm");
  const std::vector<std::string> trajectories = SplitList(args.trajectories, "--trajectories");
  CheckItems(trajectories, {"orbit", "walk", "loop", "fast"}, "--trajectories");
  const std::vector<std::string> names = SplitList(args.integrators, "--integrators");
  CheckItems(names, {"weighted", "rls", "rfusion"}, "--integrators");
  CheckItems({args.depth_noise}, {"none", "kinect", "stereo"}, "--depth-noise");
  const Camera camera = ParseResolution(args.resolution);
  if (args.frames < 2 || args.frames > 10000) {
    throw InputError(ErrorContext{"", 0, "--frames"}, "must be in [2, 10000]");
  }
  if (!(args.voxel_size_m >= 0.002 && args.voxel_size_m <= 0.2)) {
    throw InputError(ErrorContext{"", 0, "--voxel-size"}, "must be in [0.002, 0.2] m");
  }
  if (!(args.truncation_voxels == 0.0 || args.truncation_voxels >= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--truncation-voxels"}, "must be 0 (auto) or >= 1");
  }
  if (!(args.rotation_per_translation >= 0.0 && args.rotation_per_translation <= 100.0)) {
    throw InputError(ErrorContext{"", 0, "--rotation-per-translation"},
                     "must be in [0, 100] rad/m");
  }
  if (!(args.noisy_fraction >= 0.0 && args.noisy_fraction <= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--noisy-fraction"}, "must be in [0, 1]");
  }
  if (!(args.quiet_ratio >= 0.0 && args.quiet_ratio <= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--quiet-ratio"}, "must be in [0, 1]");
  }
  if (!(args.min_weight >= 0.0 && std::isfinite(args.min_weight))) {
    throw InputError(ErrorContext{"", 0, "--min-weight"}, "must be finite and >= 0");
  }
  if (!(args.depth_sigma_m >= 0.0 && args.depth_sigma_m <= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--depth-sigma"}, "must be in [0, 1] m (0 = estimate)");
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
  mapping::MeshOptions mesh_options;
  mesh_options.compute_normals = false;
  mesh_options.compute_colors = false;
  eval::SurfaceEvalOptions eval_options;
  eval_options.gt_samples = static_cast<std::size_t>(args.samples);
  eval_options.seed = args.seed;
  synth::DepthNoiseOptions depth_noise;
  depth_noise.model = ParseDepthNoise(args.depth_noise);
  depth_noise.stereo_sigma_px = 0.3 * camera.width / 640.0;

  const std::size_t runs = trajectories.size() * levels_cm.size();
  std::size_t run = 0;
  std::vector<Result> results;
  std::vector<double> median_depths, depth_sigmas, truncations;
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t ti = 0; ti < trajectories.size(); ++ti) {
    const std::string& trajectory_name = trajectories[ti];
    const Trajectory traj = synth::MakeTrajectory(
        synth::SceneKind::kRoom, ParseTrajectory(trajectory_name), args.frames, 30.0);
    const std::size_t n = traj.size();
    // Depth images (with the depth noise) once per trajectory; every level fuses the same ones.
    std::vector<cv::Mat> depth(n);
    std::vector<float> valid_depths;
    for (std::size_t i = 0; i < n; ++i) {
      synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c, render_options);
      std::seed_seq seq{static_cast<std::uint32_t>(args.seed), static_cast<std::uint32_t>(ti),
                        static_cast<std::uint32_t>(i), 7u};
      std::mt19937_64 rng(seq);
      synth::ApplyDepthNoise(depth_noise, camera, view.cos_incidence, &rng, &view.depth);
      for (int v = 0; v < view.depth.rows; v += 8) {
        for (int u = 0; u < view.depth.cols; u += 8) {
          const float z = view.depth.at<float>(v, u);
          if (std::isfinite(z) && z > 0.0f) valid_depths.push_back(z);
        }
      }
      depth[i] = view.depth;
    }
    std::nth_element(valid_depths.begin(), valid_depths.begin() + valid_depths.size() / 2,
                     valid_depths.end());
    median_depths.push_back(valid_depths.empty() ? 0.0 : valid_depths[valid_depths.size() / 2]);

    // The noise of each frame: which frames are noisy, and the unit draw n_i.
    std::seed_seq pose_seq{static_cast<std::uint32_t>(args.seed), static_cast<std::uint32_t>(ti),
                           11u};
    std::mt19937_64 pose_rng(pose_seq);
    std::vector<std::size_t> order(n);
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::shuffle(order.begin(), order.end(), pose_rng);
    const auto noisy_count =
        static_cast<std::size_t>(std::lround(args.noisy_fraction * static_cast<double>(n)));
    std::vector<double> scale(n, args.quiet_ratio);
    for (std::size_t k = 0; k < noisy_count; ++k) scale[order[k]] = 1.0;
    std::normal_distribution<double> normal(0.0, 1.0);
    std::vector<Vector6d> unit(n);
    for (auto& u : unit) {
      for (int k = 0; k < 6; ++k) u[k] = normal(pose_rng);
    }

    // Truncation and the depth sigma the constant weights stand for (pose-aware runs).
    mapping::TsdfGridOptions grid_options;
    grid_options.voxel_size_m = tau;
    mapping::DepthNoiseEstimateOptions eo;
    const double estimated_sigma = mapping::EstimateDepthNoise(depth.front(), eo).sigma_m;
    grid_options.truncation_m = args.truncation_voxels > 0.0
                                    ? args.truncation_voxels * tau
                                    : mapping::TruncationForNoise(estimated_sigma, tau);
    const double depth_sigma =
        args.depth_sigma_m > 0.0 ? args.depth_sigma_m : std::max(estimated_sigma, 0.001);
    depth_sigmas.push_back(depth_sigma);
    truncations.push_back(grid_options.truncation_m);

    for (double level_cm : levels_cm) {
      ++run;
      const double sigma_t = 0.01 * level_cm;
      const double sigma_theta = args.rotation_per_translation * sigma_t;
      std::vector<Pose, Eigen::aligned_allocator<Pose>> poses(n);
      std::vector<Matrix6d, Eigen::aligned_allocator<Matrix6d>> covariance(n);
      for (std::size_t i = 0; i < n; ++i) {
        Vector6d sigma;
        sigma << Eigen::Vector3d::Constant(scale[i] * sigma_theta),
            Eigen::Vector3d::Constant(scale[i] * sigma_t);
        poses[i] = Perturb(traj[i].T_w_c, sigma.cwiseProduct(unit[i]));
        covariance[i] = sigma.cwiseProduct(sigma).asDiagonal();
      }
      std::string line = Format("[pose-noise %zu/%zu] %-5s sigma_t %4.1f cm:", run, runs,
                                trajectory_name.c_str(), level_cm);
      for (const std::string& name : names) {
        for (const bool aware : {false, true}) {
          mapping::IntegratorOptions options;
          options.pose_aware_weights = aware;
          // Constant weights stand for depth noise sigma_ref / sqrt(constant_weight) (§13).
          if (aware) options.noise_reference_sigma_m = depth_sigma;
          const auto integrator = mapping::MakeIntegrator(name, options);
          mapping::TsdfGrid grid(grid_options);
          const auto start = std::chrono::steady_clock::now();
          for (std::size_t i = 0; i < n; ++i) {
            integrator->Integrate(depth[i], camera, poses[i], &grid, {},
                                  mapping::PoseUncertainty::FromCovariance(covariance[i]));
          }
          const double ms =
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                  .count();
          Result r{trajectory_name, name, aware ? "pose_aware" : "plain", level_cm};
          r.integrate_ms = ms / static_cast<double>(n);
          // (mean, median, p90, completeness within 2 voxels) of the mesh at W_min.
          auto evaluate = [&](double min_weight, std::size_t* vertices) {
            mapping::MeshOptions mo = mesh_options;
            mo.min_weight = min_weight;
            const Mesh mesh = mapping::ExtractMesh(grid, mo);
            if (vertices) *vertices = mesh.vertices.size();
            const double nan = std::numeric_limits<double>::quiet_NaN();
            if (mesh.vertices.empty()) return std::array<double, 4>{nan, nan, nan, 0.0};
            const eval::SurfaceEvalResult e = eval::EvaluateSurface(gt, mesh, eval_options);
            std::size_t within = 0;
            for (double d : e.completeness_distances_m) within += d <= 2.0 * tau;
            return std::array<double, 4>{
                e.accuracy.mean_m, e.accuracy.median_m, e.accuracy.p90_m,
                static_cast<double>(within) / static_cast<double>(std::max<std::size_t>(
                                                  1, e.completeness_distances_m.size()))};
          };
          const std::array<double, 4> full = evaluate(0.0, &r.vertices);
          r.acc_mean = full[0];
          r.acc_median = full[1];
          r.acc_p90 = full[2];
          r.comp_within_2vox = full[3];
          const std::array<double, 4> masked = evaluate(args.min_weight, nullptr);
          r.masked_mean = masked[0];
          r.masked_p90 = masked[2];
          r.masked_comp = masked[3];
          line += Format(" %s/%s %s mm", name.c_str(), aware ? "aware" : "plain",
                         Mm(r.acc_mean).c_str());
          results.push_back(r);
        }
      }
      const double elapsed_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "%s (accuracy mean; %.0f s)\n", line.c_str(), elapsed_s);
    }
  }

  // pose_noise_runs.csv: every run.
  std::ostringstream runs_csv;
  runs_csv << "trajectory,sigma_t_cm,integrator,weights,accuracy_mean_m,accuracy_median_m,"
              "accuracy_p90_m,completeness_within_2_voxels,masked_accuracy_mean_m,"
              "masked_accuracy_p90_m,masked_completeness_within_2_voxels,vertices,"
              "integrate_ms_per_frame\n";
  for (const Result& r : results) {
    runs_csv << r.trajectory << Format(",%.3f,", r.level_cm) << r.integrator << "," << r.weights
             << Format(",%.6f,%.6f,%.6f,%.5f,%.6f,%.6f,%.5f,%zu,%.2f\n", r.acc_mean, r.acc_median,
                       r.acc_p90, r.comp_within_2vox, r.masked_mean, r.masked_p90, r.masked_comp,
                       r.vertices, r.integrate_ms);
  }
  WriteText(args.out + "/pose_noise_runs.csv", runs_csv.str());

  // Means over the trajectories per (level, integrator, weights); ratios are of those means.
  struct Aggregate {
    double mean = 0, median = 0, p90 = 0, comp = 0, ms = 0;
    double m_mean = 0, m_p90 = 0, m_comp = 0;
    int n = 0;
  };
  std::map<std::string, Aggregate> agg;
  auto key = [](double level, const std::string& integrator, const std::string& weights) {
    return Format("%.6f/", level) + integrator + "/" + weights;
  };
  for (const Result& r : results) {
    Aggregate& a = agg[key(r.level_cm, r.integrator, r.weights)];
    a.mean += r.acc_mean;
    a.median += r.acc_median;
    a.p90 += r.acc_p90;
    a.comp += r.comp_within_2vox;
    a.ms += r.integrate_ms;
    a.m_mean += r.masked_mean;
    a.m_p90 += r.masked_p90;
    a.m_comp += r.masked_comp;
    ++a.n;
  }
  for (auto& [k, a] : agg) {
    a.mean /= a.n;
    a.median /= a.n;
    a.p90 /= a.n;
    a.comp /= a.n;
    a.ms /= a.n;
    a.m_mean /= a.n;
    a.m_p90 /= a.n;
    a.m_comp /= a.n;
  }
  auto mean_of = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  };
  const double median_depth = mean_of(median_depths);

  std::ostringstream csv;
  csv << "sigma_t_cm,sigma_theta_deg,integrator,weights,accuracy_mean_m,accuracy_median_m,"
         "accuracy_p90_m,completeness_within_2_voxels,mean_ratio_to_plain,p90_ratio_to_plain,"
         "masked_accuracy_mean_m,masked_accuracy_p90_m,masked_completeness_within_2_voxels,"
         "integrate_ms_per_frame\n";
  std::ostringstream md;
  md << "# pose-noise: surface error vs injected pose noise, plain vs pose-aware weights\n\n";
  md << Format(
      "Room scene, %s, %d frames per trajectory (%s), %dx%d camera (f = %.1f px), voxel %.1f mm, "
      "truncation %.1f voxels (mean), depth noise %s (sigma_z for the pose-aware constant weights "
      "%.2f mm, mean). Noisy frames: %.0f %% (seeded) with sigma_t = level, sigma_theta = %.3g "
      "rad/m x sigma_t; the others %.3g x both. Median depth %.2f m. Accuracy = mesh vertices -> "
      "GT mesh, means over the trajectories; 'W_min' columns: the mesh without cells whose "
      "corners hold W < %.3g (units of measurements with the sigma_z noise).\n\n",
      args.integrators.c_str(), args.frames, args.trajectories.c_str(), camera.width, camera.height,
      camera.fx, 1e3 * tau, mean_of(truncations) / tau, args.depth_noise.c_str(),
      1e3 * mean_of(depth_sigmas), 100.0 * args.noisy_fraction, args.rotation_per_translation,
      args.quiet_ratio, median_depth, args.min_weight);
  md << "| sigma_t noisy cm | sigma_theta noisy deg | integrator | weights | acc. mean mm | "
        "acc. median mm | acc. p90 mm | compl. within 2 voxels | mean / plain | p90 / plain | "
        "W_min acc. mean / p90 mm | W_min compl. | ms per frame |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  nlohmann::json summary_rows = nlohmann::json::array();
  for (double level_cm : levels_cm) {
    const double theta_deg = args.rotation_per_translation * 0.01 * level_cm * 180.0 / kPi;
    for (const std::string& name : names) {
      const Aggregate& plain = agg[key(level_cm, name, "plain")];
      for (const std::string weights : {"plain", "pose_aware"}) {
        const Aggregate& a = agg[key(level_cm, name, weights)];
        const double ratio_mean = plain.mean > 0 ? a.mean / plain.mean : 1.0;
        const double ratio_p90 = plain.p90 > 0 ? a.p90 / plain.p90 : 1.0;
        csv << Format("%.3f,%.4f,", level_cm, theta_deg) << name << "," << weights
            << Format(",%.6f,%.6f,%.6f,%.5f,%.4f,%.4f,%.6f,%.6f,%.5f,%.2f\n", a.mean, a.median,
                      a.p90, a.comp, ratio_mean, ratio_p90, a.m_mean, a.m_p90, a.m_comp, a.ms);
        md << Format("| %.1f | %.2f | ", level_cm, theta_deg) << name << " | " << weights << " | "
           << Mm(a.mean) << " | " << Mm(a.median) << " | " << Mm(a.p90) << " | "
           << Format("%.3f | %.3f | %.3f | ", a.comp, ratio_mean, ratio_p90) << Mm(a.m_mean)
           << " / " << Mm(a.m_p90) << Format(" | %.3f | %.1f |\n", a.m_comp, a.ms);
        summary_rows.push_back({{"sigma_t_cm", level_cm},
                                {"sigma_theta_deg", theta_deg},
                                {"integrator", name},
                                {"weights", weights},
                                {"accuracy_mean_m", a.mean},
                                {"accuracy_median_m", a.median},
                                {"accuracy_p90_m", a.p90},
                                {"completeness_within_2_voxels", a.comp},
                                {"mean_ratio_to_plain", ratio_mean},
                                {"p90_ratio_to_plain", ratio_p90},
                                {"masked_accuracy_mean_m", a.m_mean},
                                {"masked_accuracy_p90_m", a.m_p90},
                                {"masked_completeness_within_2_voxels", a.m_comp},
                                {"integrate_ms_per_frame", a.ms}});
      }
    }
  }
  WriteText(args.out + "/pose_noise.csv", csv.str());
  WriteText(args.out + "/pose_noise.md", md.str());
  std::printf("%s", md.str().c_str());

  mapping::IntegratorOptions aware_options;
  aware_options.pose_aware_weights = true;
  UpdateSummary(
      args.out, "pose_noise",
      {{"resolution", args.resolution},
       {"voxel_size_m", tau},
       {"truncation_m", truncations},
       {"frames", args.frames},
       {"trajectories", trajectories},
       {"levels_cm", levels_cm},
       {"rotation_per_translation_rad_per_m", args.rotation_per_translation},
       {"noisy_fraction", args.noisy_fraction},
       {"quiet_ratio", args.quiet_ratio},
       {"depth_noise", args.depth_noise},
       {"depth_sigma_m", depth_sigmas},
       {"median_depth_m", median_depths},
       {"integrators", names},
       {"samples", args.samples},
       {"mesh_min_weight_masked", args.min_weight},
       {"seed", args.seed},
       {"integrator_options_plain", mapping::DescribeOptions(mapping::IntegratorOptions{})},
       {"integrator_options_pose_aware",
        mapping::DescribeOptions(aware_options) + " noise_reference_sigma_m=depth_sigma_m"},
       {"rows", summary_rows}});
  if (!args.no_plots) RunPlot("pose_noise", args.out);
  return kExitOk;
}

}  // namespace dg::cli::experiment
