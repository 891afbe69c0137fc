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
#include "core/error.h"
#include "core/log.h"
#include "core/timing.h"
#include "io/atomic_file.h"
#include "io/dataset_reader.h"
#include "io/json_io.h"
#include "io/ply.h"
#include "mapping/depth_noise.h"
#include "mapping/integrator.h"
#include "mapping/mesh_extraction.h"
#include "mapping/sorf.h"
#include "mapping/support_filter.h"
#include "mapping/tsdf_grid.h"
#include "mapping/tvr_filter.h"

namespace dg::cli {

std::vector<ConfigKey> FuseConfigSchema() {
  using T = ConfigType;
  return {
      {"integrator", T::kString, "rfusion", "weighted | rls | rfusion (ALGORITHMS.md §3-§5)"},
      {"voxel_size_m", T::kDouble, "0.02", "voxel edge, metres"},
      {"truncation_m", T::kDouble, "0",
       "truncation distance mu, metres; 0 = max(4 voxels, 6 x the first frame's depth noise)"},
      {"truncation", T::kString, "linear", "linear | logistic (ALGORITHMS.md §2)"},
      {"logistic_k_per_m", T::kDouble, "0", "logistic k, 1/m; 0 = 4 / truncation_m"},
      {"weight_mode", T::kString, "constant", "constant | structured_light | stereo (§3)"},
      {"constant_weight", T::kDouble, "1", "weight per measurement in constant mode"},
      {"noise_reference_sigma_m", T::kDouble, "0.01", "noise sigma that gets weight 1, metres"},
      {"stereo_disparity_sigma_px", T::kDouble, "0.3", "stereo weight mode: disparity sigma, px"},
      {"stereo_baseline_m", T::kDouble, "0", "stereo weight mode: baseline, metres"},
      {"weight_by_view_angle", T::kBool, "false", "multiply weights by cos(view angle)"},
      {"max_weight", T::kDouble, "10000", "W_max, the cap of the accumulated weight"},
      {"min_depth_m", T::kDouble, "0.1", "depths below are ignored, metres"},
      {"max_depth_m", T::kDouble, "10", "depths above are ignored, metres"},
      {"rls.forgetting", T::kDouble, "1", "RLS alpha in (0, 1]; 1 = no forgetting (§4)"},
      {"rls.min_gain", T::kDouble, "0", "RLS gain floor K_min in [0, 1)"},
      {"rfusion.lambda0", T::kDouble, "1", "RFusion regularisation weight lambda0 (§5)"},
      {"rfusion.reference_weight", T::kDouble, "2",
       "RFusion w_ref of lambda = lambda0 w_ref / (w_ref + W)"},
      {"rfusion.iterations", T::kInt, "4", "RFusion Gauss-Seidel sweeps per frame"},
      {"rfusion.relaxation", T::kDouble, "1.3", "RFusion over-relaxation omega in (0, 2); 1 = GS"},
      {"rfusion.noise_knee_voxels", T::kDouble, "0.25",
       "RFusion: depth noise (voxels) that gets lambda0; lambda scales with noise^2; 0 = off"},
      {"rfusion.max_lambda_scale", T::kDouble, "1",
       "RFusion: upper bound (>= 1) of that noise scale of lambda0"},
      {"rfusion.clamp_epsilon", T::kDouble, "0.001",
       "RFusion: |D| >= 1 - eps counts as clamped (band)"},
      {"filter", T::kString, "none",
       "depth filters before fusion, applied in order: none, or a comma list of sorf (§6), "
       "support (§7), tvr (thesis §6.2), e.g. support,tvr"},
      {"sorf.cube_size_m", T::kDouble, "0.08", "SORF cube edge, metres"},
      {"sorf.active_fraction", T::kDouble, "0.07",
       "SORF: share of expected samples that makes a cube active"},
      {"sorf.min_points", T::kInt, "4", "SORF: least points of an active cube"},
      {"sorf.min_active_neighbours", T::kInt, "9",
       "SORF: active neighbours that keep a potential cube"},
      {"sorf.min_component_points", T::kInt, "100",
       "SORF: connected groups with fewer points are dropped"},
      {"support.min_support_pairs", T::kInt, "41",
       "support filter t_s: least consistent pairs over the 16 paths (§7)"},
      {"support.max_relative_step", T::kDouble, "0.02",
       "support filter: a pair is consistent when |z_a - z_b| <= this * mean depth"},
      {"tvr.tv_weight", T::kDouble, "1", "TVR alpha1 (first order), in units of the noise sigma"},
      {"tvr.tgv_weight", T::kDouble, "2", "TVR alpha0 (second order), in units of the noise sigma"},
      {"tvr.iterations", T::kInt, "50", "TVR primal-dual iterations per frame"},
      {"tvr.inverse_depth_sigma_per_m", T::kDouble, "0",
       "TVR noise sigma of 1/z, 1/m; 0 = estimate per frame"},
      {"tvr.jump_noise_sigmas", T::kDouble, "8",
       "TVR: a step above this many sigma (and above tvr.jump_relative) is not smoothed"},
      {"tvr.jump_relative", T::kDouble, "0.05",
       "TVR: a step above this share of 1/z (and above tvr.jump_noise_sigmas) is not smoothed"},
      {"use_color", T::kBool, "true", "fuse colour when the dataset has it"},
      {"mesh.min_weight", T::kDouble, "0", "voxels with less weight are not meshed"},
      {"frame_stride", T::kInt, "1", "fuse every n-th frame"},
      {"max_frames", T::kInt, "0", "stop after this many frames read; 0 = all"},
  };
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

namespace {

nlohmann::json TimingJson(const TimingSummary& s) {
  return {{"count", s.count},
          {"mean", s.mean_ms},
          {"p50", s.p50_ms},
          {"p95", s.p95_ms},
          {"p99", s.p99_ms}};
}

mapping::IntegratorOptions IntegratorOptionsFrom(const Config& c) {
  mapping::IntegratorOptions o;
  o.truncation = mapping::ParseTruncationKind(c.GetString("truncation"));
  o.logistic_k_per_m = c.GetDouble("logistic_k_per_m");
  o.weight_mode = mapping::ParseWeightMode(c.GetString("weight_mode"));
  o.constant_weight = c.GetDouble("constant_weight");
  o.noise_reference_sigma_m = c.GetDouble("noise_reference_sigma_m");
  o.stereo_disparity_sigma_px = c.GetDouble("stereo_disparity_sigma_px");
  o.stereo_baseline_m = c.GetDouble("stereo_baseline_m");
  o.weight_by_view_angle = c.GetBool("weight_by_view_angle");
  o.max_weight = c.GetDouble("max_weight");
  o.min_depth_m = c.GetDouble("min_depth_m");
  o.max_depth_m = c.GetDouble("max_depth_m");
  o.rls_forgetting = c.GetDouble("rls.forgetting");
  o.rls_min_gain = c.GetDouble("rls.min_gain");
  o.rfusion_lambda0 = c.GetDouble("rfusion.lambda0");
  o.rfusion_reference_weight = c.GetDouble("rfusion.reference_weight");
  o.rfusion_iterations = c.GetInt("rfusion.iterations");
  o.rfusion_relaxation = c.GetDouble("rfusion.relaxation");
  o.rfusion_noise_knee_voxels = c.GetDouble("rfusion.noise_knee_voxels");
  o.rfusion_max_lambda_scale = c.GetDouble("rfusion.max_lambda_scale");
  o.rfusion_clamp_epsilon = c.GetDouble("rfusion.clamp_epsilon");
  return o;
}

}  // namespace

int RunFuse(const FuseArgs& args) {
  Config config(FuseConfigSchema());
  if (args.print_config) {
    std::printf("%s", config.DescribeYaml().c_str());
    return kExitOk;
  }
  if (args.data.empty()) throw InputError(ErrorContext{"--data", 0, ""}, "is required");
  if (args.out.empty()) throw InputError(ErrorContext{"--out", 0, ""}, "is required");
  if (!args.config.empty()) config.LoadFile(args.config);
  for (const std::string& s : args.sets) config.Set(s);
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
  if (config.GetDouble("truncation_m") > 0.0) {
    grid_options.truncation_m = config.GetDouble("truncation_m");
  } else {
    mapping::DepthNoiseEstimateOptions noise_options;
    noise_options.min_depth_m = config.GetDouble("min_depth_m");
    noise_options.max_depth_m = config.GetDouble("max_depth_m");
    first_frame_noise_m =
        info.num_frames > 0
            ? mapping::EstimateDepthNoise(reader->Read(0).depth, noise_options).sigma_m
            : 0.0;
    grid_options.truncation_m =
        mapping::TruncationForNoise(first_frame_noise_m, grid_options.voxel_size_m);
  }
  grid_options.use_color = config.GetBool("use_color") && info.has_color;
  mapping::TsdfGrid grid(grid_options);
  const auto integrator =
      mapping::MakeIntegrator(config.GetString("integrator"), IntegratorOptionsFrom(config));
  // Depth filters, applied in the order given (docs/mapping.md "Depth filters").
  std::optional<mapping::Sorf> sorf;
  std::optional<mapping::SupportFilter> support;
  std::optional<mapping::TvrDenoiser> tvr;
  const std::string filter = config.GetString("filter");
  std::vector<std::string> filters;
  for (std::size_t b = 0; b <= filter.size();) {
    std::size_t e = filter.find(',', b);
    if (e == std::string::npos) e = filter.size();
    std::string name = filter.substr(b, e - b);
    name.erase(0, name.find_first_not_of(" \t"));
    name.erase(name.find_last_not_of(" \t") + 1);
    b = e + 1;
    if (name == "none" && filter.find(',') == std::string::npos) break;
    if (name == "sorf" && !sorf) {
      mapping::SorfOptions so;
      so.cube_size_m = config.GetDouble("sorf.cube_size_m");
      so.active_fraction = config.GetDouble("sorf.active_fraction");
      so.min_points = config.GetInt("sorf.min_points");
      so.min_active_neighbours = config.GetInt("sorf.min_active_neighbours");
      so.min_component_points = config.GetInt("sorf.min_component_points");
      sorf.emplace(so);
    } else if (name == "support" && !support) {
      mapping::SupportFilterOptions so;
      so.min_support_pairs = config.GetInt("support.min_support_pairs");
      so.max_relative_step = config.GetDouble("support.max_relative_step");
      support.emplace(so);
    } else if (name == "tvr" && !tvr) {
      mapping::TvrOptions to;
      to.tv_weight = config.GetDouble("tvr.tv_weight");
      to.tgv_weight = config.GetDouble("tvr.tgv_weight");
      to.iterations = config.GetInt("tvr.iterations");
      to.inverse_depth_sigma_per_m = config.GetDouble("tvr.inverse_depth_sigma_per_m");
      to.jump_noise_sigmas = config.GetDouble("tvr.jump_noise_sigmas");
      to.jump_relative = config.GetDouble("tvr.jump_relative");
      tvr.emplace(to);
    } else {
      throw InputError(ErrorContext{"", 0, "filter"},
                       "unknown or repeated filter '" + name +
                           "' (none, or a comma list of sorf, support, tvr)");
    }
    filters.push_back(name);
  }
  std::map<std::string, std::size_t> removed_by;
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
    if (!filters.empty()) {
      ScopedTimer t(&times, "filter");
      for (const std::string& name : filters) {
        ScopedTimer ft(&times, "filter." + name);
        std::size_t removed = 0;
        if (name == "sorf") {
          removed = sorf->FilterDepth(&frame.depth, info.camera, (*poses)[i].T_w_c);
        } else if (name == "support") {
          removed = support->Filter(&frame.depth);
        } else {
          tvr->Denoise(&frame.depth);
        }
        removed_by[name] += removed;
        pixels_removed += removed;
      }
    }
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
  report["truncation_source"] = first_frame_noise_m < 0.0
                                    ? std::string("config")
                                    : "auto: max(4 voxels, 6 x the first frame's depth noise " +
                                          std::to_string(1e3 * first_frame_noise_m) + " mm)";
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
  report["filter"] = filter;
  report["filter_pixels_removed"] = pixels_removed;
  for (const std::string& name : filters) {
    report["filters"][name] = {{"pixels_removed", removed_by[name]},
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
