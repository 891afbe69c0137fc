// `dualgrid experiment convergence` (ALGORITHMS.md §9, thesis §3.3.1, §4.3.1, Fig. 5.4 and 5.6;
// docs/experiments.md): a piecewise depth profile z(x) — planar, curved and sharp-edged parts —
// extruded along y and seen by a fixed pinhole camera; every instance is the exact depth image
// plus N(0, sigma) per pixel. After each instance, for every integrator, the zero crossing of
// the fused TSDF along the probe pixel rays is compared with the profile (distance in the x-z
// plane to the polyline of the profile, vertical walls included): the mean absolute surface error.
// The probes run along voxel columns (the thesis's 1-D SDF signal), see below.

#include <algorithm>
#include <chrono>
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
#include "mapping/integrator.h"
#include "mapping/ray_probe.h"
#include "mapping/tsdf_grid.h"

namespace dg::cli::experiment {

namespace {

constexpr double kProfileDepthM = 2.0;  // depth of the profile's base line
constexpr double kProfileHalfWidthM = 0.8;

// The piecewise profile, metres (x to the right, z forward, camera at the origin):
//   [-0.8, -0.4) a slanted plane 2.10 -> 2.00 m;
//   [-0.4,  0.0) a smooth bump towards the camera, 2.0 - 0.15 sin(pi (x + 0.4) / 0.4);
//   [ 0.0,  0.4) a plateau at 1.85 m (sharp 15 cm steps at x = 0 and x = 0.4);
//   [ 0.4,  0.8] a triangular ridge 2.0 -> 1.8 (at x = 0.6) -> 2.0 m (a sharp crest).
double ProfileZ(double x) {
  if (x < -0.4) return 2.10 - 0.25 * (x + 0.8);
  if (x < 0.0) return 2.0 - 0.15 * std::sin(M_PI * (x + 0.4) / 0.4);
  if (x < 0.4) return 1.85;
  return 2.0 - 0.2 * std::max(0.0, 1.0 - std::abs(x - 0.6) / 0.2);
}

class Profile {
 public:
  Profile() {
    // Polyline at 1 mm, with both one-sided values at the steps (vertical wall segments).
    const double dx = 0.001;
    const double lo = -kProfileHalfWidthM - 0.3, hi = kProfileHalfWidthM + 0.3;
    for (int i = 0; lo + i * dx <= hi + 1e-12; ++i) {
      const double x = lo + i * dx;
      for (double step : {-0.4, 0.0, 0.4}) {
        if (std::abs(x - step) < 0.5 * dx) points_.emplace_back(x, ProfileZ(x - 1e-9));
      }
      points_.emplace_back(x, ProfileZ(x));
    }
  }

  /// Depth (camera z) where the pixel ray x = a z first meets the profile.
  double RayDepth(double a) const {
    auto h = [&](double z) { return z - ProfileZ(a * z); };  // < 0 in front of the surface
    double z0 = 1.0;
    for (double z = 1.0; z < 3.5; z += 0.001) {
      if (h(z) >= 0.0) {
        double lo = z0, hi = z;
        for (int i = 0; i < 60; ++i) {
          const double mid = 0.5 * (lo + hi);
          (h(mid) >= 0.0 ? hi : lo) = mid;
        }
        return hi;
      }
      z0 = z;
    }
    return std::numeric_limits<double>::quiet_NaN();
  }

  /// Distance in the x-z plane from (x, z) to the profile polyline.
  double Distance(double x, double z) const {
    // Segments are sorted by x; scan outwards from x while they can still be closer.
    const auto it = std::lower_bound(points_.begin(), points_.end(), x,
                                     [](const Eigen::Vector2d& p, double v) { return p.x() < v; });
    const std::ptrdiff_t start = std::clamp<std::ptrdiff_t>(
        it - points_.begin(), 1, static_cast<std::ptrdiff_t>(points_.size()) - 1);
    double best = std::numeric_limits<double>::infinity();
    const Eigen::Vector2d p(x, z);
    for (int dir : {-1, 1}) {
      for (std::ptrdiff_t i = start; i >= 1 && i < static_cast<std::ptrdiff_t>(points_.size());
           i += dir) {
        const Eigen::Vector2d& a = points_[i - 1];
        const Eigen::Vector2d& b = points_[i];
        if (std::min(std::abs(a.x() - x), std::abs(b.x() - x)) > best &&
            (dir < 0 ? b.x() < x : a.x() > x)) {
          break;
        }
        const Eigen::Vector2d ab = b - a;
        const double len2 = ab.squaredNorm();
        const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
        best = std::min(best, (a + t * ab - p).norm());
      }
    }
    return best;
  }

