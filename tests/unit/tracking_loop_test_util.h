#pragma once
// Synthetic stereo keyframes for the place-recognition and loop-detector tests: a street
// (io/synth) built along a ground-truth path, views rendered at chosen poses only (half KITTI
// resolution, image noise 2), then the tracker's own features and stereo matching, so that a
// test renders tens of keyframes instead of a whole sequence.

#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/trajectory.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "tests/support/test_support.h"
#include "tracking/features.h"
#include "tracking/keyframe_features.h"
#include "tracking/pose_estimation.h"
#include "tracking/stereo_matcher.h"

namespace dg::tracking::looptest {

/// Half KITTI 00-02 resolution, as in tracking_tracker_test.cc.
inline Camera HalfKittiCamera() { return {359.428, 359.428, 309.5, 93.5, 620, 188}; }
constexpr double kStreetBaselineM = 0.537;

class SyntheticStreet {
 public:
  /// The street built along `path` (the scene generator's own BuildStreet over its ground path).
  SyntheticStreet(const Trajectory& path, std::uint32_t seed, Camera camera = HalfKittiCamera())
      : scene_(synth::BuildStreet(synth::GroundPath(path), seed)), extractor_(FeatureOptions()) {
    rig_.left = camera;
    rig_.right = camera;
    rig_.baseline_m = kStreetBaselineM;
  }

  /// Features of the stereo pair at T_w_c (left camera), as the tracker computes them; without
  /// `stereo` only the left view is rendered (no 3-D points).
  KeyframeFeatures Keyframe(const Pose& T_w_c, std::uint64_t noise_seed, bool stereo = true) const {
    synth::RenderOptions ro;
    ro.max_depth_m = 120.0;
    Pose T_left_right = Pose::Identity();
    T_left_right.translation().x() = rig_.baseline_m;
    ro.render_color = true;
    cv::Mat left = synth::ToGray(synth::Render(scene_, rig_.left, T_w_c, ro).color);
    std::mt19937_64 rng(noise_seed);
    synth::AddImageNoise(2.0, &rng, &left);
    const Features fl = extractor_.Extract(left);
    KeyframeFeatures kf;
    kf.keypoints = fl.keypoints;
    kf.descriptors = fl.descriptors;
    kf.points_c.assign(fl.size(), Eigen::Vector3d::Constant(NAN));
    kf.landmarks.assign(fl.size(), LandmarkId());
    if (stereo) {
      cv::Mat right =
          synth::ToGray(synth::Render(scene_, rig_.left, T_w_c * T_left_right, ro).color);
      synth::AddImageNoise(2.0, &rng, &right);
      const Features fr = extractor_.Extract(right);
      kf.points_c = MatchStereo(fl, fr, left, right, rig_, StereoMatchOptions()).p_c;
    }
    return kf;
  }

  PinholeParams Pinhole() const {
    return {rig_.left.fx, rig_.left.fy, rig_.left.cx, rig_.left.cy, rig_.baseline_m};
  }

 private:
  synth::Scene scene_;
  StereoRig rig_;
  FeatureExtractor extractor_;
};

/// Translation (m) and rotation (deg) of a relative pose error.
inline double TranslationErrorM(const Pose& estimate, const Pose& truth) {
  return (estimate.translation() - truth.translation()).norm();
}
inline double RotationErrorDeg(const Pose& estimate, const Pose& truth) {
  return RotationAngleRad(truth.inverse() * estimate) * 180.0 / M_PI;
}

/// The committed default vocabulary (configs/vocabulary/orb_street.bin), found from this file.
inline std::string DefaultVocabularyPath() {
  return test::SourcePath("configs/vocabulary/orb_street.bin");
}

}  // namespace dg::tracking::looptest
