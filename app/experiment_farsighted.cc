// `dualgrid experiment farsighted` (ALGORITHMS.md §9, thesis §5.2.2 and Fig. 5.8;
// docs/experiments.md): a flat wall seen by exactly two depth images from far away and at
// opposite oblique angles, with stereo depth noise sigma_z = z^2 sigma_d / (f B). Two cases:
//   - long-range: unbiased noise;
//   - far-sighted: in addition both depth images place the wall `bias_voxels` beyond the truth
//     (the thesis's "both depth measurements are far-sighted").
// For each integrator the zero crossing of the fused TSDF along the wall normal is found on a
// grid of points of the wall that both cameras see; reported: where it lands (mean signed
// offset, + = beyond the wall), its spread and mean |error|, in voxels. Each depth image fused
// alone (weighted) is reported too.

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>
#include <random>
#include <sstream>
#include <vector>

#include "app/experiment_internal.h"
#include "core/camera.h"
#include "core/error.h"
#include "core/pose.h"
#include "io/atomic_file.h"
#include "io/synth/noise.h"
#include "io/synth/trajectories.h"
#include "mapping/integrator.h"
#include "mapping/ray_probe.h"
#include "mapping/tsdf_grid.h"

namespace dg::cli::experiment {

namespace {

// The wall: the plane y = 0, |x| <= 1.5 m, |z| <= 1.5 m, facing -y (the cameras).
constexpr double kWallHalfM = 1.5;
constexpr double kProbeHalfM = 0.5;  // probes on |x|, |z| <= 0.5 m, seen by both cameras

cv::Mat RenderWall(const Camera& camera, const Pose& T_w_c) {
  cv::Mat depth(camera.height, camera.width, CV_32FC1,
                cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  const Eigen::Vector3d o = T_w_c.translation();
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d ray_c((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
      const Eigen::Vector3d ray_w = T_w_c.linear() * ray_c;  // z_c = 1 per unit of s
      if (!(ray_w.y() > 1e-9)) continue;
      const double s = -o.y() / ray_w.y();  // depth along the optical axis
      const Eigen::Vector3d p = o + s * ray_w;
      if (std::abs(p.x()) > kWallHalfM || std::abs(p.z()) > kWallHalfM) continue;
      depth.at<float>(v, u) = static_cast<float>(s);
    }
  }
  return depth;
}

struct Landing {
  double mean_signed_voxels = 0, std_voxels = 0, mean_abs_voxels = 0, p90_abs_voxels = 0;
  double centre_voxels = std::numeric_limits<double>::quiet_NaN();
  double found_share = 0;
  std::vector<double> profile_voxels;  // along x at z = 0 (NaN where none)
};

// Zero crossings along +y (into the wall) on the probe grid; offsets from y = 0 in voxels.
Landing Measure(const mapping::TsdfGrid& grid, double mu, const std::vector<double>& xs) {
  const double tau = grid.voxel_size_m();
  mapping::TsdfProbe probe(grid);
  auto crossing = [&](double x, double z) -> double {
    const Eigen::Vector3d origin(x, -1.5 * mu, z);
    const auto t = probe.ZeroCrossing(origin, Eigen::Vector3d::UnitY(), 0.0, 3.0 * mu);
    return t ? (*t - 1.5 * mu) / tau : std::numeric_limits<double>::quiet_NaN();
  };
  Landing l;
  std::vector<double> offsets, abs_offsets;
  int total = 0;
  const double step = 0.5 * tau;
  for (double x = -kProbeHalfM; x <= kProbeHalfM + 1e-9; x += step) {
    for (double z = -kProbeHalfM; z <= kProbeHalfM + 1e-9; z += step) {
      ++total;
      const double e = crossing(x + 0.123 * tau, z + 0.321 * tau);  // off the voxel lattice
      if (std::isnan(e)) continue;
      offsets.push_back(e);
      abs_offsets.push_back(std::abs(e));
    }
  }
  l.found_share = total ? static_cast<double>(offsets.size()) / total : 0.0;
  if (!offsets.empty()) {
    double sum = 0, sum2 = 0, sum_abs = 0;
    for (std::size_t i = 0; i < offsets.size(); ++i) {
      sum += offsets[i];
      sum2 += offsets[i] * offsets[i];
      sum_abs += abs_offsets[i];
    }
    const double n = static_cast<double>(offsets.size());
    l.mean_signed_voxels = sum / n;
    l.std_voxels = std::sqrt(std::max(0.0, sum2 / n - l.mean_signed_voxels * l.mean_signed_voxels));
    l.mean_abs_voxels = sum_abs / n;
    l.p90_abs_voxels = Percentile(abs_offsets, 90);
  }
  l.centre_voxels = crossing(0.0, 0.0);
  for (double x : xs) l.profile_voxels.push_back(crossing(x, 0.0));
  return l;
}

}  // namespace

int RunFarsighted(const FarsightedArgs& args) {
  if (!(args.range_m >= 0.5 && args.range_m <= 50.0)) {
    throw InputError(ErrorContext{"", 0, "--range"}, "must be in [0.5, 50] m");
  }
  if (!(args.angle_deg >= 0.0 && args.angle_deg <= 70.0)) {
    throw InputError(ErrorContext{"", 0, "--angle"}, "must be in [0, 70] degrees");
  }
  if (!(args.voxel_size_m >= 0.002 && args.voxel_size_m <= 0.2)) {
    throw InputError(ErrorContext{"", 0, "--voxel-size"}, "must be in [0.002, 0.2] m");
  }
  if (!(args.truncation_voxels >= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--truncation-voxels"}, "must be >= 1");
  }
  if (!(args.bias_voxels >= 0.0)) {
    throw InputError(ErrorContext{"", 0, "--bias-voxels"}, "must be >= 0");
  }
  if (!(args.stereo_sigma_px >= 0.0)) {
    throw InputError(ErrorContext{"", 0, "--stereo-sigma-px"}, "must be >= 0");
  }
  if (!(args.stereo_baseline_m > 0.0)) {
    throw InputError(ErrorContext{"", 0, "--baseline"}, "must be > 0");
  }
  const std::vector<std::string> names = SplitList(args.integrators, "--integrators");
  CheckItems(names, {"weighted", "rls", "rfusion"}, "--integrators");
  EnsureDirectory(args.out);

  const double tau = args.voxel_size_m;
  const double mu = args.truncation_voxels * tau;
  const Camera camera{525.0, 525.0, 319.5, 239.5, 640, 480};
  const double a = args.angle_deg * M_PI / 180.0;
  const Eigen::Vector3d target = Eigen::Vector3d::Zero();
  const Pose poses[2] = {
      synth::LookAt(Eigen::Vector3d(-args.range_m * std::sin(a), -args.range_m * std::cos(a), 0),
                    target),
      synth::LookAt(Eigen::Vector3d(args.range_m * std::sin(a), -args.range_m * std::cos(a), 0),
                    target)};
  const cv::Mat clean[2] = {RenderWall(camera, poses[0]), RenderWall(camera, poses[1])};
  // sigma_z at the wall centre: depth there is range (the optical axis passes through it).
  const double sigma_centre_m =
      args.range_m * args.range_m * args.stereo_sigma_px / (camera.fx * args.stereo_baseline_m);

  std::vector<double> xs;
  for (double x = -kProbeHalfM; x <= kProbeHalfM + 1e-9; x += 0.5 * tau) xs.push_back(x);

  struct Row {
    std::string scenario, fused;
    Landing landing;
  };
  std::vector<Row> rows;
  const struct {
    const char* name;
    double bias_voxels;
  } scenarios[] = {{"long_range", 0.0}, {"far_sighted", args.bias_voxels}};
  mapping::TsdfGridOptions grid_options;
  grid_options.voxel_size_m = tau;
  grid_options.truncation_m = mu;
  for (const auto& scenario : scenarios) {
    cv::Mat depth[2];
    for (int i = 0; i < 2; ++i) {
      depth[i] = clean[i].clone();
      synth::DepthNoiseOptions noise;
      noise.model = synth::DepthNoise::kStereo;
      noise.stereo_sigma_px = args.stereo_sigma_px;
      noise.stereo_baseline_m = args.stereo_baseline_m;
      std::mt19937_64 rng(args.seed * 1000 + static_cast<std::uint64_t>(i));
      synth::ApplyDepthNoise(noise, camera, {}, &rng, &depth[i]);
      const float bias = static_cast<float>(scenario.bias_voxels * tau);
      for (int v = 0; v < depth[i].rows; ++v) {
        float* row = depth[i].ptr<float>(v);
        for (int u = 0; u < depth[i].cols; ++u) row[u] += bias;  // NaN stays NaN
      }
    }
    for (int i = 0; i < 2; ++i) {
      mapping::TsdfGrid grid(grid_options);
      mapping::MakeIntegrator("weighted", {})->Integrate(depth[i], camera, poses[i], &grid);
      rows.push_back({scenario.name, "y" + std::to_string(i) + "_alone", Measure(grid, mu, xs)});
    }
    for (const std::string& name : names) {
      mapping::TsdfGrid grid(grid_options);
      const auto integrator = mapping::MakeIntegrator(name, mapping::IntegratorOptions{});
      for (int i = 0; i < 2; ++i) integrator->Integrate(depth[i], camera, poses[i], &grid);
      rows.push_back({scenario.name, name, Measure(grid, mu, xs)});
    }
    std::fprintf(stderr, "[farsighted] %s done\n", scenario.name);
  }

  std::ostringstream csv;
  csv << "scenario,fused,mean_signed_voxels,std_voxels,mean_abs_voxels,p90_abs_voxels,"
         "centre_voxels,found_share\n";
  for (const Row& r : rows) {
    const Landing& l = r.landing;
    csv << r.scenario << "," << r.fused
        << Format(",%.5f,%.5f,%.5f,%.5f,%.5f,%.4f\n", l.mean_signed_voxels, l.std_voxels,
                  l.mean_abs_voxels, l.p90_abs_voxels, l.centre_voxels, l.found_share);
  }
  WriteText(args.out + "/farsighted.csv", csv.str());
  std::ostringstream profile;
  profile << "scenario,x_m";
  for (std::size_t i = 0; i < rows.size() / 2; ++i) profile << "," << rows[i].fused;
  profile << "\n";
  const std::size_t per_scenario = rows.size() / 2;
  for (std::size_t s = 0; s < 2; ++s) {
    for (std::size_t k = 0; k < xs.size(); ++k) {
      profile << rows[s * per_scenario].scenario << Format(",%.4f", xs[k]);
      for (std::size_t i = 0; i < per_scenario; ++i) {
        profile << Format(",%.5f", rows[s * per_scenario + i].landing.profile_voxels[k]);
      }
      profile << "\n";
    }
  }
  WriteText(args.out + "/farsighted_profile.csv", profile.str());

  std::printf(
      "farsighted: wall at %.2f m, views at +-%.0f deg, tau = %.1f mm, mu = %.0f voxels, "
      "stereo sigma_z at the centre %.1f mm = %.2f voxels, far-sighted bias %.2f voxels\n",
      args.range_m, args.angle_deg, 1e3 * tau, args.truncation_voxels, 1e3 * sigma_centre_m,
      sigma_centre_m / tau, args.bias_voxels);
  std::printf("zero crossing vs the wall, voxels (+ = beyond the wall):\n");
  std::printf("%-12s %-10s %12s %8s %10s %10s %8s %7s\n", "scenario", "fused", "mean_signed", "std",
              "mean_abs", "p90_abs", "centre", "found");
  nlohmann::json summary = {
      {"range_m", args.range_m},
      {"angle_deg", args.angle_deg},
      {"voxel_size_m", tau},
      {"truncation_m", mu},
      {"bias_voxels", args.bias_voxels},
      {"sigma_z_centre_m", sigma_centre_m},
      {"stereo_sigma_px", args.stereo_sigma_px},
      {"stereo_baseline_m", args.stereo_baseline_m},
      {"seed", args.seed},
      {"integrator_options", mapping::DescribeOptions(mapping::IntegratorOptions{})}};
  for (const Row& r : rows) {
    const Landing& l = r.landing;
    std::printf("%-12s %-10s %12.3f %8.3f %10.3f %10.3f %8.3f %7.3f\n", r.scenario.c_str(),
                r.fused.c_str(), l.mean_signed_voxels, l.std_voxels, l.mean_abs_voxels,
                l.p90_abs_voxels, l.centre_voxels, l.found_share);
    summary["results"][r.scenario][r.fused] = {
        {"mean_signed_voxels", l.mean_signed_voxels}, {"std_voxels", l.std_voxels},
        {"mean_abs_voxels", l.mean_abs_voxels},       {"p90_abs_voxels", l.p90_abs_voxels},
        {"centre_voxels", l.centre_voxels},           {"found_share", l.found_share}};
  }
  UpdateSummary(args.out, "farsighted", summary);
  if (!args.no_plots && RunPlot("farsighted", args.out)) {
    std::printf("plot: %s/farsighted.png\n", args.out.c_str());
  }
  return kExitOk;
}

}  // namespace dg::cli::experiment
