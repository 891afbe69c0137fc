#pragma once
// The disparity offset of a stereo rig measured against known camera poses (docs/tracking.md
// "Far-field stereo"). A rectified pair whose right image is shifted along the rows (a small yaw
// between the cameras, a principal point off by a fraction of a pixel) measures every disparity
// too small or too large by the same number of pixels. Depth z = fB / d then errs by z^2 / (fB)
// times that offset: negligibly near the rig, in proportion to z far from it, so the far points
// of a highway make every step too long or too short. The tracker cannot see it on its
// own: on a nearly straight forward motion an offset of the inverse depth changes the left
// bearings of a sequence about as little as a change of scale does, so the visual odometry
// absorbs it into the length of its steps. Known poses (ground truth, or a calibration run) fix
// the scale: each landmark track is triangulated from its left bearings alone, its disparity
// predicted in every frame and compared with the measured one.
//
// Synchronous, no state: a function of the tracks and the poses.

#include <cstdint>
#include <unordered_map>
#include <vector>

#include "core/pose.h"
#include "optimization/reprojection_cost.h"

namespace dg::tracking {

/// One stereo observation of a landmark: the left pixel and the right column (NaN = none).
struct TrackObservation {
  std::int64_t frame = 0;  ///< index into the poses
  double u = 0.0, v = 0.0;
  double u_right = NAN;
};

struct DisparityOffsetOptions {
  /// Tracks seen in fewer frames are not triangulated.
  int min_track_frames = 4;
  /// Tracks whose triangulated depth (1 px bearing noise) is more uncertain than this share of
  /// the depth in a frame give no sample for that frame: their prediction would be noise.
  double max_depth_sigma_ratio = 0.05;
  /// Tracks whose left bearings fit the triangulated point worse than this (RMS, pixels) are
  /// mismatches or moving objects.
  double max_reprojection_rms_px = 1.0;
  /// Huber scale of the robust fits, pixels of disparity.
  double huber_px = 0.5;
  /// Fewer samples than this: no estimate.
  int min_samples = 50;

  void Check() const;
};

struct DisparityOffsetEstimate {
  bool ok = false;
  /// Measured minus predicted disparity, pixels: a robust (Huber) mean with the poses' scale
  /// trusted. Add it to the stereo.disparity_offset_px the tracks were measured with.
  double offset_px = 0.0;
  /// The same from the line measured = slope x predicted + intercept (a pose scale error goes
  /// into the slope); a slope far from 1 means the poses and the baseline disagree on scale.
  double line_offset_px = 0.0;
  double line_slope = 1.0;
  std::size_t tracks = 0;   ///< tracks triangulated and used
  std::size_t samples = 0;  ///< (measured, predicted) disparity pairs
  /// 10th / 50th / 90th percentile of the predicted disparity of the samples, pixels.
  double disparity_p10_px = 0.0, disparity_p50_px = 0.0, disparity_p90_px = 0.0;
};

/// `tracks`: observations of each landmark (any key); `T_w_c[f]`: the known pose of frame f
/// (camera to world). Observations of frames outside `T_w_c` are ignored.
DisparityOffsetEstimate EstimateDisparityOffset(
    const std::unordered_map<std::int64_t, std::vector<TrackObservation>>& tracks,
    const std::vector<Pose>& T_w_c, const optimization::PinholeParams& camera,
    const DisparityOffsetOptions& options);

}  // namespace dg::tracking
