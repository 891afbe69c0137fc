#pragma once
// The pipeline options of the Pipeline tests on the short synthetic street
// (tests/support/synthetic_street.h): stereo VO + BA with a 5-keyframe window and a refresh after
// every usable BA, the weighted integrator at 0.2 m, 30 frames. Header-only (app tests only).

#include <string>

#include "app/pipeline.h"

namespace dg::test {

inline pipeline::PipelineOptions StreetPipelineOptions(const std::string& dir) {
  pipeline::PipelineOptions o;
  o.pose_source = pipeline::PoseSource::kVo;
  o.integrator = "weighted";
  o.grid.voxel_size_m = 0.2;
  o.grid.truncation_m = 0.8;
  o.integrator_options.min_depth_m = 2.0;
  o.integrator_options.max_depth_m = 12.0;  // SGBM at 620 px: 1 px of disparity is 0.8 m at 12 m
  o.dense_stereo.downscale = 1;
  o.dense_stereo.max_disparity_px = 64;
  o.max_frames = 30;
  o.ba.local.local_window_keyframes = 5;
  o.refresh.min_shift_voxels = 1e-3;  // refresh after every usable BA
  o.keyframes.spill_dir = dir + "/spill";
  return o;
}

}  // namespace dg::test
