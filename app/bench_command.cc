// `dualgrid bench ...`: benchmarks that print figures for docs/benchmarks.md. Timings are wall
// clock on a shared machine: quote medians and compare within one run.

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "app/commands.h"
#include "app/mapping_setup.h"
#include "bench/bench_files.h"
#include "core/error.h"
#include "core/timing.h"
#include "eval/surface_eval.h"
#include "io/atomic_file.h"
#include "io/json_io.h"
#include "io/ply.h"
#include "io/synth/generator.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/rfusion_integrator.h"
#include "mapping/sorf.h"
#include "mapping/tsdf_grid.h"

namespace dg::cli {

void AddBenchCommand(CLI::App* app, BenchArgs* args) {
  CLI::App* bench = app->add_subcommand("bench", "Benchmarks; figures go to docs/benchmarks.md");
  bench->require_subcommand(1);
  CLI::App* render = bench->add_subcommand(
      "render", "Synthetic renderer: time per view on one core (depth + colour)");
  render->add_option("--scene", args->scene, "room (640x480) | street (1241x376)")
      ->capture_default_str();
  render->add_option("--frames", args->frames, "Views to render")->capture_default_str();
  render->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->render = render;
  CLI::App* sorf = bench->add_subcommand(
      "sorf", "SORF outlier filter: time per 640x480 frame on one thread, recall, inlier loss");
  sorf->add_option("--frames", args->frames, "Frames of the synthetic room")->capture_default_str();
  sorf->add_option("--outliers", args->outlier_rate, "Sparse + cluster outlier share")
      ->capture_default_str();
  sorf->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->sorf = sorf;
  CLI::App* integrate = bench->add_subcommand(
      "integrate", "Integration time per 640x480 frame: weighted, rls, rfusion on the same frames");
  integrate->add_option("--frames", args->frames, "Frames of the synthetic room")
      ->capture_default_str();
  integrate->add_option("--voxel-size", args->voxel_size_m, "Voxel edge, m")->capture_default_str();
  integrate->add_option("--noise", args->noise_sigma_m, "Gaussian depth noise sigma, m")
      ->capture_default_str();
  integrate
      ->add_option("--integrators", args->integrators,
                   "Integrators to time, comma list; the first is the ratios' baseline")
      ->delimiter(',')
      ->capture_default_str();
  integrate->add_option("--set", args->sets,
                        "Override a mapping key of the integrators: key=value (repeatable), "
                        "e.g. rfusion.iterations=2");
  integrate->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->integrate = integrate;
  CLI::App* mapping = bench->add_subcommand(
      "mapping",
      "Integrators at 1/2 cm and 1/2 threads vs Open3D ScalableTSDFVolume (time, surface error); "
      "SORF vs PCL StatisticalOutlierRemoval; memory per voxel, peak RSS");
  mapping->add_option("--frames", args->mapping_frames, "Frames of the synthetic room orbit")
      ->capture_default_str();
  mapping
      ->add_option("--sor-frames", args->sor_frames,
                   "Labelled 640x480 clouds for SORF vs PCL SOR (<= --frames)")
      ->capture_default_str();
  mapping->add_option("--noise", args->mapping_noise, "Depth noise: none|gaussian|kinect|stereo")
      ->capture_default_str();
  mapping->add_option("--outliers", args->outlier_rate, "Outlier share of the SOR clouds")
      ->capture_default_str();
  mapping->add_option("--voxel-sizes", args->mapping_voxel_sizes_m, "Voxel edges, m")
      ->capture_default_str();
  mapping->add_option("--threads", args->mapping_threads, "Thread counts")->capture_default_str();
  mapping->add_option("--peers", args->peers_dir,
                      "Folder of dg_bench_open3d / dg_bench_pcl_sor (default: next to dualgrid)");
  mapping
      ->add_option("--out", args->mapping_out,
                   "Output folder: bench_mapping.json, the frame and cloud files, meshes")
      ->capture_default_str();
  args->mapping = mapping;
  // main() routes every entry of `stubs` to RunBench; `mapping` is one of them. `bench tracking`
  // is app/bench_tracking_command.cc.
  args->stubs.push_back(mapping);
}

namespace {

double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(v.size() - 1, p / 100.0 * v.size()));
  return v[i];
}

// CPU time of the whole process (all threads), ms: on a shared, loaded machine a fairer
// measure of work than wall time (which includes the time other jobs hold the cores).
double ProcessCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// CPU time of the calling thread, ms (SORF runs on one thread).
double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

}  // namespace

