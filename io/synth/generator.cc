#include "io/synth/generator.h"

#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "core/error.h"
#include "io/atomic_file.h"
#include "io/json_io.h"
#include "io/ply.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/trajectory_io.h"

namespace dg::synth {

namespace fs = std::filesystem;

SceneKind ParseSceneKind(const std::string& name) {
  if (name == "room") return SceneKind::kRoom;
  if (name == "street") return SceneKind::kStreet;
  if (name == "highway") return SceneKind::kHighway;
  throw InputError(ErrorContext{"", 0, "scene"},
                   "unknown scene '" + name + "' (room | street | highway)");
}

DepthNoise ParseDepthNoise(const std::string& name) {
  if (name == "none") return DepthNoise::kNone;
  if (name == "gaussian") return DepthNoise::kGaussian;
  if (name == "kinect") return DepthNoise::kKinect;
  if (name == "stereo") return DepthNoise::kStereo;
  throw InputError(ErrorContext{"", 0, "noise"},
                   "unknown noise '" + name + "' (none | gaussian | kinect | stereo)");
}

OutputFormat ParseOutputFormat(const std::string& name) {
  if (name == "tum") return OutputFormat::kTum;
  if (name == "kitti") return OutputFormat::kKitti;
  if (name == "both") return OutputFormat::kBoth;
  throw InputError(ErrorContext{"", 0, "format"},
                   "unknown format '" + name + "' (tum | kitti | both)");
}

void SynthOptions::Check() const {
  auto fail = [](const char* key, const std::string& why) {
    throw InputError(ErrorContext{"", 0, key}, why);
  };
  if (frames <= 0) fail("frames", "must be positive");
  if (out_dir.empty()) fail("out", "an output folder is required");
  if (outliers.rate < 0.0 || outliers.rate > 0.5) fail("outliers", "rate must be in [0, 0.5]");
  if (pose_noise_sigma_m < 0.0) fail("pose-noise", "must be >= 0");
  if (pose_drift_sigma_m < 0.0) fail("pose-drift", "must be >= 0");
  if (depth_noise.gaussian_sigma_m < 0.0) fail("gaussian-sigma", "must be >= 0");
  if (camera.fx != 0.0) camera.Check("camera");
}

namespace {

const char* SceneName(SceneKind s) {
  switch (s) {
    case SceneKind::kRoom:
      return "room";
    case SceneKind::kHighway:
      return "highway";
    case SceneKind::kStreet:
    default:
      return "street";
  }
}
const char* NoiseName(DepthNoise n) {
  switch (n) {
    case DepthNoise::kNone:
      return "none";
    case DepthNoise::kGaussian:
      return "gaussian";
    case DepthNoise::kKinect:
      return "kinect";
    case DepthNoise::kStereo:
      return "stereo";
  }
  return "?";
}

std::optional<TrajectoryKind> BuiltinTrajectory(const std::string& name) {
  if (name == "orbit") return TrajectoryKind::kOrbit;
  if (name == "walk") return TrajectoryKind::kWalk;
  if (name == "loop") return TrajectoryKind::kLoop;
  if (name == "fast") return TrajectoryKind::kFast;
  return std::nullopt;
}

// Independent, reproducible random stream per (seed, purpose, frame).
std::mt19937_64 Stream(std::uint64_t seed, std::uint64_t purpose, std::uint64_t frame) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(purpose), static_cast<std::uint32_t>(frame)};
  return std::mt19937_64(seq);
}

