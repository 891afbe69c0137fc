// `dualgrid bench tracking` (issue 5): Tracker::Track on one thread (TBB and OpenCV limited to
// one) on the real KITTI excerpt and on a synthetic street rendered on the fly (io/synth, KITTI
// intrinsics, 1241x376, image noise 2), per-stage medians, frames/s, keyframes and accuracy
// against ground truth; then the dense stereo cost (tracking/dense_stereo) at full and half
// resolution. Wall-clock stage times on a shared machine are inflated by other processes, so the
// thread CPU time of Track is reported beside them (and the load average).

#include "app/bench_tracking_command.h"

#include <tbb/global_control.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <optional>
#include <string>
#include <vector>

#include "app/commands.h"
#include "core/error.h"
#include "core/timing.h"
#include "eval/trajectory_eval.h"
#include "io/dataset_reader.h"
#include "io/json_io.h"
#include "io/synth/generator.h"
#include "tracking/dense_stereo.h"
#include "tracking/tracker.h"

namespace dg::cli {

void AddBenchTrackingCommand(CLI::App* app, BenchTrackingArgs* args) {
  CLI::App* bench = app->get_subcommand("bench");  // the parent of app/bench_command.cc
  CLI::App* sub = bench->add_subcommand(
      "tracking",
      "Tracker on one thread: per-stage medians, frames/s, keyframes, ATE/RPE on KITTI and a "
      "synthetic street; dense stereo cost (docs/benchmarks.md)");
  sub->add_option("--data", args->data, "KITTI stereo folder (skipped when absent; none = skip)")
      ->capture_default_str();
  sub->add_option("--kitti-frames", args->kitti_frames, "KITTI frames tracked (0 = all)")
      ->capture_default_str();
  sub->add_option("--synthetic-frames", args->synthetic_frames,
                  "Synthetic street frames tracked, 1241x376 (0 = none)")
      ->capture_default_str();
  sub->add_option("--dense-frames", args->dense_frames, "Frames timed for dense stereo (0 = none)")
      ->capture_default_str();
  sub->add_option("--dense-max-disparity", args->dense_max_disparity_px,
                  "Dense stereo disparity range at full resolution, pixels")
      ->capture_default_str();
  sub->add_option("--config", args->config, "Tracker YAML config (keys: track --print-config)");
  sub->add_option("--set", args->sets, "Override a tracker key: key=value (repeatable)");
  sub->add_option("--work-dir", args->work_dir,
                  "Folder for the rendered synthetic street (kept); default: a removed temp dir");
  sub->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->command = sub;
}

namespace {

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

nlohmann::json OptionalJson(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

// Runs the tracker over the first `frames` frames of `reader` on one thread.
nlohmann::json BenchSequence(const std::string& name, const DatasetReader& reader,
                             std::size_t frames, const tracking::TrackerOptions& options) {
  const DatasetInfo& info = reader.Info();
  tracking::Tracker tracker(options, info.camera, info.stereo);
  std::vector<double> cpu_ms;
  Trajectory estimate;
  std::size_t lost = 0;
  for (std::size_t i = 0; i < frames; ++i) {
    const Frame frame = reader.Read(i);
    const double cpu0 = ThreadCpuMs();
    const tracking::TrackingResult r = tracker.Track(frame);
    cpu_ms.push_back(ThreadCpuMs() - cpu0);
    lost += r.status == tracking::TrackingStatus::kLost;
    estimate.Add(frame.t_ns, r.T_w_c);
  }
  const StageTimes& times = tracker.times();
  nlohmann::json stages;
  for (const char* stage : {"features", "stereo", "match", "pose", "total"})
    stages[stage] = times.Summary(stage).p50_ms;
  const double total_p50 = times.Summary("total").p50_ms;
  const double cpu_p50 = Median(cpu_ms);
  nlohmann::json j = {{"name", name},
                      {"path", info.path},
                      {"width", info.camera.width},
                      {"height", info.camera.height},
                      {"frames", frames},
                      {"lost", lost},
                      {"keyframes", tracker.keyframes()},
                      {"landmarks", tracker.landmarks_created()},
                      {"median_ms", stages},
                      {"mean_total_ms", times.Summary("total").mean_ms},
                      {"p95_total_ms", times.Summary("total").p95_ms},
                      {"median_cpu_ms", cpu_p50},
                      {"frames_per_s", total_p50 > 0 ? 1000.0 / total_p50 : 0.0},
                      {"frames_per_s_cpu", cpu_p50 > 0 ? 1000.0 / cpu_p50 : 0.0}};
  std::printf(
      "bench tracking: %s %dx%d, %zu frames, 1 thread: median ms features %.1f, stereo %.1f, "
      "match %.1f, pose %.1f, total %.1f (thread CPU %.1f) = %.1f frames/s (%.1f by CPU)\n",
      name.c_str(), info.camera.width, info.camera.height, frames, stages["features"].get<double>(),
      stages["stereo"].get<double>(), stages["match"].get<double>(), stages["pose"].get<double>(),
      total_p50, cpu_p50, j["frames_per_s"].get<double>(), j["frames_per_s_cpu"].get<double>());
  const std::optional<Trajectory> poses = reader.Poses();
  if (poses && poses->size() >= frames && frames >= 2) {
    Trajectory gt;
    for (std::size_t i = 0; i < frames; ++i) gt.Add((*poses)[i].t_ns, (*poses)[i].T_w_c);
    const eval::TrajectoryErrors e = eval::EvaluateTrajectory(
        eval::AssociateByIndex(gt, estimate, false), eval::Alignment::kSe3);
    j["accuracy"] = {{"ate_rmse_m", e.ate_rmse_m},
                     {"rpe_trans_m", e.rpe_trans_m},
                     {"rpe_rot_deg", e.rpe_rot_deg},
                     {"rpe_trans_pct", 100.0 * e.rpe_trans_per_m},
                     {"t_rel_pct", OptionalJson(e.t_rel_pct)},
                     {"r_rel_deg_per_100m", OptionalJson(e.r_rel_deg_per_100m)},
                     {"gt_length_m", e.gt_length_m}};
    std::printf(
        "bench tracking: %s: %zu lost, %zu keyframes; ATE %.3f m, RPE %.2f %% of distance, "
        "%.3f deg/frame over %.1f m\n",
        name.c_str(), lost, tracker.keyframes(), e.ate_rmse_m, 100.0 * e.rpe_trans_per_m,
        e.rpe_rot_deg, e.gt_length_m);
  } else {
    std::printf("bench tracking: %s: %zu lost, %zu keyframes (no ground truth)\n", name.c_str(),
                lost, tracker.keyframes());
  }
  return j;
}

// Dense stereo (SGBM + left-right check + speckles) on the first `frames` pairs, at full and half
// resolution.
nlohmann::json BenchDense(const std::string& name, const DatasetReader& reader, std::size_t frames,
                          int max_disparity_px) {
  nlohmann::json out = nlohmann::json::array();
  std::vector<Frame> pairs;
  for (std::size_t i = 0; i < frames; ++i) pairs.push_back(reader.Read(i));
  for (int downscale : {1, 2}) {
    tracking::DenseStereoOptions o;
    o.max_disparity_px = max_disparity_px;
    o.downscale = downscale;
    std::vector<double> ms;
    double density = 0.0;
    for (const Frame& f : pairs) {
      const auto start = std::chrono::steady_clock::now();
      const cv::Mat d = tracking::ComputeDisparity(f.gray, f.gray_right, o);
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
      const cv::Mat valid = d == d;  // NaN != NaN
      density += static_cast<double>(cv::countNonZero(valid)) / d.total();
    }
    density /= static_cast<double>(pairs.size());
    const int w = pairs[0].gray.cols / downscale, h = pairs[0].gray.rows / downscale;
    const double med = Median(ms);
    std::printf(
        "bench tracking: dense stereo %s at %dx%d (1/%d), disparities 0..%d px full resolution: "
        "median %.1f ms = %.2f frames/s, density %.2f\n",
        name.c_str(), w, h, downscale, max_disparity_px, med, 1000.0 / med, density);
    out.push_back({{"sequence", name},
                   {"downscale", downscale},
                   {"width", w},
                   {"height", h},
                   {"max_disparity_px", max_disparity_px},
                   {"frames", pairs.size()},
                   {"median_ms", med},
                   {"frames_per_s", 1000.0 / med},
                   {"density", density}});
  }
  return out;
}

}  // namespace

int RunBenchTracking(const BenchTrackingArgs& args) {
  if (args.kitti_frames < 0)
    throw InputError(ErrorContext{"--kitti-frames", 0, ""}, "must be >= 0");
  if (args.synthetic_frames < 0 || args.synthetic_frames == 1)
    throw InputError(ErrorContext{"--synthetic-frames", 0, ""}, "must be 0 or >= 2");
  if (args.dense_frames < 0)
    throw InputError(ErrorContext{"--dense-frames", 0, ""}, "must be >= 0");
  if (args.dense_max_disparity_px < 16)
    throw InputError(ErrorContext{"--dense-max-disparity", 0, ""}, "must be >= 16");
  std::map<std::string, std::string> config_values;
  const tracking::TrackerOptions options =
      LoadTrackerOptions(args.config, args.sets, &config_values);
  nlohmann::json j;
  j["load_average_start"] = LoadAverages();
  j["threads"] = 1;
  j["target_frames_per_s"] = 30;
  j["config"] = config_values;
  nlohmann::json sequences = nlohmann::json::array(), dense = nlohmann::json::array();

  // Readers of the sequences to run (the synthetic street is rendered first, on every core).
  std::vector<std::pair<std::string, std::unique_ptr<DatasetReader>>> readers;
  std::vector<std::size_t> counts;
  DatasetOptions dataset_options;
  dataset_options.load_color = false;
  if (args.data != "none") {
    if (std::filesystem::exists(args.data)) {
      auto reader = OpenDataset(args.data, dataset_options, DatasetType::kKitti);
      if (!reader->Info().stereo) throw InputError(args.data, "not a stereo dataset");
      const std::size_t n = args.kitti_frames > 0
                                ? std::min<std::size_t>(reader->Size(), args.kitti_frames)
                                : reader->Size();
      readers.emplace_back(std::filesystem::path(args.data).filename().string(), std::move(reader));
      counts.push_back(n);
    } else {
      std::printf("bench tracking: %s not found, KITTI skipped\n", args.data.c_str());
      j["kitti_skipped"] = args.data;
    }
  }
  std::filesystem::path synth_dir;
  bool remove_synth_dir = false;
  if (args.synthetic_frames > 0) {
    if (args.work_dir.empty()) {
      synth_dir = std::filesystem::temp_directory_path() /
                  ("dg_bench_tracking_" + std::to_string(::getpid()));
      remove_synth_dir = true;
    } else {
      synth_dir = args.work_dir;
    }
    synth::SynthOptions so;
    so.scene = synth::SceneKind::kStreet;
    so.trajectory = "walk";
    // The street ends with the path: the last views look into the void, so render 15 more.
    so.frames = args.synthetic_frames + 15;
    so.format = synth::OutputFormat::kKitti;
    so.image_noise_sigma = 2.0;
    so.write_mesh = false;
    so.out_dir = synth_dir.string();
    const auto start = std::chrono::steady_clock::now();
    synth::GenerateSequence(so);
    std::printf("bench tracking: rendered the synthetic street (%d frames) in %.1f s\n", so.frames,
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    readers.emplace_back("synthetic-street", OpenDataset(so.out_dir, dataset_options));
    counts.push_back(static_cast<std::size_t>(args.synthetic_frames));
  }
  struct RemoveDir {
    std::filesystem::path dir;
    ~RemoveDir() {
      std::error_code ec;
      if (!dir.empty()) std::filesystem::remove_all(dir, ec);
    }
  } cleanup{remove_synth_dir ? synth_dir : std::filesystem::path()};

  {
    // One core: TBB and OpenCV's own parallel loops limited to one thread.
    tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
    const int cv_threads = cv::getNumThreads();
    cv::setNumThreads(1);
    for (std::size_t k = 0; k < readers.size(); ++k)
      sequences.push_back(BenchSequence(readers[k].first, *readers[k].second, counts[k], options));
    if (args.dense_frames > 0 && !readers.empty()) {
      const std::size_t n =
          std::min<std::size_t>(static_cast<std::size_t>(args.dense_frames), counts[0]);
      dense = BenchDense(readers[0].first, *readers[0].second, n, args.dense_max_disparity_px);
    }
    cv::setNumThreads(cv_threads);
  }
  j["sequences"] = sequences;
  j["dense_stereo"] = dense;
  j["load_average_end"] = LoadAverages();
  j["peak_rss_mb"] = PeakRssMb();
  j["notes"] = {
      "median_ms are wall clock per frame of Tracker::Track (reading images excluded); "
      "median_cpu_ms is the thread CPU time of the same call (robust to other processes)",
      "frames_per_s = 1000 / median total; frames_per_s_cpu = 1000 / median CPU",
      "dense stereo: StereoSGBM + left-right check + speckle filter, one thread"};
  const std::vector<double> load = LoadAverages();
  std::printf("bench tracking: load average %.2f at the end (2 cores; > 1 inflates wall times)\n",
              load[0]);
  if (!args.out.empty()) {
    WriteJson(args.out, j);
    std::printf("bench tracking: wrote %s\n", args.out.c_str());
  }
  return kExitOk;
}

}  // namespace dg::cli