int RunSorfBench(const BenchArgs& args) {
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera camera{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj = synth::MakeTrajectory(synth::SceneKind::kRoom,
                                                synth::TrajectoryKind::kOrbit, args.frames, 30.0);
  mapping::Sorf sorf(mapping::SorfOptions{});
  std::mt19937_64 rng(3);
  synth::OutlierOptions outliers;
  outliers.rate = args.outlier_rate;
  outliers.flying_pixel_probability = 0.0;
  std::vector<double> ms, cpu_ms;
  synth::OutlierRemovalScore score;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    cv::Mat depth = synth::Render(scene, camera, traj[i].T_w_c).depth;
    const cv::Mat labels = synth::InjectOutliers(outliers, &rng, &depth);
    cv::Mat filtered = depth.clone();
    const double cpu_start = ThreadCpuMs();
    const auto start = std::chrono::steady_clock::now();
    sorf.FilterDepth(&filtered, camera, traj[i].T_w_c);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
    cpu_ms.push_back(ThreadCpuMs() - cpu_start);
    score.Add(depth, filtered, labels);
  }
  const double median = Percentile(ms, 50);
  const double cpu_median = Percentile(cpu_ms, 50);
  const double recall = score.Recall();
  const double loss = score.InlierLoss();
  std::printf(
      "bench sorf: 640x480, %zu frames, one thread: median %.2f ms, p95 %.2f ms (CPU time "
      "median %.2f ms); outlier recall %.4f, inlier loss %.5f (%.1f %% outliers)\n",
      ms.size(), median, Percentile(ms, 95), cpu_median, recall, loss, 100.0 * args.outlier_rate);
  if (!args.out.empty()) {
    WriteJson(args.out, {{"frames", ms.size()},
                         {"median_ms", median},
                         {"p95_ms", Percentile(ms, 95)},
                         {"cpu_median_ms", cpu_median},
                         {"outlier_recall", recall},
                         {"inlier_loss", loss}});
  }
  return kExitOk;
}

