#include "io/synth/trajectories.h"

#include <algorithm>
#include <cmath>

namespace dg::synth {

Pose LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();  // looking straight up or down
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Pose T = Pose::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

namespace {

constexpr double kLoopLengthM = 400.0;
constexpr double kLoopWidthM = 180.0;

double LoopPerimeterM() {
  return 2 * (kLoopLengthM - 50.0) + 2 * (kLoopWidthM - 50.0) + 4 * 0.5 * M_PI * 25.0;
}

// Rotation about the camera's own axes by small angles (roll about z, pitch about x).
Pose Shake(const Pose& T, double pitch, double yaw, double roll) {
  Pose out = T;
  out.linear() = T.linear() * (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
  return out;
}

Trajectory RoomTrajectory(TrajectoryKind kind, int frames, double rate_hz) {
  Trajectory traj;
  for (int i = 0; i < frames; ++i) {
    const double s = frames > 1 ? static_cast<double>(i) / (frames - 1) : 0.0;
    const auto t_ns = static_cast<TimeNs>(std::llround(i * 1e9 / rate_hz));
    Pose T;
    switch (kind) {
      case TrajectoryKind::kOrbit:
      case TrajectoryKind::kFast: {
        const double turns = kind == TrajectoryKind::kFast ? 4.0 : 1.0;
        const double a = 2.0 * M_PI * turns * s;
        const Eigen::Vector3d eye(1.5 * std::cos(a), 1.2 * std::sin(a),
                                  1.3 + 0.2 * std::sin(3 * a));
        const Eigen::Vector3d target(0.3 * std::cos(2 * a), 0.3 * std::sin(2 * a), 0.7);
        T = LookAt(eye, target);
        if (kind == TrajectoryKind::kFast) {
          T = Shake(T, 0.08 * std::sin(17.0 * a), 0.08 * std::sin(13.0 * a),
                    0.05 * std::sin(11.0 * a));
        }
        break;
      }
      case TrajectoryKind::kWalk:
      case TrajectoryKind::kLoop: {
        // Loop: a closed figure-eight (Lissajous 1:2); walk: an open 60 % of a wider curve.
        const double a = kind == TrajectoryKind::kLoop ? 2.0 * M_PI * s : 1.2 * M_PI * s + 0.3;
        auto eye_at = [&](double b) {
          return Eigen::Vector3d(1.6 * std::sin(b), 1.1 * std::sin(2.0 * b),
                                 1.4 + 0.1 * std::cos(b));
        };
        const Eigen::Vector3d eye = eye_at(a);
        Eigen::Vector3d ahead = eye_at(a + 0.15) - eye;
        ahead.z() = 0.0;
        // Look ahead and a little down, towards the middle of the room.
        const Eigen::Vector3d target =
            eye + 2.0 * ahead.normalized() - 0.25 * eye + Eigen::Vector3d(0, 0, -0.6);
        T = LookAt(eye, target);
        break;
      }
    }
    traj.Add(t_ns, T);
  }
  return traj;
}

// Ground position and heading of the street paths at arc length `d` metres.
Eigen::Vector3d StreetPoint(TrajectoryKind kind, double d) {
  switch (kind) {
    case TrajectoryKind::kOrbit: {
      const double r = 60.0;
      const double a = d / r;
      return {r * std::sin(a), r - r * std::cos(a), 0.0};
    }
    case TrajectoryKind::kLoop: {
      // Rounded rectangle 400 m x 180 m with 25 m corner radius, counter-clockwise from (0, 0).
      const double lx = kLoopLengthM - 50.0, ly = kLoopWidthM - 50.0, r = 25.0;
      const double arc = 0.5 * M_PI * r;
      const double perimeter = 2 * lx + 2 * ly + 4 * arc;
      double s = std::fmod(d, perimeter);
      const double seg[8] = {lx, arc, ly, arc, lx, arc, ly, arc};
      Eigen::Vector2d p(0, 0);
      double heading = 0.0;
      for (int k = 0; k < 8; ++k) {
        const double len = std::min(s, seg[k]);
        if (k % 2 == 0) {
          p += len * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        } else {
          const double a0 = heading - M_PI / 2;
          const Eigen::Vector2d c = p - r * Eigen::Vector2d(std::cos(a0), std::sin(a0));
          const double a1 = a0 + len / r;
          p = c + r * Eigen::Vector2d(std::cos(a1), std::sin(a1));
          heading += len / r;
        }
        s -= len;
        if (s <= 0) break;
      }
      return {p.x(), p.y(), 0.0};
    }
    case TrajectoryKind::kWalk:
    case TrajectoryKind::kFast:
    default:
      // Gentle S-curves: lateral offset 20 m over a 600 m period.
      return {d, 20.0 * std::sin(2.0 * M_PI * d / 600.0), 0.0};
  }
}

Trajectory StreetTrajectory(TrajectoryKind kind, int frames, double rate_hz) {
  double step = kind == TrajectoryKind::kFast ? 2.5 : 1.0;
  if (kind == TrajectoryKind::kLoop && frames > 1) {
    // Close the loop at 90 % of the frames, so the last 10 % revisit the start.
    step = std::clamp(LoopPerimeterM() / (0.9 * (frames - 1)), 0.3, 3.0);
  }
  Trajectory traj;
  for (int i = 0; i < frames; ++i) {
    const double d = step * i;
    // The path functions are parameterised close to arc length; sample ahead for the heading.
    const Eigen::Vector3d p = StreetPoint(kind, d);
    const Eigen::Vector3d q = StreetPoint(kind, d + 1.0);
    const Eigen::Vector3d eye = p + Eigen::Vector3d(0, 0, kStreetCameraHeightM);
    const Eigen::Vector3d target = q + Eigen::Vector3d(0, 0, kStreetCameraHeightM - 0.05);
    traj.Add(static_cast<TimeNs>(std::llround(i * 1e9 / rate_hz)), LookAt(eye, target));
  }
  return traj;
}

}  // namespace

Trajectory MakeTrajectory(SceneKind scene, TrajectoryKind kind, int frames, double rate_hz) {
  return scene == SceneKind::kRoom ? RoomTrajectory(kind, frames, rate_hz)
                                   : StreetTrajectory(kind, frames, rate_hz);
}

Trajectory KittiToStreetWorld(const Trajectory& kitti) {
  Pose T_street_kitti = Pose::Identity();
  T_street_kitti.linear() << 0, 0, 1,  //
      -1, 0, 0,                        //
      0, -1, 0;
  T_street_kitti.translation() = Eigen::Vector3d(0, 0, kStreetCameraHeightM);
  Trajectory out;
  for (const StampedPose& p : kitti.poses()) {
    Pose T = T_street_kitti * p.T_w_c;
    // KITTI's ground truth is inconsistent in height between passes over the same road (by 1.85 m
    // at frames 561 / 1400 of sequence 00), which no single ground can carry: drive on the level.
    T.translation().z() = kStreetCameraHeightM;
    out.Add(p.t_ns, T);
  }
  return out;
}

std::vector<Eigen::Vector3d> GroundPath(const Trajectory& trajectory) {
  std::vector<Eigen::Vector3d> path;
  path.reserve(trajectory.size());
  for (const StampedPose& p : trajectory.poses()) {
    path.push_back(p.T_w_c.translation() - Eigen::Vector3d(0, 0, kStreetCameraHeightM));
  }
  return path;
}

}  // namespace dg::synth