 private:
  std::vector<Eigen::Vector2d> points_;
};

struct Probe {
  Eigen::Vector3d origin;  // (x, y, 0) of a voxel column
  double z_true;           // where the column meets the profile
};

}  // namespace

int RunConvergence(const ConvergenceArgs& args) {
  if (args.instances < 1 || args.instances > 100000) {
    throw InputError(ErrorContext{"", 0, "--instances"}, "must be in [1, 100000]");
  }
  if (!(args.noise_voxels >= 0.0)) {
    throw InputError(ErrorContext{"", 0, "--noise-voxels"}, "must be >= 0");
  }
  if (!(args.voxel_size_m >= 0.002 && args.voxel_size_m <= 0.05)) {
    throw InputError(ErrorContext{"", 0, "--voxel-size"}, "must be in [0.002, 0.05] m");
  }
  if (!(args.truncation_voxels == 0.0 || args.truncation_voxels >= 1.0)) {
    throw InputError(ErrorContext{"", 0, "--truncation-voxels"}, "must be 0 (auto) or >= 1");
  }
  if (args.rows < 1 || args.rows > 256) {
    throw InputError(ErrorContext{"", 0, "--rows"}, "must be in [1, 256]");
  }
  const std::vector<std::string> names = SplitList(args.integrators, "--integrators");
  CheckItems(names, {"weighted", "rls", "rfusion"}, "--integrators");
  EnsureDirectory(args.out);

  const double tau = args.voxel_size_m;
  const double sigma_m = args.noise_voxels * tau;
  const double mu_voxels =
      args.truncation_voxels > 0 ? args.truncation_voxels : std::max(3.0, 3.0 * args.noise_voxels);
  const double mu = mu_voxels * tau;
  // One pixel per voxel at the profile's depth; the image spans the profile's width.
  const double fx = kProfileDepthM / tau;
  const int width = static_cast<int>(std::lround(2.0 * kProfileHalfWidthM / tau));
  const Camera camera{fx, fx, 0.5 * (width - 1), 0.5 * (args.rows - 1), width, args.rows};
  const Profile profile;

  // Exact depth per column (the profile does not vary along y), then the noisy instances.
  std::vector<float> column_depth(width);
  for (int u = 0; u < width; ++u) {
    column_depth[u] = static_cast<float>(profile.RayDepth((u - camera.cx) / camera.fx));
  }
  std::mt19937_64 rng(args.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<cv::Mat> instances;
  for (int k = 0; k < args.instances; ++k) {
    cv::Mat depth(args.rows, width, CV_32FC1);
    for (int v = 0; v < args.rows; ++v) {
      for (int u = 0; u < width; ++u) {
        depth.at<float>(v, u) = static_cast<float>(column_depth[u] + sigma_m * noise(rng));
      }
    }
    instances.push_back(depth);
  }

  // Probes: the thesis's SDF signal is the column of voxels along the viewing direction, so the
  // fused TSDF is read along +z through voxel centres (x_i, y_j) — no interpolation across
  // columns — for the 4 central voxel rows in y and every voxel column within 90 % of the
  // profile's half-width. z_true = ProfileZ(x) (the column meets the profile there).
  std::vector<Probe> probes;
  const int half_columns = static_cast<int>(std::floor(0.9 * kProfileHalfWidthM / tau));
  for (int j = -2; j < 2; ++j) {
    for (int i = -half_columns; i < half_columns; ++i) {
      probes.push_back(
          {Eigen::Vector3d((i + 0.5) * tau, (j + 0.5) * tau, 0.0), ProfileZ((i + 0.5) * tau)});
    }
  }
  if (args.rows < 4) {  // fewer rows than the probes' 4 voxel rows: keep the central ones
    probes.erase(std::remove_if(probes.begin(), probes.end(),
                                [&](const Probe& p) {
                                  return std::abs(p.origin.y()) > 0.5 * args.rows * tau;
                                }),
                 probes.end());
  }

  mapping::TsdfGridOptions grid_options;
  grid_options.voxel_size_m = tau;
  grid_options.truncation_m = mu;
  // Per integrator and instance: the signal error |z_cross - z_true| along the columns (the
  // thesis's measure, primary) and the distance of the crossing to the profile (secondary).
  std::map<std::string, std::vector<double>> error_voxels;
  std::map<std::string, std::vector<double>> distance_voxels;
  std::map<std::string, std::vector<double>> missing;  // share of probes without a crossing
  std::map<std::string, double> ms_per_instance;
  for (const std::string& name : names) {
    const auto integrator = mapping::MakeIntegrator(name, mapping::IntegratorOptions{});
    mapping::TsdfGrid grid(grid_options);
    double integrate_ms = 0.0;
    for (int k = 0; k < args.instances; ++k) {
      const auto start = std::chrono::steady_clock::now();
      integrator->Integrate(instances[k], camera, Pose::Identity(), &grid);
      integrate_ms +=
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count();
      mapping::RayProbeOptions probe_options;
      probe_options.step_m = 0.5 * tau;
      mapping::TsdfProbe probe(grid, probe_options);
      double sum = 0.0, sum_distance = 0.0;
      int found = 0;
      for (const Probe& p : probes) {
        const auto z = probe.ZeroCrossing(p.origin, Eigen::Vector3d::UnitZ(), p.z_true - 1.2 * mu,
                                          p.z_true + 1.2 * mu);
        if (!z) continue;
        sum += std::abs(*z - p.z_true);
        sum_distance += profile.Distance(p.origin.x(), *z);
        ++found;
      }
      const double nan = std::numeric_limits<double>::quiet_NaN();
      error_voxels[name].push_back(found ? sum / found / tau : nan);
      distance_voxels[name].push_back(found ? sum_distance / found / tau : nan);
      missing[name].push_back(1.0 - static_cast<double>(found) / probes.size());
    }
    ms_per_instance[name] = integrate_ms / args.instances;
    std::fprintf(stderr, "[convergence] %s: %d instances fused (%.2f ms each)\n", name.c_str(),
                 args.instances, ms_per_instance[name]);
  }

  // CSV: one row per instance count.
  std::ostringstream csv;
  csv << "instances";
  for (const std::string& name : names) csv << "," << name << "_error_voxels";
  for (const std::string& name : names) csv << "," << name << "_distance_voxels";
  for (const std::string& name : names) csv << "," << name << "_missing";
  csv << "\n";
  for (int k = 0; k < args.instances; ++k) {
    csv << (k + 1);
    for (const std::string& name : names) csv << Format(",%.6f", error_voxels[name][k]);
    for (const std::string& name : names) csv << Format(",%.6f", distance_voxels[name][k]);
    for (const std::string& name : names) csv << Format(",%.4f", missing[name][k]);
    csv << "\n";
  }
  WriteText(args.out + "/convergence.csv", csv.str());

  nlohmann::json summary = {
      {"voxel_size_m", tau},
      {"truncation_m", mu},
      {"noise_sigma_m", sigma_m},
      {"noise_sigma_voxels", args.noise_voxels},
      {"instances", args.instances},
      {"image", {{"width", width}, {"height", args.rows}, {"fx", fx}}},
      {"probes", probes.size()},
      {"seed", args.seed},
      {"integrator_options", mapping::DescribeOptions(mapping::IntegratorOptions{})},
  };
  std::printf(
      "convergence: %d instances, sigma = %.2f voxels (%.1f mm), tau = %.1f mm, mu = %.1f "
      "voxels, %zu probe columns\n",
      args.instances, args.noise_voxels, 1e3 * sigma_m, 1e3 * tau, mu_voxels, probes.size());
  auto sub_voxel = [&](const std::vector<double>& e, int* first_below, int* stays_below) {
    *first_below = -1;
    *stays_below = -1;
    for (int k = 0; k < args.instances; ++k) {
      if (*first_below < 0 && e[k] < 1.0) *first_below = k + 1;
    }
    for (int k = args.instances - 1; k >= 0 && e[k] < 1.0; --k) *stays_below = k + 1;
  };
  std::printf("mean |z_cross - z_true| along the voxel columns, voxels (thesis measure):\n");
  std::printf("%-9s %9s %9s %9s %9s %9s %14s %13s %19s\n", "", "err@1", "err@5", "err@10", "err@22",
              "err@last", "first<1 voxel", "stays<1 from", "distance: stays<1");
  for (const std::string& name : names) {
    const std::vector<double>& e = error_voxels[name];
    int first_below = 0, stays_below = 0, d_first = 0, d_stays = 0;
    sub_voxel(e, &first_below, &stays_below);
    sub_voxel(distance_voxels[name], &d_first, &d_stays);
    auto at = [&](const std::vector<double>& v, int n) {
      return n <= args.instances ? v[n - 1] : v.back();
    };
    const std::vector<double>& d = distance_voxels[name];
    summary["integrators"][name] = {
        {"first_sub_voxel_instance", first_below},
        {"stays_sub_voxel_from_instance", stays_below},
        {"error_voxels_at",
         {{"1", at(e, 1)},
          {"5", at(e, 5)},
          {"10", at(e, 10)},
          {"22", at(e, 22)},
          {"last", e.back()}}},
        {"distance_first_sub_voxel_instance", d_first},
        {"distance_stays_sub_voxel_from_instance", d_stays},
        {"distance_voxels_at",
         {{"1", at(d, 1)},
          {"5", at(d, 5)},
          {"10", at(d, 10)},
          {"22", at(d, 22)},
          {"last", d.back()}}},
        {"max_missing_share", *std::max_element(missing[name].begin(), missing[name].end())},
        {"integrate_ms_per_instance", ms_per_instance[name]},
    };
    std::printf("%-9s %9.3f %9.3f %9.3f %9.3f %9.3f %14d %13d %19d\n", name.c_str(), at(e, 1),
                at(e, 5), at(e, 10), at(e, 22), e.back(), first_below, stays_below, d_stays);
  }
  UpdateSummary(args.out, "convergence", summary);
  if (!args.no_plots && RunPlot("convergence", args.out)) {
    std::printf("plot: %s/convergence.png\n", args.out.c_str());
  }
  return kExitOk;
}

}  // namespace dg::cli::experiment
