#include "tracking/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace dg::tracking {

void StereoMatchOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(min_disparity_px >= 0.0)) fail("stereo.min_disparity_px", "must be >= 0");
  if (!(max_disparity_px > min_disparity_px))
    fail("stereo.max_disparity_px", "must be > stereo.min_disparity_px");
  if (!(max_row_difference_px >= 0.0)) fail("stereo.max_row_difference_px", "must be >= 0");
  if (max_descriptor_distance < 0 || max_descriptor_distance > 256)
    fail("stereo.max_descriptor_distance", "must be 0..256");
  if (!(ratio > 0.0 && ratio <= 1.0)) fail("stereo.ratio", "must be in (0, 1]");
  if (refine_window_half_px < 0) fail("stereo.refine_window_half_px", "must be >= 0");
  if (refine_search_px < 1) fail("stereo.refine_search_px", "must be >= 1");
  if (!(max_refine_shift_px > 0.0)) fail("stereo.max_refine_shift_px", "must be > 0");
  if (!(max_depth_m >= 0.0)) fail("stereo.max_depth_m", "must be >= 0");
  if (!std::isfinite(disparity_offset_px) || std::abs(disparity_offset_px) > 10.0)
    fail("stereo.disparity_offset_px", "must be within [-10, 10]");
}

double RefineRightColumn(const cv::Mat& left, const cv::Mat& right, double u_left, double v,
                         double u_right0, int h, int search) {
  const int ul = static_cast<int>(std::lround(u_left));
  const int vr = static_cast<int>(std::lround(v));
  const int ur0 = static_cast<int>(std::lround(u_right0));
  if (vr - h < 0 || vr + h >= left.rows || ul - h < 0 || ul + h >= left.cols) return NAN;
  if (ur0 - search - h < 0 || ur0 + search + h >= right.cols) return NAN;
  // Subtract the window means so that a brightness offset between the cameras does not bias SAD.
  auto window_mean = [&](const cv::Mat& img, int uc) {
    int s = 0;
    for (int dv = -h; dv <= h; ++dv) {
      const unsigned char* row = img.ptr<unsigned char>(vr + dv);
      for (int du = -h; du <= h; ++du) s += row[uc + du];
    }
    return static_cast<double>(s) / ((2 * h + 1) * (2 * h + 1));
  };
  const double mean_l = window_mean(left, ul);
  std::vector<double> cost(static_cast<std::size_t>(2 * search + 1));
  for (int k = -search; k <= search; ++k) {
    const int ur = ur0 + k;
    const double mean_r = window_mean(right, ur);
    double sad = 0.0;
    for (int dv = -h; dv <= h; ++dv) {
      const unsigned char* rl = left.ptr<unsigned char>(vr + dv);
      const unsigned char* rr = right.ptr<unsigned char>(vr + dv);
      for (int du = -h; du <= h; ++du)
        sad += std::abs((rl[ul + du] - mean_l) - (rr[ur + du] - mean_r));
    }
    cost[static_cast<std::size_t>(k + search)] = sad;
  }
  const auto best = std::min_element(cost.begin(), cost.end()) - cost.begin();
  if (best == 0 || best == 2 * search) return NAN;
  const double c0 = cost[best - 1], c1 = cost[best], c2 = cost[best + 1];
  const double denom = c0 - 2.0 * c1 + c2;
  double delta = denom > 0.0 ? 0.5 * (c0 - c2) / denom : 0.0;
  delta = std::clamp(delta, -1.0, 1.0);
  // The window was centred on the rounded left column: move the result by the same fraction.
  return ur0 + (static_cast<double>(best) - search) + delta + (u_left - ul);
}

