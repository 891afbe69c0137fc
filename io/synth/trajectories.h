#pragma once
// Camera paths through the synthetic scenes (issue 3). Poses are T_w_c in the z-up synthetic
// world, OpenCV camera frame (x right, y down, z forward).

#include <string>
#include <vector>

#include "core/trajectory.h"

namespace dg::synth {

enum class SceneKind { kRoom, kStreet, kHighway };
enum class TrajectoryKind { kOrbit, kWalk, kLoop, kFast };

/// Camera at `eye` looking at `target` with world up +z (no roll).
Pose LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target);

/// A built-in path of `frames` poses at `rate_hz`.
/// Room: orbit = one revolution at 1.5 m radius looking at the centre; walk = an open smooth
/// path looking ahead; loop = a closed figure-eight that returns to its start; fast = the orbit at
/// four times the angular speed with rotational shake.
/// Street: walk = a gently curving road at 1 m per frame (10 m/s at 10 Hz); loop = a rounded
/// 400 m x 180 m block (1.1 km) driven at the speed (0.3-3 m per frame) that closes the loop at
/// 90 % of the frames, so the rest revisits the start; fast = walk at 2.5 m per frame; orbit = a
/// circular road of 60 m radius. Street cameras sit 1.65 m above the ground.
Trajectory MakeTrajectory(SceneKind scene, TrajectoryKind kind, int frames, double rate_hz);

/// Maps a KITTI trajectory (first camera = world, y down, z forward) into the synthetic street
/// world: x = KITTI z, y = -KITTI x, orientations kept; the height is set to 1.65 m, since KITTI's
/// ground truth disagrees with itself in height by up to ~2 m between passes over one road.
Trajectory KittiToStreetWorld(const Trajectory& kitti);

/// Camera height above the road of the street scenes, metres.
constexpr double kStreetCameraHeightM = 1.65;

/// The road surface under each camera (position minus the camera height), for BuildStreet.
std::vector<Eigen::Vector3d> GroundPath(const Trajectory& trajectory);

}  // namespace dg::synth
