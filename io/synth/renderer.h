#pragma once
// Ray-casting renderer of a synthetic Scene: one ray per pixel centre through the BVH.

#include <opencv2/core/mat.hpp>

#include "core/camera.h"
#include "core/pose.h"
#include "io/synth/scene.h"

namespace dg::synth {

struct RenderOptions {
  bool render_color = true;    ///< shade colour (otherwise only depth and geometry)
  double max_depth_m = 200.0;  ///< rays stop here; beyond is a miss (NaN depth)
  Eigen::Vector3d light_dir_w = Eigen::Vector3d(0.3, 0.5, 1.0).normalized();  ///< towards light
  double ambient = 0.45;  ///< ambient share of the shading, 0..1
};

/// What one camera sees. All images have the camera's width x height.
struct RenderedView {
  cv::Mat depth;          ///< CV_32FC1, z in metres, NaN where no surface within max_depth_m
  cv::Mat color;          ///< CV_8UC3 BGR (empty when render_color is false)
  cv::Mat cos_incidence;  ///< CV_32FC1, cos of the angle between view ray and surface normal
  cv::Mat primitive;      ///< CV_32SC1, index of the visible solid, -1 for a miss
};

/// Renders `scene` seen by `camera` at pose `T_w_c` (camera to world, OpenCV camera frame).
RenderedView Render(const Scene& scene, const Camera& camera, const Pose& T_w_c,
                    const RenderOptions& options = {});

/// Luminance (ITU-R BT.601) of a BGR image as CV_8UC1.
cv::Mat ToGray(const cv::Mat& bgr);

}  // namespace dg::synth
