#pragma once
// Pinhole camera and rectified stereo rig. OpenCV camera frame: x right, y down, z forward;
// pixel (u, v) with (0, 0) the centre of the top-left pixel (docs/frames.md).

#include <Eigen/Core>
#include <string>

namespace dg {

struct Camera {
  double fx = 0.0;  ///< focal length in pixels, x
  double fy = 0.0;  ///< focal length in pixels, y
  double cx = 0.0;  ///< principal point in pixels, x
  double cy = 0.0;  ///< principal point in pixels, y
  int width = 0;    ///< image width in pixels
  int height = 0;   ///< image height in pixels

  /// Throws InputError(`context`) when a field is not finite or not positive where it must be.
  void Check(const std::string& context = "camera") const;

  /// pi(p) = (fx x/z + cx, fy y/z + cy). Precondition: p.z() != 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& p_c) const {
    return {fx * p_c.x() / p_c.z() + cx, fy * p_c.y() / p_c.z() + cy};
  }
  /// The point at depth `z_m` (along the optical axis) seen at pixel (u, v).
  Eigen::Vector3d Unproject(double u, double v, double z_m) const {
    return {(u - cx) / fx * z_m, (v - cy) / fy * z_m, z_m};
  }
  /// True when (u, v) lies inside the image (pixel centres span [0, width-1] x [0, height-1]).
  bool InImage(const Eigen::Vector2d& uv) const {
    return uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < width - 0.5 && uv.y() < height - 0.5;
  }
  Eigen::Matrix3d K() const;

  bool operator==(const Camera& o) const {
    return fx == o.fx && fy == o.fy && cx == o.cx && cy == o.cy && width == o.width &&
           height == o.height;
  }
};

/// Rectified stereo pair: the right camera sits at +baseline_m along the left camera's x axis.
struct StereoRig {
  Camera left;
  Camera right;
  double baseline_m = 0.0;  ///< distance between the optical centres, metres (> 0)

  void Check(const std::string& context = "stereo rig") const;

  /// z = fx * B / d (ALGORITHMS.md §1). Returns NaN for d <= 0.
  double DisparityToDepth(double disparity_px) const;
  double DepthToDisparity(double depth_m) const { return left.fx * baseline_m / depth_m; }
};

}  // namespace dg
