#pragma once
// Fixtures for the mapping tests: hand-made depth images of planes and rendered frames of the
// synthetic room (io/synth), the ground truth the integrators are checked against.

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/error.h"
#include "core/pose.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"

namespace dg::mapping::test {

/// 81 x 61 pixels, f = 60 px, principal point on the centre pixel (40, 30).
inline Camera SmallCamera() { return Camera{60, 60, 40, 30, 81, 61}; }

/// A camera at `position` with the world axes (x right, y down, z forward).
inline Pose AxisAlignedPose(const Eigen::Vector3d& position) {
  Pose T = Pose::Identity();
  T.translation() = position;
  return T;
}

/// Depth of the plane z_w = plane_z_m seen from an axis-aligned camera at height camera_z.
inline cv::Mat FrontoParallelDepth(const Camera& cam, double plane_z_m, double camera_z_m = 0.0) {
  return cv::Mat(cam.height, cam.width, CV_32FC1,
                 cv::Scalar(static_cast<float>(plane_z_m - camera_z_m)));
}

/// Depth image of the plane {p : n . p = offset} (world frame) seen by camera T_w_c; NaN where
/// the ray misses it.
inline cv::Mat PlaneDepth(const Camera& cam, const Pose& T_w_c, const Eigen::Vector3d& n_w,
                          double offset) {
  cv::Mat depth(cam.height, cam.width, CV_32FC1);
  const Eigen::Vector3d n_c = T_w_c.linear().transpose() * n_w;
  const double offset_c = offset - n_w.dot(T_w_c.translation());
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d ray = cam.Unproject(u, v, 1.0);
      const double z = offset_c / n_c.dot(ray);
      depth.at<float>(v, u) =
          z > 0 ? static_cast<float>(z) : std::numeric_limits<float>::quiet_NaN();
    }
  }
  return depth;
}

/// The message of the InputError `f` throws; records a failure when it throws none.
inline std::string InputErrorMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an InputError";
  return "";
}

/// Rendered frames of the synthetic room along the orbit (clean depth), cached per process.
struct RoomFrames {
  Camera camera;
  std::vector<Pose, Eigen::aligned_allocator<Pose>> poses;
  std::vector<cv::Mat> depth;
  std::vector<cv::Mat> color;
};

inline RoomFrames RenderRoom(const Camera& camera, int frames, bool color = false) {
  const synth::Scene scene = synth::BuildRoom(1);
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, frames, 30);
  synth::RenderOptions ro;
  ro.render_color = color;
  RoomFrames out;
  out.camera = camera;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    const synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c, ro);
    out.poses.push_back(traj[i].T_w_c);
    out.depth.push_back(view.depth);
    out.color.push_back(view.color);
  }
  return out;
}

/// 25 frames of the room at 160 x 120 (f = 120 px), rendered once per process.
inline const RoomFrames& SmallRoom() {
  static const RoomFrames frames = RenderRoom(Camera{120, 120, 79.5, 59.5, 160, 120}, 25, true);
  return frames;
}

}  // namespace dg::mapping::test
