#include "tracking/disparity_offset.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dg::tracking {

void DisparityOffsetOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (min_track_frames < 2) fail("disparity_offset.min_track_frames", "must be >= 2");
  if (!(max_depth_sigma_ratio > 0.0)) fail("disparity_offset.max_depth_sigma_ratio", "must be > 0");
  if (!(max_reprojection_rms_px > 0.0))
    fail("disparity_offset.max_reprojection_rms_px", "must be > 0");
  if (!(huber_px > 0.0)) fail("disparity_offset.huber_px", "must be > 0");
  if (min_samples < 2) fail("disparity_offset.min_samples", "must be >= 2");
}

namespace {

struct Triangulated {
  Eigen::Vector3d p_w;
  Eigen::Matrix3d covariance;  ///< of p_w at 1 px bearing noise
  double rms_px = 0.0;
};

// Left bearings of `obs` at the known poses: linear (DLT) start, then Gauss-Newton on the pixel
// error. False when the rays do not meet in front of the cameras.
bool Triangulate(const std::vector<const TrackObservation*>& obs, const std::vector<Pose>& T_c_w,
                 const optimization::PinholeParams& cam, Triangulated* out) {
  Eigen::MatrixXd A(2 * obs.size(), 4);
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const Eigen::Matrix<double, 3, 4> P =
        T_c_w[static_cast<std::size_t>(obs[i]->frame)].matrix().topRows<3>();
    const double a = (obs[i]->u - cam.cx) / cam.fx, b = (obs[i]->v - cam.cy) / cam.fy;
    A.row(2 * i) = P.row(0) - a * P.row(2);
    A.row(2 * i + 1) = P.row(1) - b * P.row(2);
  }
  const Eigen::Vector4d h =
      Eigen::JacobiSVD<Eigen::MatrixXd>(A, Eigen::ComputeFullV).matrixV().col(3);
  if (!(std::abs(h[3]) > 1e-12)) return false;
  Eigen::Vector3d X = h.head<3>() / h[3];
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  double sq = 0.0;
  for (int iteration = 0; iteration < 10; ++iteration) {
    H.setZero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    sq = 0.0;
    for (const TrackObservation* o : obs) {
      const Pose& T = T_c_w[static_cast<std::size_t>(o->frame)];
      const Eigen::Vector3d p = T * X;
      if (!(p.z() > 0.1)) return false;
      const double iz = 1.0 / p.z();
      const Eigen::Vector2d r(o->u - (cam.fx * p.x() * iz + cam.cx),
                              o->v - (cam.fy * p.y() * iz + cam.cy));
      Eigen::Matrix<double, 2, 3> J;
      J << cam.fx * iz, 0.0, -cam.fx * p.x() * iz * iz, 0.0, cam.fy * iz, -cam.fy * p.y() * iz * iz;
      const Eigen::Matrix<double, 2, 3> Jw = J * T.linear();
      H += Jw.transpose() * Jw;
      g += Jw.transpose() * r;
      sq += r.squaredNorm();
    }
    const Eigen::Vector3d dx = H.ldlt().solve(g);
    if (!dx.allFinite()) return false;
    X += dx;
    if (dx.norm() < 1e-6 * (1.0 + X.norm())) break;
  }
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(H);
  if (!lu.isInvertible()) return false;
  out->p_w = X;
  out->covariance = lu.inverse();
  out->rms_px = std::sqrt(sq / (2.0 * static_cast<double>(obs.size())));
  return true;
}

// Huber M-estimate of the location of `e`, started at the median.
double HuberLocation(std::vector<double> e, double k) {
  std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2), e.end());
  double m = e[e.size() / 2];
  for (int iteration = 0; iteration < 50; ++iteration) {
    double sw = 0.0, swe = 0.0;
    for (double x : e) {
      const double w = std::min(1.0, k / std::max(std::abs(x - m), 1e-12));
      sw += w;
      swe += w * x;
    }
    const double next = swe / sw;
    if (std::abs(next - m) < 1e-9) return next;
    m = next;
  }
  return m;
}

}  // namespace

DisparityOffsetEstimate EstimateDisparityOffset(
    const std::unordered_map<std::int64_t, std::vector<TrackObservation>>& tracks,
    const std::vector<Pose>& T_w_c, const optimization::PinholeParams& cam,
    const DisparityOffsetOptions& options) {
  options.Check();
  DisparityOffsetEstimate out;
  std::vector<Pose> T_c_w(T_w_c.size());
  for (std::size_t i = 0; i < T_w_c.size(); ++i) T_c_w[i] = T_w_c[i].inverse();
  const double fb = cam.fx * cam.baseline_m;
  std::vector<double> predicted, measured;
  std::vector<const TrackObservation*> obs;
  for (const auto& [id, track] : tracks) {
    obs.clear();
    for (const TrackObservation& o : track) {
      if (o.frame >= 0 && static_cast<std::size_t>(o.frame) < T_w_c.size()) obs.push_back(&o);
    }
    if (static_cast<int>(obs.size()) < options.min_track_frames) continue;
    Triangulated t;
    if (!Triangulate(obs, T_c_w, cam, &t) || t.rms_px > options.max_reprojection_rms_px) continue;
    bool used = false;
    for (const TrackObservation* o : obs) {
      if (!std::isfinite(o->u_right)) continue;
      const Pose& T = T_c_w[static_cast<std::size_t>(o->frame)];
      const Eigen::Vector3d p = T * t.p_w;
      if (!(p.z() > 0.1)) continue;
      const double sigma_z = std::sqrt((T.linear() * t.covariance * T.linear().transpose())(2, 2));
      if (!(sigma_z <= options.max_depth_sigma_ratio * p.z())) continue;
      predicted.push_back(fb / p.z());
      measured.push_back(o->u - o->u_right);
      used = true;
    }
    out.tracks += used ? 1 : 0;
  }
  out.samples = predicted.size();
  if (static_cast<int>(out.samples) < options.min_samples) return out;

  std::vector<double> e(out.samples);
  for (std::size_t i = 0; i < e.size(); ++i) e[i] = measured[i] - predicted[i];
  out.offset_px = HuberLocation(e, options.huber_px);
  // Line measured = a predicted + b by iteratively reweighted least squares (Huber weights).
  double a = 1.0, b = out.offset_px;
  for (int iteration = 0; iteration < 50; ++iteration) {
    Eigen::Matrix2d N = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (std::size_t i = 0; i < e.size(); ++i) {
      const double r = measured[i] - (a * predicted[i] + b);
      const double w = std::min(1.0, options.huber_px / std::max(std::abs(r), 1e-12));
      const Eigen::Vector2d x(predicted[i], 1.0);
      N += w * x * x.transpose();
      rhs += w * measured[i] * x;
    }
    const Eigen::Vector2d s = N.ldlt().solve(rhs);
    if (!s.allFinite()) break;
    const bool done = std::abs(s[0] - a) < 1e-9 && std::abs(s[1] - b) < 1e-9;
    a = s[0];
    b = s[1];
    if (done) break;
  }
  out.line_slope = a;
  out.line_offset_px = b;
  std::vector<double> d = predicted;
  std::sort(d.begin(), d.end());
  auto at = [&](double q) {
    return d[static_cast<std::size_t>(q * static_cast<double>(d.size() - 1))];
  };
  out.disparity_p10_px = at(0.1);
  out.disparity_p50_px = at(0.5);
  out.disparity_p90_px = at(0.9);
  out.ok = std::isfinite(out.offset_px);
  return out;
}

}  // namespace dg::tracking
