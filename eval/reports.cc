#include "eval/reports.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "io/atomic_file.h"
#include "io/json_io.h"
#include "io/ply.h"

namespace dg::eval {

namespace {

std::string Format(const char* fmt, double a, double b = 0, double c = 0, double d = 0) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c, d);
  return buf;
}

const char* AlignmentName(Alignment a) {
  switch (a) {
    case Alignment::kNone:
      return "none";
    case Alignment::kSe3:
      return "se3";
    case Alignment::kSim3:
      return "sim3";
  }
  return "?";
}

}  // namespace

void WriteSurfaceReport(const std::string& dir, const SurfaceEvalResult& r, const Mesh& rec,
                        double max_error_m) {
  EnsureDirectory(dir);
  nlohmann::json j;
  j["accuracy"] = ToJson(r.accuracy);
  j["completeness"] = ToJson(r.completeness);
  j["definition"] = {
      {"accuracy", "distance of each reconstruction vertex to the nearest GT triangle"},
      {"completeness",
       "distance of each area-weighted GT sample to the nearest reconstruction "
       "triangle (or point)"}};
  WriteJson(dir + "/surface.json", j);

  const double bin = 0.001;
  const int bins = std::max(1, static_cast<int>(std::lround(max_error_m / bin)));
  auto histogram = [&](const std::vector<double>& d) {
    std::vector<std::size_t> h(static_cast<std::size_t>(bins) + 1, 0);
    for (double x : d) ++h[std::min<std::size_t>(static_cast<std::size_t>(x / bin), bins)];
    return h;
  };
  const auto ha = histogram(r.accuracy_distances_m);
  const auto hc = histogram(r.completeness_distances_m);
  WriteFileAtomically(dir + "/surface_histogram.csv", [&](std::ostream& out) {
    out << "bin_lo_m,bin_hi_m,accuracy_count,completeness_count\n";
    for (int i = 0; i <= bins; ++i) {
      out << i * bin << "," << (i == bins ? std::string("inf") : Format("%g", (i + 1) * bin)) << ","
          << ha[i] << "," << hc[i] << "\n";
    }
  });
  WriteFileAtomically(dir + "/surface_cdf.csv", [&](std::ostream& out) {
    out << "distance_m,accuracy_cdf,completeness_cdf\n";
    const double na = std::max<std::size_t>(1, r.accuracy_distances_m.size());
    const double nc = std::max<std::size_t>(1, r.completeness_distances_m.size());
    std::size_t ca = 0, cc = 0;
    for (int i = 0; i <= bins; ++i) {
      ca += ha[i];
      cc += hc[i];
      out << (i + 1) * bin << "," << ca / na << "," << cc / nc << "\n";
    }
  });
  WritePly(dir + "/heatmap.ply", ErrorHeatMap(rec, r.accuracy_distances_m, max_error_m));
}

void WriteTrajectoryReport(const std::string& dir, const TrajectoryErrors& e,
                           const AssociatedPoses& pairs, Alignment alignment) {
  EnsureDirectory(dir);
  nlohmann::json j;
  j["pairs"] = e.pairs;
  j["alignment"] = AlignmentName(alignment);
  j["scale"] = e.scale;
  j["ate_rmse_m"] = e.ate_rmse_m;
  j["ate_mean_m"] = e.ate_mean_m;
  j["ate_max_m"] = e.ate_max_m;
  j["rpe_trans_m"] = e.rpe_trans_m;
  j["rpe_rot_deg"] = e.rpe_rot_deg;
  j["rpe_trans_per_m"] = e.rpe_trans_per_m;
  j["t_rel_pct"] = e.t_rel_pct ? nlohmann::json(*e.t_rel_pct) : nlohmann::json(nullptr);
  j["r_rel_deg_per_100m"] =
      e.r_rel_deg_per_100m ? nlohmann::json(*e.r_rel_deg_per_100m) : nlohmann::json(nullptr);
  j["kitti_segments"] = e.kitti_segments;
  j["gt_length_m"] = e.gt_length_m;
  WriteJson(dir + "/traj.json", j);

  double scale = 1.0;
  const Eigen::Matrix4d S = Align(pairs, alignment, &scale);
  WriteFileAtomically(dir + "/traj_pairs.csv", [&](std::ostream& out) {
    out << "t_s,distance_m,gt_x,gt_y,gt_z,est_x,est_y,est_z,ate_m\n";
    char buf[256];
    for (std::size_t i = 0; i < pairs.gt.size(); ++i) {
      const Eigen::Vector3d g = pairs.gt[i].translation();
      const Eigen::Vector3d p =
          S.block<3, 3>(0, 0) * pairs.est[i].translation() + S.block<3, 1>(0, 3);
      std::snprintf(buf, sizeof(buf), "%.9f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n",
                    pairs.t_ns[i] * 1e-9, e.distance_m[i], g.x(), g.y(), g.z(), p.x(), p.y(), p.z(),
                    e.ate_per_pair_m[i]);
      out << buf;
    }
  });
}

std::string SurfaceSummary(const SurfaceEvalResult& r) {
  auto line = [](const char* name, const DistanceStats& s) {
    char buf[256];
    std::snprintf(
        buf, sizeof(buf),
        "%-13s mean %.2f mm  median %.2f mm  rms %.2f mm  p90 %.2f mm  within 1 cm %.1f %%"
        "  (%zu points)\n",
        name, 1e3 * s.mean_m, 1e3 * s.median_m, 1e3 * s.rms_m, 1e3 * s.p90_m, 100.0 * s.within_1cm,
        s.count);
    return std::string(buf);
  };
  return line("accuracy", r.accuracy) + line("completeness", r.completeness);
}

std::string TrajectorySummary(const TrajectoryErrors& e) {
  std::string s = Format("pairs %.0f  length %.1f m  ATE rmse %.4f m", static_cast<double>(e.pairs),
                         e.gt_length_m, e.ate_rmse_m) +
                  Format("  RPE %.4f m / %.4f deg per frame", e.rpe_trans_m, e.rpe_rot_deg);
  if (e.t_rel_pct) {
    s += Format("  KITTI t_rel %.3f %%  r_rel %.4f deg/100m", *e.t_rel_pct, *e.r_rel_deg_per_100m);
  } else {
    s += "  KITTI t_rel n/a (< 100 m)";
  }
  return s + "\n";
}

}  // namespace dg::eval
