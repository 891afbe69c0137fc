// `dualgrid bench ...`: benchmarks that print figures for docs/benchmarks.md. Timings are wall
// clock on a shared machine: quote medians and compare within one run.

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <vector>

#include "app/commands.h"
#include "core/error.h"
#include "io/json_io.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"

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

int RunBench(const BenchArgs& args) {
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
