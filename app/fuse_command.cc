// `dualgrid fuse`: fuses a dataset that supplies poses into a TSDF map and mesh (issue 4).

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/commands.h"
#include "app/config.h"
#include "app/mapping_setup.h"
#include "core/error.h"
#include "core/log.h"
#include "core/timing.h"
#include "io/atomic_file.h"
#include "io/dataset_reader.h"
#include "io/json_io.h"
#include "io/ply.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/tsdf_grid.h"

namespace dg::cli {

std::vector<ConfigKey> FuseConfigSchema() {
  std::vector<ConfigKey> schema = pipeline::MappingConfigSchema();
  schema.push_back({"frame_stride", ConfigType::kInt, "1", "fuse every n-th frame"});
  schema.push_back(
      {"max_frames", ConfigType::kInt, "0", "stop after this many frames read; 0 = all"});
  return schema;
}

void AddFuseCommand(CLI::App* app, FuseArgs* args) {
  CLI::App* sub = app->add_subcommand(
      "fuse", "Fuse a dataset that supplies poses into a TSDF map and mesh (docs/mapping.md)");
  sub->add_option("--data", args->data, "Dataset folder or posed-depth manifest");
  sub->add_option("--out", args->out, "Output folder (mesh.ply, map.vdb, report.json)");
  sub->add_flag("--print-config", args->print_config,
                "Print every config key with its default and meaning (YAML), then exit");
  sub->add_option("--config", args->config, "YAML config (docs/configuration.md)");
  sub->add_option("--set", args->sets, "Override a config key: key=value (repeatable)");
  sub->add_option("--integrator", args->integrator,
                  "weighted | rls | rfusion (same as --set integrator=)");
  sub->add_option("--voxel-size", args->voxel_size, "Voxel edge, m (same as --set voxel_size_m=)");
  sub->add_option("--format", args->format, "Dataset layout (default: detect)");
  sub->add_option("--camera-preset", args->camera_preset, "Intrinsics preset for TUM/ICL");
  sub->add_option("--poses", args->poses, "Use these poses instead of the dataset's (KITTI/TUM)");
  args->command = sub;
}

namespace {}  // namespace

int RunFuse(const FuseArgs& args) {
  Config config(FuseConfigSchema());
  if (args.print_config) {
    std::printf("%s", config.DescribeYaml().c_str());
    return kExitOk;
  }
  if (args.data.empty()) throw InputError(ErrorContext{"--data", 0, ""}, "is required");
  if (args.out.empty()) throw InputError(ErrorContext{"--out", 0, ""}, "is required");
  config.Load(args.config, args.sets);
  if (!args.integrator.empty()) config.Set("integrator=" + args.integrator);
  if (!args.voxel_size.empty()) config.Set("voxel_size_m=" + args.voxel_size);

  DatasetOptions dataset_options;
  dataset_options.camera_preset = args.camera_preset;
  dataset_options.poses_path = args.poses;
  std::optional<DatasetType> type;
  if (!args.format.empty()) type = ParseDatasetType(args.format);
  const auto reader = OpenDataset(args.data, dataset_options, type);
  const DatasetInfo& info = reader->Info();
  if (!info.has_depth) {
    throw InputError(args.data, std::string("the ") + DatasetTypeName(info.type) +
                                    " dataset has no depth images; fuse needs depth (dense stereo "
                                    "depth comes with the tracking front end)");
  }
  const std::optional<Trajectory> poses = reader->Poses();
  if (!poses) {
    throw InputError(args.data, "the dataset supplies no poses; fuse needs them (or --poses FILE)");
  }

  mapping::TsdfGridOptions grid_options;
  grid_options.voxel_size_m = config.GetDouble("voxel_size_m");
  // truncation_m 0: from the depth noise of the first frame (docs/mapping.md "Truncation from the
  // noise"), so that the band holds the noise.
  double first_frame_noise_m = -1.0;
  grid_options.truncation_m = pipeline::TruncationFrom(
      config, info.num_frames > 0 ? reader->Read(0).depth : cv::Mat(), &first_frame_noise_m);
  grid_options.use_color = config.GetBool("use_color") && info.has_color;
  mapping::TsdfGrid grid(grid_options);
  const auto integrator = mapping::MakeIntegrator(config.GetString("integrator"),
                                                  pipeline::IntegratorOptionsFrom(config));
  // Depth filters, applied in the order given (docs/mapping.md "Depth filters").
  pipeline::DepthFilterChain filters(pipeline::DepthFilterOptionsFrom(config));
  std::size_t pixels_removed = 0;
  const int stride = config.GetInt("frame_stride");
  const int max_frames = config.GetInt("max_frames");
  if (stride < 1) throw InputError(ErrorContext{"", 0, "frame_stride"}, "must be >= 1");
  if (max_frames < 0) throw InputError(ErrorContext{"", 0, "max_frames"}, "must be >= 0");
  EnsureDirectory(args.out);

  const std::size_t total =
      max_frames > 0 ? std::min<std::size_t>(info.num_frames, static_cast<std::size_t>(max_frames))
                     : info.num_frames;
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  StageTimes times;
  std::size_t frames_read = 0, frames_fused = 0;
  const auto start = std::chrono::steady_clock::now();
  auto last_print = start;
  for (std::size_t i = 0; i < total; ++i) {
    Frame frame;
    {
      ScopedTimer t(&times, "read");
      frame = reader->Read(i);
    }
    ++frames_read;
    if (i % static_cast<std::size_t>(stride) != 0) continue;
    pixels_removed += filters.Apply(&frame.depth, info.camera, (*poses)[i].T_w_c, &times);
    {
      ScopedTimer t(&times, "integrate");
      integrator->Integrate(frame.depth, info.camera, (*poses)[i].T_w_c, &grid,
                            grid_options.use_color ? frame.color : cv::Mat());
    }
    ++frames_fused;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_print > std::chrono::milliseconds(tty ? 250 : 10000) || i + 1 == total) {
      last_print = now;
      const double s = std::chrono::duration<double>(now - start).count();
      const double fps = frames_read / std::max(s, 1e-9);
      const double eta = (total - frames_read) / std::max(fps, 1e-9);
      if (tty) {
        std::fprintf(stderr, "\rfuse: %zu/%zu frames  %.1f frames/s  ETA %.0f s  %zu voxels   ",
                     frames_read, total, fps, eta, grid.ActiveVoxelCount());
      } else {
        Log().info("fuse: {}/{} frames, {:.1f} frames/s, ETA {:.0f} s", frames_read, total, fps,
                   eta);
      }
    }
  }
  if (tty) std::fprintf(stderr, "\n");

