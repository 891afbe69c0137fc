// `dualgrid bench ...`: benchmarks that print figures for docs/benchmarks.md. Timings are wall
// clock on a shared machine: quote medians and compare within one run.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "app/commands.h"
#include "core/error.h"
#include "io/json_io.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/integrator.h"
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
  integrate->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->integrate = integrate;
  for (const char* name : {"mapping", "tracking"}) {
    CLI::App* stub = bench->add_subcommand(name, std::string("[not implemented yet] ") + name);
    stub->allow_extras();
    args->stubs.push_back(stub);
  }
}

namespace {

double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(v.size() - 1, p / 100.0 * v.size()));
  return v[i];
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
  std::vector<double> ms;
  std::size_t inliers = 0, lost = 0, outlier_count = 0, removed = 0;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    cv::Mat depth = synth::Render(scene, camera, traj[i].T_w_c).depth;
    const cv::Mat labels = synth::InjectOutliers(outliers, &rng, &depth);
    cv::Mat filtered = depth.clone();
    const auto start = std::chrono::steady_clock::now();
    sorf.FilterDepth(&filtered, camera, traj[i].T_w_c);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
    for (int v = 0; v < depth.rows; ++v) {
      for (int u = 0; u < depth.cols; ++u) {
        if (!std::isfinite(depth.at<float>(v, u))) continue;
        const bool gone = !std::isfinite(filtered.at<float>(v, u));
        if (labels.at<std::uint8_t>(v, u) == synth::kInlier) {
          ++inliers;
          lost += gone;
        } else {
          ++outlier_count;
          removed += gone;
        }
      }
    }
  }
  const double median = Percentile(ms, 50);
  const double recall = outlier_count ? double(removed) / outlier_count : 0.0;
  const double loss = inliers ? double(lost) / inliers : 0.0;
  std::printf(
      "bench sorf: 640x480, %zu frames, one thread: median %.2f ms, p95 %.2f ms; outlier "
      "recall %.4f, inlier loss %.5f (%.1f %% outliers)\n",
      ms.size(), median, Percentile(ms, 95), recall, loss, 100.0 * args.outlier_rate);
  if (!args.out.empty()) {
    WriteJson(args.out, {{"frames", ms.size()},
                         {"median_ms", median},
                         {"p95_ms", Percentile(ms, 95)},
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
  nlohmann::json j;
  double weighted_revisit = 0.0;
  for (const char* name : {"weighted", "rls", "rfusion"}) {
    mapping::TsdfGridOptions grid_options;
    grid_options.voxel_size_m = args.voxel_size_m;
    grid_options.truncation_m = 4.0 * args.voxel_size_m;
    mapping::TsdfGrid grid(grid_options);
    const auto integrator = mapping::MakeIntegrator(name, {});
    double pass_ms[2] = {0.0, 0.0};
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<double> ms;
      for (std::size_t i = 0; i < depth.size(); ++i) {
        const auto start = std::chrono::steady_clock::now();
        integrator->Integrate(depth[i], camera, traj[i].T_w_c, &grid);
        ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
      }
      pass_ms[pass] = Percentile(ms, 50);
    }
    if (std::string(name) == "weighted") weighted_revisit = pass_ms[1];
    std::printf(
        "bench integrate: %-8s 640x480 @ %.3f m: median %.1f ms allocating, %.1f ms "
        "revisiting (%.2fx weighted)\n",
        name, args.voxel_size_m, pass_ms[0], pass_ms[1], pass_ms[1] / weighted_revisit);
    j[name] = {{"allocating_median_ms", pass_ms[0]}, {"revisit_median_ms", pass_ms[1]}};
  }
  if (!args.out.empty()) WriteJson(args.out, j);
  return kExitOk;
}

int RunBench(const BenchArgs& args) {
  if (args.sorf->parsed()) return RunSorfBench(args);
  if (args.integrate->parsed()) return RunIntegrateBench(args);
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