// Each integrator fuses the same frames twice into a fresh grid: the first pass allocates the
// blocks, the second revisits them (the steady state of a live map).
int RunIntegrateBench(const BenchArgs& args) {
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera camera{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj = synth::MakeTrajectory(synth::SceneKind::kRoom,
                                                synth::TrajectoryKind::kOrbit, args.frames, 30.0);
  std::vector<cv::Mat> depth;
  std::mt19937_64 rng(5);
  synth::DepthNoiseOptions noise;
  noise.model = args.noise_sigma_m > 0 ? synth::DepthNoise::kGaussian : synth::DepthNoise::kNone;
  noise.gaussian_sigma_m = args.noise_sigma_m;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c);
    synth::ApplyDepthNoise(noise, camera, view.cos_incidence, &rng, &view.depth);
    depth.push_back(view.depth);
  }
  // The integrators' options: the mapping config's defaults (those of IntegratorOptions) and
  // each --set.
  const mapping::IntegratorOptions options =
      pipeline::IntegratorOptionsFrom(pipeline::MappingConfigFromSets(args.sets));
  nlohmann::json j;
  j["integrator_parameters"] = mapping::DescribeOptions(options);
  double baseline_revisit = 0.0, baseline_revisit_cpu = 0.0;  // the first integrator's
  for (const std::string& name : args.integrators) {
    mapping::TsdfGridOptions grid_options;
    grid_options.voxel_size_m = args.voxel_size_m;
    grid_options.truncation_m = 4.0 * args.voxel_size_m;
    mapping::TsdfGrid grid(grid_options);
    const auto integrator = mapping::MakeIntegrator(name, options);
    // rfusion also reports where its time goes (mean per revisiting call).
    const auto* rfusion = dynamic_cast<const mapping::RFusionIntegrator*>(integrator.get());
    mapping::RFusionStats stage_sum;
    double pass_ms[2] = {0.0, 0.0};
    double pass_cpu_ms[2] = {0.0, 0.0};
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<double> ms, cpu_ms;
      for (std::size_t i = 0; i < depth.size(); ++i) {
        mapping::RFusionStats stats;
        const double cpu_start = ProcessCpuMs();
        const auto start = std::chrono::steady_clock::now();
        if (rfusion) {
          rfusion->IntegrateWithStats(depth[i], camera, traj[i].T_w_c, &grid, {}, &stats);
        } else {
          integrator->Integrate(depth[i], camera, traj[i].T_w_c, &grid);
        }
        ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
        cpu_ms.push_back(ProcessCpuMs() - cpu_start);
        if (pass == 1) {
          stage_sum.prepare_ms += stats.prepare_ms / static_cast<double>(depth.size());
          stage_sum.measure_ms += stats.measure_ms / static_cast<double>(depth.size());
          stage_sum.neighbours_ms += stats.neighbours_ms / static_cast<double>(depth.size());
          stage_sum.rows_ms += stats.rows_ms / static_cast<double>(depth.size());
          stage_sum.solve_ms += stats.solve_ms / static_cast<double>(depth.size());
          stage_sum.unknowns += stats.unknowns / depth.size();
          stage_sum.band_unknowns += stats.band_unknowns / depth.size();
          stage_sum.terms += stats.terms / depth.size();
        }
      }
      pass_ms[pass] = Percentile(ms, 50);
      pass_cpu_ms[pass] = Percentile(cpu_ms, 50);
    }
    if (&name == &args.integrators.front()) {  // the ratios' baseline
      baseline_revisit = pass_ms[1];
      baseline_revisit_cpu = pass_cpu_ms[1];
    }
    std::printf(
        "bench integrate: %-8s 640x480 @ %.3f m: median %.1f ms allocating, %.1f ms "
        "revisiting (%.2fx %s); CPU time %.1f / %.1f ms (%.2fx)\n",
        name.c_str(), args.voxel_size_m, pass_ms[0], pass_ms[1], pass_ms[1] / baseline_revisit,
        args.integrators.front().c_str(), pass_cpu_ms[0], pass_cpu_ms[1],
        pass_cpu_ms[1] / baseline_revisit_cpu);
    j[name] = {{"allocating_median_ms", pass_ms[0]},
               {"revisit_median_ms", pass_ms[1]},
               {"allocating_median_cpu_ms", pass_cpu_ms[0]},
               {"revisit_median_cpu_ms", pass_cpu_ms[1]}};
    if (rfusion) {
      std::printf(
          "bench integrate: rfusion revisiting, mean per frame: prepare %.1f ms, measure %.1f, "
          "neighbours %.1f, rows %.1f, sweeps %.1f; |S| %zu, band %zu, terms %zu\n",
          stage_sum.prepare_ms, stage_sum.measure_ms, stage_sum.neighbours_ms, stage_sum.rows_ms,
          stage_sum.solve_ms, stage_sum.unknowns, stage_sum.band_unknowns, stage_sum.terms);
      j[name]["revisit_stage_mean_ms"] = {{"prepare", stage_sum.prepare_ms},
                                          {"measure", stage_sum.measure_ms},
                                          {"neighbours", stage_sum.neighbours_ms},
                                          {"rows", stage_sum.rows_ms},
                                          {"sweeps", stage_sum.solve_ms}};
    }
  }
  if (!args.out.empty()) WriteJson(args.out, j);
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// `dualgrid bench mapping` (issue 4): our integrators and SORF against Open3D's
// ScalableTSDFVolume and PCL's StatisticalOutlierRemoval on identical input, in one run. The
// peers are separate executables (bench/, DG_BENCH=ON) that read the frame and cloud files of
// bench/bench_files.h; a missing peer is reported on one line and skipped.
namespace {

double MsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string FirstLine(const std::string& path) {
  std::ifstream is(path);
  std::string line;
  std::getline(is, line);
  return line;
}

struct PeerResult {
  bool ran = false;  ///< false: the binary failed; `error` says why
  nlohmann::json out;
  std::string error;
};

// Runs `env binary args`, stdout and stderr into temporaries in `dir` (removed afterwards), and
// parses stdout as one JSON object.
PeerResult RunPeer(const std::filesystem::path& binary, const std::string& args,
                   const std::string& env, const std::filesystem::path& dir) {
  const std::string out_path = (dir / ".peer_stdout.tmp").string();
  const std::string err_path = (dir / ".peer_stderr.tmp").string();
  const std::string command = env + " " + ShellQuote(binary.string()) + " " + args + " >" +
                              ShellQuote(out_path) + " 2>" + ShellQuote(err_path);
  PeerResult result;
  const int rc = std::system(command.c_str());
  if (rc != 0) {
    result.error = binary.filename().string() + " exited with status " + std::to_string(rc) + ": " +
                   FirstLine(err_path);
  } else {
    try {
      std::ifstream is(out_path);
      result.out = nlohmann::json::parse(is);
      result.ran = true;
    } catch (const std::exception& e) {
      result.error = binary.filename().string() + " printed no JSON: " + e.what();
    }
  }
  std::error_code ec;
  std::filesystem::remove(out_path, ec);
  std::filesystem::remove(err_path, ec);
  return result;
}

std::filesystem::path PeersDir(const BenchArgs& args) {
  if (!args.peers_dir.empty()) return args.peers_dir;
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path(".") : self.parent_path();
}

std::string VoxelTag(double voxel_size_m) {
  char tag[32];
  std::snprintf(tag, sizeof tag, "%gcm", voxel_size_m * 100.0);
  return tag;
}

nlohmann::json SurfaceJson(const eval::SurfaceEvalResult& r) {
  return {{"accuracy_mean_m", r.accuracy.mean_m},
          {"accuracy_median_m", r.accuracy.median_m},
          {"accuracy_p90_m", r.accuracy.p90_m},
          {"completeness_median_m", r.completeness.median_m},
          {"completeness_within_2cm", r.completeness.within_2cm},
          {"vertices", r.accuracy.count}};
}

double Median(std::vector<double> v) { return v.empty() ? 0.0 : Percentile(std::move(v), 50); }

// Pixels -> world points with their depth and label (the identical input of SORF and PCL SOR).
bench::LabelledCloud Unproject(const cv::Mat& depth, const cv::Mat& labels, const Camera& camera,
                               const Pose& T_w_c, std::vector<Eigen::Vector3f>* points,
                               std::vector<float>* depths) {
  bench::LabelledCloud cloud;
  points->clear();
  depths->clear();
  const Eigen::Matrix3f R = T_w_c.linear().cast<float>();
  const Eigen::Vector3f t = T_w_c.translation().cast<float>();
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      const float z = depth.at<float>(v, u);
      if (!std::isfinite(z) || z <= 0.0f) continue;
      const Eigen::Vector3f p_c(static_cast<float>((u - camera.cx) / camera.fx) * z,
                                static_cast<float>((v - camera.cy) / camera.fy) * z, z);
      const Eigen::Vector3f p_w = R * p_c + t;
      points->push_back(p_w);
      depths->push_back(z);
      cloud.xyz.insert(cloud.xyz.end(), {p_w.x(), p_w.y(), p_w.z()});
      cloud.labels.push_back(labels.at<std::uint8_t>(v, u));
    }
  }
  return cloud;
}

}  // namespace

