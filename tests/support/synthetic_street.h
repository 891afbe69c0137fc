#pragma once
// The short synthetic stereo street of the tracking and pipeline tests: the "walk" path at half
// KITTI resolution (620x188) with 2 grey levels of image noise, KITTI layout. The street ends
// with the path, so render ~15 frames more than you track (the last views look into the void).
// Header-only: the tests that use it link dg::io already.

#include <string>

#include "io/synth/generator.h"

namespace dg::test {

inline void WriteSyntheticStreet(const std::string& dir, int frames, bool write_mesh) {
  synth::SynthOptions so;
  so.scene = synth::SceneKind::kStreet;
  so.trajectory = "walk";
  so.frames = frames;
  so.camera = {359.428, 359.428, 309.5, 93.5, 620, 188};
  so.format = synth::OutputFormat::kKitti;
  so.image_noise_sigma = 2.0;
  so.write_mesh = write_mesh;
  so.out_dir = dir;
  synth::GenerateSequence(so);
}

}  // namespace dg::test
