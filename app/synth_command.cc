#include <cstdio>

#include "app/commands.h"
#include "core/error.h"
#include "io/synth/generator.h"

namespace dg::cli {

void AddSynthCommand(CLI::App* app, SynthArgs* args) {
  CLI::App* sub = app->add_subcommand(
      "synth", "Render a synthetic sequence with ground truth (room | street); docs/synthetic.md");
  sub->add_option("--scene", args->scene,
                  "Scene: room (ICL-NUIM-like) | street (KITTI-like) | highway (KITTI-01-like, far "
                  "structures)")
      ->capture_default_str();
  sub->add_option("--frames", args->frames, "Number of frames")->capture_default_str();
  sub->add_option("--trajectory", args->trajectory,
                  "orbit | walk | loop | fast, or a KITTI / TUM trajectory file")
      ->capture_default_str();
  sub->add_option("--noise", args->noise, "Depth noise: none | gaussian | kinect | stereo")
      ->capture_default_str();
  sub->add_option("--gaussian-sigma", args->gaussian_sigma_m, "Sigma of gaussian depth noise, m")
      ->capture_default_str();
  sub->add_flag("--kinect-legacy-offset", args->kinect_legacy_offset,
                "Add the published ICL-NUIM code's 0.5 in the disparity rounding (biased)");
  sub->add_option("--stereo-sigma", args->stereo_sigma_px, "Disparity noise of --noise stereo, px")
      ->capture_default_str();
  sub->add_option("--stereo-baseline", args->stereo_baseline_m,
                  "Baseline of the simulated rig of --noise stereo, m")
      ->capture_default_str();
  sub->add_option("--outliers", args->outliers,
                  "Share of depth pixels made outliers (sparse + clusters), plus flying pixels")
      ->capture_default_str();
  sub->add_option("--image-noise", args->image_noise,
                  "Image intensity noise sigma, grey levels (-1: 2 when any noise is on)")
      ->capture_default_str();
  sub->add_option("--pose-noise", args->pose_noise,
                  "White noise on the supplied poses, m (and rad per m)")
      ->capture_default_str();
  sub->add_option("--pose-drift", args->pose_drift,
                  "Random-walk drift of the supplied poses, m per frame (and rad per m)")
      ->capture_default_str();
  sub->add_option("--format", args->format, "Output layout: tum | kitti | both")
      ->capture_default_str();
  sub->add_option("--seed", args->seed, "Random seed (textures, noise)")->capture_default_str();
  sub->add_option("--out", args->out, "Output folder")->required();
  sub->add_flag("--no-mesh", args->no_mesh, "Do not write gt_mesh.ply");
  sub->add_option("--resolution-scale", args->resolution_scale,
                  "Scale of the scene's default image size (0.5 = half, same field of view)")
      ->capture_default_str();
  args->command = sub;
}

int RunSynth(const SynthArgs& args) {
  synth::SynthOptions o;
  o.scene = synth::ParseSceneKind(args.scene);
  o.frames = args.frames;
  o.trajectory = args.trajectory;
  o.depth_noise.model = synth::ParseDepthNoise(args.noise);
  o.depth_noise.gaussian_sigma_m = args.gaussian_sigma_m;
  o.depth_noise.kinect_legacy_half_offset = args.kinect_legacy_offset;
  o.depth_noise.stereo_sigma_px = args.stereo_sigma_px;
  o.depth_noise.stereo_baseline_m = args.stereo_baseline_m;
  o.outliers.rate = args.outliers;
  o.image_noise_sigma = args.image_noise;
  o.pose_noise_sigma_m = args.pose_noise;
  o.pose_drift_sigma_m = args.pose_drift;
  o.format = synth::ParseOutputFormat(args.format);
  o.seed = args.seed;
  o.out_dir = args.out;
  o.write_mesh = !args.no_mesh;
  if (!(args.resolution_scale > 0.0 && args.resolution_scale <= 4.0)) {
    throw InputError(ErrorContext{"--resolution-scale", 0, ""}, "must be in (0, 4]");
  }
  if (args.resolution_scale != 1.0) {
    o.camera = synth::ScaledCamera(synth::DefaultCamera(o.scene), args.resolution_scale);
  }
  const synth::SynthSummary s = synth::GenerateSequence(o);
  std::printf("synth: %d frames, %.1f m path, %zu primitives, %zu GT triangles, %.1f ms per view\n",
              s.frames, s.trajectory_length_m, s.primitives, s.mesh_triangles,
              s.render_ms_per_frame);
  std::printf("synth: written to %s (synth.json lists every parameter)\n", s.out_dir.c_str());
  return kExitOk;
}

}  // namespace dg::cli