int RunMappingBench(const BenchArgs& args) {
  if (args.mapping_frames < 1) {
    throw InputError(ErrorContext{"--frames", 0, ""}, "must be positive");
  }
  if (args.sor_frames < 1 || args.sor_frames > args.mapping_frames) {
    throw InputError(ErrorContext{"--sor-frames", 0, ""}, "must be in [1, --frames]");
  }
  if (!(args.outlier_rate >= 0.0 && args.outlier_rate < 0.5)) {
    throw InputError(ErrorContext{"--outliers", 0, ""}, "must be in [0, 0.5)");
  }
  if (args.mapping_voxel_sizes_m.empty()) {
    throw InputError(ErrorContext{"--voxel-sizes", 0, ""}, "needs at least one voxel size");
  }
  for (const double v : args.mapping_voxel_sizes_m) {
    if (!(v >= 0.002 && v <= 0.5)) {
      throw InputError(ErrorContext{"--voxel-sizes", 0, ""},
                       "voxel sizes must be in [0.002, 0.5] m");
    }
  }
  if (args.mapping_threads.empty()) {
    throw InputError(ErrorContext{"--threads", 0, ""}, "needs at least one thread count");
  }
  for (const int t : args.mapping_threads) {
    if (t < 1 || t > 256) throw InputError(ErrorContext{"--threads", 0, ""}, "must be in [1, 256]");
  }
  synth::DepthNoiseOptions noise;
  try {
    noise.model = synth::ParseDepthNoise(args.mapping_noise);
  } catch (const InputError&) {
    throw InputError(ErrorContext{"--noise", 0, ""}, "unknown noise '" + args.mapping_noise +
                                                         "' (none | gaussian | kinect | stereo)");
  }
  const std::filesystem::path out_dir = args.mapping_out;
  EnsureDirectory(out_dir.string());
  const std::filesystem::path peers = PeersDir(args);
  const std::filesystem::path open3d_bin = peers / "dg_bench_open3d";
  const std::filesystem::path pcl_bin = peers / "dg_bench_pcl_sor";
  const bool have_open3d = std::filesystem::exists(open3d_bin);
  const bool have_pcl = std::filesystem::exists(pcl_bin);
  bool peer_failed = false;

  // Identical frames: the synthetic room, one orbit, 640x480, depth noise; the GT mesh.
  const auto t_setup = std::chrono::steady_clock::now();
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera camera{525, 525, 319.5, 239.5, 640, 480};
  const int n = args.mapping_frames;
  const Trajectory traj =
      synth::MakeTrajectory(synth::SceneKind::kRoom, synth::TrajectoryKind::kOrbit, n, 30.0);
  std::vector<cv::Mat> depth(static_cast<std::size_t>(n));
  std::vector<cv::Mat> cos_incidence(static_cast<std::size_t>(n));
  tbb::parallel_for(0, n, [&](int i) {
    synth::RenderOptions render;
    render.render_color = false;
    synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c, render);
    std::mt19937_64 rng(1000 + static_cast<std::uint64_t>(i));
    synth::ApplyDepthNoise(noise, camera, view.cos_incidence, &rng, &view.depth);
    depth[i] = view.depth;
    cos_incidence[i] = view.cos_incidence;
  });
  const Mesh gt_mesh = scene.GroundTruthMesh();
  eval::SurfaceEvalOptions eval_options;
  eval_options.gt_samples = 200'000;
  const std::string frames_path = (out_dir / "frames.bin").string();
  {
    bench::BenchCamera bc;
    bc.width = camera.width, bc.height = camera.height;
    bc.fx = camera.fx, bc.fy = camera.fy, bc.cx = camera.cx, bc.cy = camera.cy;
    std::vector<bench::DepthFrame> frames(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      const Eigen::Matrix4d T = traj[i].T_w_c.matrix();
      for (int r = 0; r < 4; ++r) {
        for (int c = 0; c < 4; ++c) frames[i].T_w_c[4 * r + c] = T(r, c);
      }
      frames[i].depth_m.assign(depth[i].begin<float>(), depth[i].end<float>());
    }
    WriteFileAtomically(
        frames_path, [&](std::ostream& os) { bench::WriteFrames(os, bc, frames); }, true);
  }
  std::printf(
      "bench mapping: %d frames 640x480 of the synthetic room (orbit, %s noise), "
      "truncation 4 voxels, setup %.1f s\n",
      n, args.mapping_noise.c_str(), MsSince(t_setup) / 1e3);
  if (!have_open3d) {
    std::printf(
        "bench mapping: %s not found: Open3D comparison skipped (DG_BENCH=ON with "
        "libopen3d-dev builds it)\n",
        open3d_bin.string().c_str());
  }
  if (!have_pcl) {
    std::printf(
        "bench mapping: %s not found: PCL SOR comparison skipped (DG_BENCH=ON with "
        "libpcl-dev builds it)\n",
        pcl_bin.string().c_str());
  }
  std::fflush(stdout);

  // Integration. Each configuration fuses the frames twice into a fresh grid: pass 1 allocates
  // (a live map meeting new space), pass 2 revisits (the steady state). The surface is evaluated
  // after pass 1 at the largest thread count (the result does not depend on it).
  nlohmann::json j_integration = nlohmann::json::array();
  nlohmann::json j_open3d = nlohmann::json::array();
  const int eval_threads =
      *std::max_element(args.mapping_threads.begin(), args.mapping_threads.end());
  // median ms [voxel][threads][name] for the table
  struct Row {
    double voxel_size_m;
    int threads;
    std::map<std::string, std::array<double, 2>> ms;              // name -> pass medians
    std::vector<std::pair<std::string, nlohmann::json>> surface;  // name -> surface figures
  };
  std::vector<Row> rows;
  double peak_bytes_per_voxel_weighted = 0.0;
  for (const double voxel : args.mapping_voxel_sizes_m) {
    const double truncation = 4.0 * voxel;
    mapping::IntegratorOptions options;  // constant weight 1, linear truncation: Open3D's rule
    for (const int threads : args.mapping_threads) {
      Row row{voxel, threads, {}, {}};
      for (const char* name : {"weighted", "rls", "rfusion"}) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                                  static_cast<std::size_t>(threads));
        mapping::TsdfGridOptions grid_options;
        grid_options.voxel_size_m = voxel;
        grid_options.truncation_m = truncation;
        mapping::TsdfGrid grid(grid_options);
        const auto integrator = mapping::MakeIntegrator(name, options);
        std::array<std::vector<double>, 2> ms;
        nlohmann::json entry = {{"integrator", name},
                                {"voxel_size_m", voxel},
                                {"truncation_m", truncation},
                                {"threads", threads}};
        for (int pass = 0; pass < 2; ++pass) {
          for (int i = 0; i < n; ++i) {
            const auto start = std::chrono::steady_clock::now();
            integrator->Integrate(depth[i], camera, traj[i].T_w_c, &grid);
            ms[pass].push_back(MsSince(start));
          }
          if (pass == 0) {
            entry["blocks"] = grid.BlockCount();
            entry["observed_voxels"] = grid.ActiveVoxelCount();
            entry["bytes_per_voxel"] = grid.BytesPerVoxel();
            entry["grid_mb"] = BytesToMb(static_cast<double>(grid.MemoryBytes()));
            entry["peak_rss_mb_so_far"] = PeakRssMb();
            entry["bytes_per_observed_voxel"] =
                grid.ActiveVoxelCount() ? double(grid.MemoryBytes()) / grid.ActiveVoxelCount()
                                        : 0.0;
            if (std::string(name) == "weighted") {
              peak_bytes_per_voxel_weighted =
                  std::max(peak_bytes_per_voxel_weighted, grid.BytesPerVoxel());
            }
            if (threads == eval_threads) {
              mapping::MeshOptions mesh_options;
              mesh_options.compute_normals = false;
              const Mesh mesh = mapping::ExtractMesh(grid, mesh_options);
              if (!mesh.vertices.empty()) {
                entry["surface"] = SurfaceJson(eval::EvaluateSurface(gt_mesh, mesh, eval_options));
                row.surface.emplace_back(name, entry["surface"]);
              }
            }
          }
        }
        row.ms[name] = {Median(ms[0]), Median(ms[1])};
        entry["allocating_ms"] = ms[0];
        entry["revisit_ms"] = ms[1];
        entry["allocating_median_ms"] = row.ms[name][0];
        entry["revisit_median_ms"] = row.ms[name][1];
        j_integration.push_back(entry);
        std::printf("bench mapping: %-8s %s %d thread%s: %.1f ms allocating, %.1f ms revisiting\n",
                    name, VoxelTag(voxel).c_str(), threads, threads > 1 ? "s" : "", row.ms[name][0],
                    row.ms[name][1]);
        std::fflush(stdout);
      }
      if (have_open3d) {
        const std::string mesh_path = (out_dir / ("open3d_" + VoxelTag(voxel) + ".ply")).string();
        char flags[512];
        std::snprintf(flags, sizeof flags,
                      "--frames %s --voxel-size %.9g --sdf-trunc %.9g --depth-trunc %.9g "
                      "--min-depth %.9g --passes 2",
                      ShellQuote(frames_path).c_str(), voxel, truncation, options.max_depth_m,
                      options.min_depth_m);
        std::string peer_args = flags;
        if (threads == eval_threads) peer_args += " --mesh " + ShellQuote(mesh_path);
        const PeerResult peer =
            // Passive OpenMP waits: on a shared, loaded machine spinning threads that wait at a
            // barrier would be charged to Open3D (10x slower at 2 threads when measured so).
            RunPeer(open3d_bin, peer_args,
                    "OMP_WAIT_POLICY=PASSIVE OMP_NUM_THREADS=" + std::to_string(threads), out_dir);
        if (!peer.ran) {
          std::printf("bench mapping: Open3D %s %d threads failed: %s\n", VoxelTag(voxel).c_str(),
                      threads, peer.error.c_str());
          peer_failed = true;
        } else {
          nlohmann::json entry = peer.out;
          entry["threads"] = threads;
          const auto passes = peer.out.at("integrate_ms");
          row.ms["open3d"] = {Median(passes.at(0).get<std::vector<double>>()),
                              Median(passes.at(1).get<std::vector<double>>())};
          entry["allocating_median_ms"] = row.ms["open3d"][0];
          entry["revisit_median_ms"] = row.ms["open3d"][1];
          if (threads == eval_threads) {
            const Mesh mesh = ReadPly(mesh_path);
            if (!mesh.vertices.empty()) {
              entry["surface"] = SurfaceJson(eval::EvaluateSurface(gt_mesh, mesh, eval_options));
              row.surface.emplace_back("open3d", entry["surface"]);
            }
          }
          j_open3d.push_back(entry);
          std::printf(
              "bench mapping: open3d   %s %d thread%s: %.1f ms allocating, %.1f ms "
              "revisiting\n",
              VoxelTag(voxel).c_str(), threads, threads > 1 ? "s" : "", row.ms["open3d"][0],
              row.ms["open3d"][1]);
          std::fflush(stdout);
        }
      }
      rows.push_back(row);
    }
  }

  // SORF vs PCL SOR on identical labelled clouds: frames spread over the orbit with outliers
  // (sparse + clusters; flying pixels off, as in `bench sorf`).
  mapping::Sorf sorf(mapping::SorfOptions{});
  synth::OutlierOptions outlier_options;
  outlier_options.rate = args.outlier_rate;
  outlier_options.flying_pixel_probability = 0.0;
  std::mt19937_64 rng(7);
  std::vector<bench::LabelledCloud> clouds;
  std::vector<double> sorf_cloud_ms, sorf_frame_ms;
  std::size_t inliers = 0, lost = 0, outliers = 0, removed = 0;
  std::vector<Eigen::Vector3f> points;
  std::vector<float> depths;
  for (int k = 0; k < args.sor_frames; ++k) {
    const int i = k * n / args.sor_frames;
    cv::Mat noisy = depth[i].clone();
    const cv::Mat labels = synth::InjectOutliers(outlier_options, &rng, &noisy);
    bench::LabelledCloud cloud = Unproject(noisy, labels, camera, traj[i].T_w_c, &points, &depths);
    mapping::SorfResult result;
    std::vector<double> cloud_ms, frame_ms;
    for (int rep = 0; rep < 5; ++rep) {  // SORF takes milliseconds: the median of 5 runs
      auto start = std::chrono::steady_clock::now();
      result = sorf.Filter(points, depths, camera.fx);
      cloud_ms.push_back(MsSince(start));
      cv::Mat image = noisy.clone();
      start = std::chrono::steady_clock::now();
      sorf.FilterDepth(&image, camera, traj[i].T_w_c);
      frame_ms.push_back(MsSince(start));
    }
    sorf_cloud_ms.push_back(Median(cloud_ms));
    sorf_frame_ms.push_back(Median(frame_ms));
    for (std::size_t p = 0; p < cloud.size(); ++p) {
      const bool gone = !result.keep[p];
      if (cloud.labels[p] == synth::kInlier) {
        ++inliers;
        lost += gone;
      } else {
        ++outliers;
        removed += gone;
      }
    }
    clouds.push_back(std::move(cloud));
  }
  const double sorf_recall = outliers ? double(removed) / outliers : 0.0;
  const double sorf_loss = inliers ? double(lost) / inliers : 0.0;
  nlohmann::json j_sor = {{"clouds", clouds.size()},
                          {"points_per_cloud", clouds.empty() ? 0 : clouds[0].size()},
                          {"outlier_rate", args.outlier_rate},
                          {"sorf",
                           {{"cloud_ms", sorf_cloud_ms},
                            {"cloud_median_ms", Median(sorf_cloud_ms)},
                            {"frame_ms", sorf_frame_ms},
                            {"frame_median_ms", Median(sorf_frame_ms)},
                            {"outlier_recall", sorf_recall},
                            {"inlier_loss", sorf_loss}}}};
  std::printf(
      "bench mapping: SORF %zu clouds of %zu points: %.2f ms per cloud, %.2f ms per depth "
      "image (with unprojection); recall %.4f, inlier loss %.5f\n",
      clouds.size(), clouds.empty() ? std::size_t{0} : clouds[0].size(), Median(sorf_cloud_ms),
      Median(sorf_frame_ms), sorf_recall, sorf_loss);
  std::fflush(stdout);
  double pcl_ms = 0.0, pcl_recall = 0.0, pcl_loss = 0.0;
  bool have_pcl_result = false;
  if (have_pcl) {
    const std::string clouds_path = (out_dir / "clouds.bin").string();
    WriteFileAtomically(
        clouds_path, [&](std::ostream& os) { bench::WriteClouds(os, clouds); }, true);
    const PeerResult peer = RunPeer(
        pcl_bin, "--clouds " + ShellQuote(clouds_path) + " --mean-k 50 --stddev 1", "", out_dir);
    if (!peer.ran) {
      std::printf("bench mapping: PCL SOR failed: %s\n", peer.error.c_str());
      peer_failed = true;
    } else {
      have_pcl_result = true;
      pcl_ms = Median(peer.out.at("ms").get<std::vector<double>>());
      pcl_recall = peer.out.at("outlier_recall").get<double>();
      pcl_loss = peer.out.at("inlier_loss").get<double>();
      j_sor["pcl"] = peer.out;
      j_sor["pcl"]["median_ms"] = pcl_ms;
      j_sor["pcl_over_sorf_time"] = pcl_ms / Median(sorf_cloud_ms);
      std::printf(
          "bench mapping: PCL SOR (meanK 50, stddev 1) %.1f ms per cloud; recall %.4f, "
          "inlier loss %.5f\n",
          pcl_ms, pcl_recall, pcl_loss);
    }
  }

  // The table: medians and ratios.
  std::printf(
      "\n| voxel | threads | pass | weighted ms | rls ms | rfusion ms | open3d ms | "
      "open3d / weighted |\n|---|---|---|---|---|---|---|---|\n");
  for (const Row& row : rows) {
    for (int pass = 0; pass < 2; ++pass) {
      const bool o3d = row.ms.count("open3d") > 0;
      const double w = row.ms.at("weighted")[pass];
      std::printf("| %s | %d | %s | %.1f | %.1f | %.1f | ", VoxelTag(row.voxel_size_m).c_str(),
                  row.threads, pass ? "revisit" : "allocate", w, row.ms.at("rls")[pass],
                  row.ms.at("rfusion")[pass]);
      if (o3d) {
        std::printf("%.1f | %.2fx |\n", row.ms.at("open3d")[pass], row.ms.at("open3d")[pass] / w);
      } else {
        std::printf("- | - |\n");
      }
    }
  }
  std::printf(
      "\n| voxel | method | accuracy mean mm | median mm | p90 mm | completeness median mm "
      "| GT within 2 cm | vertices |\n|---|---|---|---|---|---|---|---|\n");
  for (const Row& row : rows) {
    for (const auto& [name, s] : row.surface) {
      std::printf(
          "| %s | %s | %.2f | %.2f | %.2f | %.2f | %.3f | %zu |\n",
          VoxelTag(row.voxel_size_m).c_str(), name.c_str(),
          1e3 * s.at("accuracy_mean_m").get<double>(),
          1e3 * s.at("accuracy_median_m").get<double>(), 1e3 * s.at("accuracy_p90_m").get<double>(),
          1e3 * s.at("completeness_median_m").get<double>(),
          s.at("completeness_within_2cm").get<double>(), s.at("vertices").get<std::size_t>());
    }
  }
  std::printf(
      "\n| outlier filter | ms per cloud | recall | inlier loss |\n|---|---|---|---|\n"
      "| SORF (1 thread) | %.2f (%.2f per depth image) | %.4f | %.5f |\n",
      Median(sorf_cloud_ms), Median(sorf_frame_ms), sorf_recall, sorf_loss);
  if (have_pcl_result) {
    std::printf("| PCL SOR meanK 50 stddev 1 (1 thread) | %.1f (%.0fx SORF) | %.4f | %.5f |\n",
                pcl_ms, pcl_ms / Median(sorf_cloud_ms), pcl_recall, pcl_loss);
  }
  const double rss = PeakRssMb();
  std::printf(
      "\n| voxel | method | allocated voxels | B per allocated voxel | grid MB | peak RSS MB "
      "|\n|---|---|---|---|---|---|\n");
  for (const double voxel : args.mapping_voxel_sizes_m) {
    for (const auto& e : j_integration) {
      if (e["integrator"] != "weighted" || e["voxel_size_m"].get<double>() != voxel) continue;
      std::printf("| %s | dualgrid weighted | %zu | %.2f | %.0f | %.0f (this process so far) |\n",
                  VoxelTag(voxel).c_str(), e["blocks"].get<std::size_t>() * 512,
                  e["bytes_per_voxel"].get<double>(), e["grid_mb"].get<double>(),
                  e["peak_rss_mb_so_far"].get<double>());
      break;
    }
    for (const auto& e : j_open3d) {
      if (e["voxel_size_m"].get<double>() != voxel) continue;
      const double bytes = e["voxels"].get<double>() * e["bytes_per_voxel_payload"].get<double>();
      std::printf("| %s | Open3D ScalableTSDFVolume | %zu | %zu (payload) | %.0f | %.0f (peer) |\n",
                  VoxelTag(voxel).c_str(), e["voxels"].get<std::size_t>(),
                  e["bytes_per_voxel_payload"].get<std::size_t>(), BytesToMb(bytes),
                  e["peak_rss_mb"].get<double>());
      break;
    }
  }
  std::printf(
      "\nmemory: weighted grid up to %.2f B per allocated voxel; peak RSS %.0f MB "
      "(dualgrid, surface evaluation included)\n",
      peak_bytes_per_voxel_weighted, rss);

  nlohmann::json j = {{"frames", n},
                      {"width", camera.width},
                      {"height", camera.height},
                      {"noise", args.mapping_noise},
                      {"truncation_voxels", 4},
                      {"integration", j_integration},
                      {"open3d", j_open3d},
                      {"outlier_filter", j_sor},
                      {"peak_rss_mb", rss},
                      {"peers", {{"open3d", have_open3d}, {"pcl", have_pcl}}}};
  const std::string json_path = (out_dir / "bench_mapping.json").string();
  WriteJson(json_path, j);
  std::printf("bench mapping: wrote %s\n", json_path.c_str());
  return peer_failed ? kExitFailure : kExitOk;
}