Pose SmallMotion(const Eigen::Vector3d& t, const Eigen::Vector3d& rotvec) {
  Pose T = Pose::Identity();
  if (rotvec.norm() > 0)
    T.linear() = Eigen::AngleAxisd(rotvec.norm(), rotvec.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

// Supplied poses = true poses * drift (random walk) * white noise. Rotation sigmas are the
// translation sigmas read as radians per metre (docs/synthetic.md).
Trajectory PerturbPoses(const Trajectory& truth, double noise_sigma, double drift_sigma,
                        std::uint64_t seed) {
  if (noise_sigma <= 0.0 && drift_sigma <= 0.0) return truth;
  std::mt19937_64 rng = Stream(seed, 7, 0);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto gauss3 = [&](double s) { return Eigen::Vector3d(s * n01(rng), s * n01(rng), s * n01(rng)); };
  Trajectory out;
  Pose drift = Pose::Identity();
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (i > 0 && drift_sigma > 0.0)
      drift = drift * SmallMotion(gauss3(drift_sigma), gauss3(drift_sigma));
    const Pose noise = SmallMotion(gauss3(noise_sigma), gauss3(noise_sigma));
    out.Add(truth[i].t_ns, truth[i].T_w_c * drift * noise);
  }
  return out;
}

void WritePng(const std::string& path, const cv::Mat& image) {
  if (!cv::imwrite(path, image, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
    throw InputError(path, "cannot write image");
  }
}

cv::Mat DepthToTumPng(const cv::Mat& depth) {
  cv::Mat out(depth.rows, depth.cols, CV_16UC1);
  for (int v = 0; v < depth.rows; ++v) {
    const float* in = depth.ptr<float>(v);
    std::uint16_t* o = out.ptr<std::uint16_t>(v);
    for (int u = 0; u < depth.cols; ++u) {
      const float z = in[u];
      o[u] = (std::isfinite(z) && z > 0.0f && z * 5000.0f < 65535.0f)
                 ? static_cast<std::uint16_t>(std::lround(z * 5000.0f))
                 : 0;
    }
  }
  return out;
}

std::string FrameName(int i) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06d.png", i);
  return buf;
}

std::string KittiProjectionLine(const char* label, const Camera& c, double tx) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "%s: %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e %.12e\n",
                label, c.fx, 0.0, c.cx, tx, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0);
  return buf;
}

}  // namespace

Camera DefaultCamera(SceneKind scene) {
  return scene == SceneKind::kRoom ? Camera{525.0, 525.0, 319.5, 239.5, 640, 480}
                                   : Camera{718.856, 718.856, 607.1928, 185.2157, 1241, 376};
}

Camera ScaledCamera(const Camera& c, double scale) {
  // Pixel centres: u' + 0.5 = scale (u + 0.5).
  return Camera{c.fx * scale,
                c.fy * scale,
                (c.cx + 0.5) * scale - 0.5,
                (c.cy + 0.5) * scale - 0.5,
                static_cast<int>(std::lround(c.width * scale)),
                static_cast<int>(std::lround(c.height * scale))};
}