  mapping::MeshOptions mesh_options;
  mesh_options.min_weight = config.GetDouble("mesh.min_weight");
  Mesh mesh;
  {
    ScopedTimer t(&times, "mesh");
    mesh = mapping::ExtractMesh(grid, mesh_options);
  }
  WritePly(args.out + "/mesh.ply", mesh);
  grid.Save(args.out + "/map.vdb");

  nlohmann::json report;
  report["dataset"] = {
      {"path", info.path}, {"type", DatasetTypeName(info.type)}, {"frames", info.num_frames}};
  report["frames_read"] = frames_read;
  report["frames_fused"] = frames_fused;
  report["integrator"] = integrator->Name();
  report["integrator_parameters"] = mapping::DescribeOptions(integrator->options());
  report["voxel_size_m"] = grid.voxel_size_m();
  report["truncation_m"] = grid.truncation_m();
  report["truncation_source"] = pipeline::TruncationSource(first_frame_noise_m);
  report["voxels"] = grid.ActiveVoxelCount();
  report["allocated_voxels"] = grid.AllocatedVoxelCount();
  report["bytes_per_voxel"] = grid.BytesPerVoxel();
  report["map_memory_mb"] = grid.MemoryBytes() / 1e6;
  report["mesh"] = {{"vertices", mesh.vertices.size()}, {"triangles", mesh.faces.size()}};
  report["peak_rss_mb"] = PeakRssMb();
  report["wall_s"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const nlohmann::json filter_timing =
      filters.empty() ? nlohmann::json(nullptr) : TimingJson(times.Summary("filter"));
  report["timing_ms"] = {{"read", TimingJson(times.Summary("read"))},
                         {"filter", filter_timing},
                         {"integrate", TimingJson(times.Summary("integrate"))},
                         {"mesh", TimingJson(times.Summary("mesh"))}};
  report["filter"] = config.GetString("filter");
  report["filter_pixels_removed"] = pixels_removed;
  for (const std::string& name : filters.names()) {
    report["filters"][name] = {{"pixels_removed", filters.removed_by().at(name)},
                               {"timing_ms", TimingJson(times.Summary("filter." + name))}};
  }
  if (filters.empty())
    report["notes"] = {"timing_ms.filter is null: no depth filter was configured (filter: none)"};
  report["config"] = config.Values();
  WriteJson(args.out + "/report.json", report);

  const TimingSummary integ = times.Summary("integrate");
  std::printf(
      "fuse: %zu frames read, %zu fused with %s at %.3f m voxels: %zu voxels, %.2f bytes/voxel\n",
      frames_read, frames_fused, integrator->Name().c_str(), grid.voxel_size_m(),
      grid.ActiveVoxelCount(), grid.BytesPerVoxel());
  std::printf(
      "fuse: integrate %.1f ms/frame (p50 %.1f, p95 %.1f), mesh %zu triangles, peak RSS %.0f MB\n",
      integ.mean_ms, integ.p50_ms, integ.p95_ms, mesh.faces.size(), PeakRssMb());
  std::printf("fuse: written %s/mesh.ply, map.vdb, report.json\n", args.out.c_str());
  return kExitOk;
}

}  // namespace dg::cli