int RunBench(const BenchArgs& args) {
  if (args.sorf->parsed()) return RunSorfBench(args);
  if (args.integrate->parsed()) return RunIntegrateBench(args);
  if (args.mapping->parsed()) return RunMappingBench(args);
  for (CLI::App* stub : args.stubs) {
    if (stub->parsed()) {
      std::fprintf(stderr, "dualgrid bench %s: not implemented yet (issues 4, 5)\n",
                   stub->get_name().c_str());
      return kExitNotImplemented;
    }
  }
  const bool room = args.scene == "room";
  if (!room && args.scene != "street") {
    throw InputError(ErrorContext{"--scene", 0, ""}, "unknown scene '" + args.scene + "'");
  }
  if (args.frames < 1) throw InputError(ErrorContext{"--frames", 0, ""}, "must be positive");
  const synth::SceneKind kind = room ? synth::SceneKind::kRoom : synth::SceneKind::kStreet;
  const Trajectory traj =
      synth::MakeTrajectory(kind, synth::TrajectoryKind::kWalk, args.frames, room ? 30.0 : 10.0);
  const synth::Scene scene =
      room ? synth::BuildRoom(1) : synth::BuildStreet(synth::GroundPath(traj), 1);
  const Camera camera = room ? Camera{525, 525, 319.5, 239.5, 640, 480}
                             : Camera{718.856, 718.856, 607.1928, 185.2157, 1241, 376};
  std::vector<double> ms;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    const auto start = std::chrono::steady_clock::now();
    const synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
  }
  const double median = Percentile(ms, 50), p95 = Percentile(ms, 95);
  std::printf(
      "bench render: scene %s %dx%d, %zu views, one thread: median %.1f ms, p95 %.1f ms, "
      "%.2f Mrays/s\n",
      args.scene.c_str(), camera.width, camera.height, ms.size(), median, p95,
      camera.width * camera.height / median / 1e3);
  if (!args.out.empty()) {
    WriteJson(args.out, {{"scene", args.scene},
                         {"width", camera.width},
                         {"height", camera.height},
                         {"views", ms.size()},
                         {"median_ms", median},
                         {"p95_ms", p95}});
  }
  return kExitOk;
}

}  // namespace dg::cli