StereoPoints MatchStereo(const Features& lf, const Features& rf, const cv::Mat& left,
                         const cv::Mat& right, const StereoRig& rig, const StereoMatchOptions& o) {
  const std::size_t n = lf.size();
  StereoPoints out;
  out.u_right.assign(n, NAN);
  out.p_c.assign(n, Eigen::Vector3d::Constant(NAN));
  // Right keypoints listed by every image row they may match (row +- tolerance at their scale).
  const int rows = left.rows;
  std::vector<std::vector<int>> by_row(static_cast<std::size_t>(rows));
  for (std::size_t j = 0; j < rf.size(); ++j) {
    const cv::KeyPoint& k = rf.keypoints[j];
    const double scale = k.size / 31.0;  // ORB: size = patch size (31) x level scale
    const double r = o.max_row_difference_px * scale;
    const int lo = std::max(0, static_cast<int>(std::floor(k.pt.y - r)));
    const int hi = std::min(rows - 1, static_cast<int>(std::ceil(k.pt.y + r)));
    for (int y = lo; y <= hi; ++y)
      by_row[static_cast<std::size_t>(y)].push_back(static_cast<int>(j));
  }
  std::vector<int> best_left_of_right(rf.size(), -1);
  std::vector<int> best_dist_of_right(rf.size(), std::numeric_limits<int>::max());
  std::vector<int> match(n, -1);
  for (std::size_t i = 0; i < n; ++i) {
    const cv::KeyPoint& kl = lf.keypoints[i];
    const int row = std::clamp(static_cast<int>(std::lround(kl.pt.y)), 0, rows - 1);
    int best = std::numeric_limits<int>::max(), second = std::numeric_limits<int>::max();
    int best_j = -1;
    double best_u = 0.0;
    const unsigned char* dl = lf.descriptors.ptr<unsigned char>(static_cast<int>(i));
    for (int j : by_row[static_cast<std::size_t>(row)]) {
      const cv::KeyPoint& kr = rf.keypoints[static_cast<std::size_t>(j)];
      if (std::abs(kr.octave - kl.octave) > 1) continue;
      const double d = kl.pt.x - kr.pt.x;
      if (d < o.min_disparity_px || d > o.max_disparity_px) continue;
      const int dist = DescriptorDistance(dl, rf.descriptors.ptr<unsigned char>(j));
      if (dist < best) {
        if (best_j < 0 || std::abs(kr.pt.x - best_u) > 2.0) second = best;
        best = dist;
        best_j = j;
        best_u = kr.pt.x;
      } else if (dist < second && std::abs(kr.pt.x - best_u) > 2.0) {
        second = dist;
      }
    }
    if (best_j < 0 || best > o.max_descriptor_distance) continue;
    if (second != std::numeric_limits<int>::max() && best > o.ratio * second) continue;
    // One left keypoint per right keypoint: keep the closer descriptor.
    const auto bj = static_cast<std::size_t>(best_j);
    if (best < best_dist_of_right[bj]) {
      if (best_left_of_right[bj] >= 0) match[static_cast<std::size_t>(best_left_of_right[bj])] = -1;
      best_left_of_right[bj] = static_cast<int>(i);
      best_dist_of_right[bj] = best;
      match[i] = best_j;
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (match[i] < 0) continue;
    const cv::KeyPoint& kl = lf.keypoints[i];
    double ur = rf.keypoints[static_cast<std::size_t>(match[i])].pt.x;
    if (o.refine_window_half_px > 0) {
      const double refined = RefineRightColumn(left, right, kl.pt.x, kl.pt.y, ur,
                                               o.refine_window_half_px, o.refine_search_px);
      if (!std::isfinite(refined) || std::abs(refined - ur) > o.max_refine_shift_px) continue;
      ur = refined;
    }
    ur += o.disparity_offset_px;
    const double d = kl.pt.x - ur;
    if (d < o.min_disparity_px || d > o.max_disparity_px) continue;
    const double z = rig.left.fx * rig.baseline_m / d;
    if (o.max_depth_m > 0.0 && z > o.max_depth_m) continue;
    out.u_right[i] = ur;
    out.p_c[i] = rig.left.Unproject(kl.pt.x, kl.pt.y, z);
    ++out.matched;
  }
  return out;
}

StereoPoints PointsFromDepth(const Features& features, const cv::Mat& depth, const Camera& camera,
                             double virtual_baseline_m, double min_depth_m, double max_depth_m) {
  CV_Assert(depth.type() == CV_32FC1);
  StereoPoints out;
  const std::size_t n = features.size();
  out.u_right.assign(n, NAN);
  out.p_c.assign(n, Eigen::Vector3d::Constant(NAN));
  for (std::size_t i = 0; i < n; ++i) {
    const cv::Point2f& pt = features.keypoints[i].pt;
    const int u = static_cast<int>(std::lround(pt.x));
    const int v = static_cast<int>(std::lround(pt.y));
    if (u < 0 || v < 0 || u >= depth.cols || v >= depth.rows) continue;
    const float z = depth.at<float>(v, u);
    if (!std::isfinite(z) || z < min_depth_m || (max_depth_m > 0.0 && z > max_depth_m)) continue;
    out.u_right[i] = pt.x - camera.fx * virtual_baseline_m / z;
    out.p_c[i] = camera.Unproject(pt.x, pt.y, z);
    ++out.matched;
  }
  return out;
}

}  // namespace dg::tracking
