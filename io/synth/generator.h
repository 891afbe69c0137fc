#pragma once
// `dualgrid synth`: renders a synthetic sequence with ground truth and writes it in the TUM and /
// or KITTI layouts that the dataset readers load back unchanged (issue 3, docs/synthetic.md).

#include <cstdint>
#include <string>

#include "core/camera.h"
#include "io/synth/noise.h"
#include "io/synth/trajectories.h"

namespace dg::synth {

enum class OutputFormat { kTum, kKitti, kBoth };

struct SynthOptions {
  SceneKind scene = SceneKind::kRoom;
  int frames = 300;  ///< number of frames (> 0)
  /// orbit | walk | loop | fast, or the path of a KITTI / TUM trajectory file.
  std::string trajectory = "orbit";
  DepthNoiseOptions depth_noise;    ///< applied to RGB-D depth (TUM layout)
  OutlierOptions outliers;          ///< applied to RGB-D depth (TUM layout)
  double image_noise_sigma = -1.0;  ///< grey levels; < 0: 2.0 when any noise is on, else 0
  double pose_noise_sigma_m = 0.0;  ///< white noise on supplied poses, metres (and rad/m)
  double pose_drift_sigma_m = 0.0;  ///< random-walk step on supplied poses, metres per frame
  OutputFormat format = OutputFormat::kTum;
  std::uint64_t seed = 1;
  std::string out_dir;  ///< created if missing
  /// Camera; zero fx means the scene default (room: 525 px, 640x480; street: KITTI 00-02,
  /// 718.856 px, 1241x376).
  Camera camera;
  double baseline_m = 0.0;  ///< stereo baseline; 0 = default (room 0.12, street 0.537)
  double rate_hz = 0.0;     ///< frame rate; 0 = default (room 30, street 10)
  bool write_mesh = true;   ///< write gt_mesh.ply

  /// Throws InputError(key) for an out-of-range value.
  void Check() const;
};

struct SynthSummary {
  int frames = 0;
  double trajectory_length_m = 0.0;
  std::size_t primitives = 0;
  std::size_t mesh_triangles = 0;
  double render_ms_per_frame = 0.0;  ///< mean wall time of one view, all threads
  std::string out_dir;
};

/// Generates the sequence. Deterministic for a given seed: the same options give byte-identical
/// files. Throws InputError for bad options, an unreadable trajectory file, or an output folder
/// that cannot be written.
SynthSummary GenerateSequence(const SynthOptions& options);

SceneKind ParseSceneKind(const std::string& name);
/// The scene's default camera (room: 525 px, 640x480; street: KITTI 00-02, 718.856 px,
/// 1241x376).
Camera DefaultCamera(SceneKind scene);
/// `camera` with the image scaled by `scale` (0.5 = half resolution, same field of view).
Camera ScaledCamera(const Camera& camera, double scale);
DepthNoise ParseDepthNoise(const std::string& name);
OutputFormat ParseOutputFormat(const std::string& name);

}  // namespace dg::synth