SynthSummary GenerateSequence(const SynthOptions& input) {
  input.Check();
  SynthOptions o = input;
  const bool room = o.scene == SceneKind::kRoom;
  if (o.camera.fx == 0.0) o.camera = DefaultCamera(o.scene);
  if (o.baseline_m <= 0.0) o.baseline_m = room ? 0.12 : 0.537;
  if (o.rate_hz <= 0.0) o.rate_hz = room ? 30.0 : 10.0;
  const bool any_noise = o.depth_noise.model != DepthNoise::kNone || o.outliers.rate > 0.0;
  if (o.image_noise_sigma < 0.0) o.image_noise_sigma = any_noise ? 2.0 : 0.0;

  // Trajectory: built in, or from a file (KITTI files are mapped into the street's z-up world).
  Trajectory truth;
  std::string trajectory_source = o.trajectory;
  if (const auto kind = BuiltinTrajectory(o.trajectory)) {
    truth = MakeTrajectory(o.scene, *kind, o.frames, o.rate_hz);
  } else {
    if (!fs::exists(o.trajectory)) {
      throw InputError(ErrorContext{o.trajectory, 0, "trajectory"},
                       "not a built-in trajectory (orbit | walk | loop | fast) and no such file");
    }
    TrajectoryFileInfo info;
    const Trajectory file = ReadTrajectory(o.trajectory, {}, &info);
    const bool kitti =
        info.format == TrajectoryFormat::kKitti || info.format == TrajectoryFormat::kKittiStamped;
    const Trajectory world = kitti && !room ? KittiToStreetWorld(file) : file;
    const std::size_t n = std::min<std::size_t>(world.size(), static_cast<std::size_t>(o.frames));
    for (std::size_t i = 0; i < n; ++i) {
      // Re-time to the frame rate: the files' own clocks need not start at 0.
      truth.Add(static_cast<TimeNs>(std::llround(i * 1e9 / o.rate_hz)), world[i].T_w_c);
    }
  }
  const int frames = static_cast<int>(truth.size());
  const Trajectory supplied =
      PerturbPoses(truth, o.pose_noise_sigma_m, o.pose_drift_sigma_m, o.seed);
  const bool perturbed = o.pose_noise_sigma_m > 0.0 || o.pose_drift_sigma_m > 0.0;

  const bool highway = o.scene == SceneKind::kHighway;
  const auto seed = static_cast<std::uint32_t>(o.seed);
  const Scene scene = room      ? BuildRoom(seed)
                      : highway ? BuildHighway(GroundPath(truth), seed)
                                : BuildStreet(GroundPath(truth), seed);

  const bool tum = o.format != OutputFormat::kKitti;
  const bool kitti = o.format != OutputFormat::kTum;
  const std::string top = o.out_dir;
  const std::string tum_dir = o.format == OutputFormat::kBoth ? top + "/tum" : top;
  const std::string kitti_dir = o.format == OutputFormat::kBoth ? top + "/kitti" : top;
  EnsureDirectory(top);
  if (tum) {
    for (const char* sub : {"rgb", "depth", "outliers"}) EnsureDirectory(tum_dir + "/" + sub);
  }
  if (kitti) {
    for (const char* sub : {"image_0", "image_1"}) EnsureDirectory(kitti_dir + "/" + sub);
  }

  RenderOptions render_options;
  render_options.max_depth_m = room ? 20.0 : highway ? 250.0 : 120.0;
  std::atomic<long long> render_ns{0};
  std::atomic<int> views{0};
  Pose T_left_right = Pose::Identity();
  T_left_right.translation().x() = o.baseline_m;

  // Frames are independent given their random streams, so they render in parallel and the
  // output stays deterministic.
  tbb::parallel_for(0, frames, [&](int i) {
    const Pose& T_w_c = truth[static_cast<std::size_t>(i)].T_w_c;
    const auto start = std::chrono::steady_clock::now();
    RenderedView left = Render(scene, o.camera, T_w_c, render_options);
    render_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(
                     std::chrono::steady_clock::now() - start)
                     .count();
    ++views;
    const std::string name = FrameName(i);
    if (tum) {
      std::mt19937_64 rng = Stream(o.seed, 1, static_cast<std::uint64_t>(i));
      cv::Mat depth = left.depth.clone();
      ApplyDepthNoise(o.depth_noise, o.camera, left.cos_incidence, &rng, &depth);
      const cv::Mat labels = InjectOutliers(o.outliers, &rng, &depth);
      cv::Mat color = left.color.clone();
      AddImageNoise(o.image_noise_sigma, &rng, &color);
      WritePng(tum_dir + "/rgb/" + name, color);
      WritePng(tum_dir + "/depth/" + name, DepthToTumPng(depth));
      WritePng(tum_dir + "/outliers/" + name, labels);
    }
    if (kitti) {
      const auto start_right = std::chrono::steady_clock::now();
      RenderedView right = Render(scene, o.camera, T_w_c * T_left_right, render_options);
      render_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::steady_clock::now() - start_right)
                       .count();
      ++views;
      std::mt19937_64 rng = Stream(o.seed, 2, static_cast<std::uint64_t>(i));
      cv::Mat gray_left = ToGray(left.color);
      cv::Mat gray_right = ToGray(right.color);
      AddImageNoise(o.image_noise_sigma, &rng, &gray_left);
      AddImageNoise(o.image_noise_sigma, &rng, &gray_right);
      WritePng(kitti_dir + "/image_0/" + name, gray_left);
      WritePng(kitti_dir + "/image_1/" + name, gray_right);
    }
  });

  if (tum) {
    WriteFileAtomically(tum_dir + "/rgb.txt", [&](std::ostream& out) {
      out << "# synthetic colour images (dualgrid synth)\n# timestamp filename\n";
      for (int i = 0; i < frames; ++i) {
        out << FormatNsAsSeconds(truth[i].t_ns) << " rgb/" << FrameName(i) << "\n";
      }
    });
    WriteFileAtomically(tum_dir + "/depth.txt", [&](std::ostream& out) {
      out << "# synthetic depth images, 16-bit PNG, depth = value / 5000 m\n# timestamp filename\n";
      for (int i = 0; i < frames; ++i) {
        out << FormatNsAsSeconds(truth[i].t_ns) << " depth/" << FrameName(i) << "\n";
      }
    });
    WriteTrajectory(tum_dir + "/groundtruth.txt", truth, TrajectoryFormat::kTum);
    if (perturbed)
      WriteTrajectory(tum_dir + "/supplied_poses.txt", supplied, TrajectoryFormat::kTum);
    WriteFileAtomically(tum_dir + "/camera.txt", [&](std::ostream& out) {
      char buf[256];
      const Camera& c = o.camera;
      std::snprintf(buf, sizeof(buf), "%.9g %.9g %.9g %.9g %d %d\n", c.fx, c.fy, c.cx, c.cy,
                    c.width, c.height);
      out << buf;
    });
  }
  if (kitti) {
    WriteFileAtomically(kitti_dir + "/calib.txt", [&](std::ostream& out) {
      const double tx = -o.camera.fx * o.baseline_m;
      out << KittiProjectionLine("P0", o.camera, 0.0) << KittiProjectionLine("P1", o.camera, tx)
          << KittiProjectionLine("P2", o.camera, 0.0) << KittiProjectionLine("P3", o.camera, tx);
    });
    WriteTimesFile(kitti_dir + "/times.txt", truth);
    WriteTrajectory(kitti_dir + "/poses.txt", truth, TrajectoryFormat::kKitti);
    if (perturbed) {
      WriteTrajectory(kitti_dir + "/supplied_poses.txt", supplied, TrajectoryFormat::kKitti);
    }
  }

  SynthSummary summary;
  summary.frames = frames;
  summary.trajectory_length_m = truth.LengthM();
  summary.primitives = scene.primitives().size();
  summary.out_dir = top;
  summary.render_ms_per_frame = views > 0 ? render_ns.load() * 1e-6 / views.load() : 0.0;
  if (o.write_mesh) {
    // The highway's land reaches 180 m from the road: a coarser mesh keeps the file small.
    const Mesh mesh = scene.GroundTruthMesh(room ? 0.05 : highway ? 2.0 : 1.0);
    summary.mesh_triangles = mesh.faces.size();
    WritePly(top + "/gt_mesh.ply", mesh);
  }

  const Camera& c = o.camera;
  nlohmann::json j;
  j["generator"] = "dualgrid synth";
  j["scene"] = SceneName(o.scene);
  j["frames"] = frames;
  j["frames_requested"] = o.frames;
  j["trajectory"] = trajectory_source;
  j["trajectory_length_m"] = summary.trajectory_length_m;
  j["format"] = o.format == OutputFormat::kTum     ? "tum"
                : o.format == OutputFormat::kKitti ? "kitti"
                                                   : "both";
  j["seed"] = o.seed;
  j["rate_hz"] = o.rate_hz;
  j["camera"] = {{"fx", c.fx}, {"fy", c.fy},       {"cx", c.cx},
                 {"cy", c.cy}, {"width", c.width}, {"height", c.height}};
  j["baseline_m"] = o.baseline_m;
  j["noise"] = {{"model", NoiseName(o.depth_noise.model)},
                {"gaussian_sigma_m", o.depth_noise.gaussian_sigma_m},
                {"kinect_legacy_half_offset", o.depth_noise.kinect_legacy_half_offset},
                {"kinect_grazing_cutoff_deg", o.depth_noise.kinect_grazing_cutoff_deg},
                {"stereo_baseline_m", o.depth_noise.stereo_baseline_m},
                {"stereo_sigma_px", o.depth_noise.stereo_sigma_px},
                {"image_noise_sigma", o.image_noise_sigma}};
  j["outliers"] = {
      {"rate", o.outliers.rate},
      {"flying_pixel_probability", o.outliers.flying_pixel_probability},
      {"discontinuity_m", o.outliers.discontinuity_m},
      {"max_depth_m", o.outliers.max_depth_m},
      {"labels",
       {{"0", "inlier"}, {"1", "flying pixel"}, {"2", "sparse outlier"}, {"3", "cluster"}}}};
  j["pose_noise_sigma_m"] = o.pose_noise_sigma_m;
  j["pose_drift_sigma_m"] = o.pose_drift_sigma_m;
  j["supplied_poses"] = perturbed ? "supplied_poses.txt" : "ground truth";
  j["primitives"] = summary.primitives;
  j["gt_mesh_triangles"] = summary.mesh_triangles;
  WriteJson(top + "/synth.json", j);
  return summary;
}

}  // namespace dg::synth
