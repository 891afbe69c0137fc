// `dualgrid track`: the visual odometry front end alone (issue 5, docs/tracking.md). Writes
// trajectory.kitti.txt, trajectory.tum.txt, tracking.csv (one line per frame) and report.json.

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "app/bench_tracking_command.h"
#include "app/commands.h"
#include "app/config.h"
#include "app/tracker_config.h"
#include "core/error.h"
#include "core/log.h"
#include "core/timing.h"
#include "io/atomic_file.h"
#include "io/dataset_reader.h"
#include "io/json_io.h"
#include "io/trajectory_io.h"
#include "tracking/disparity_offset.h"
#include "tracking/tracker.h"

namespace dg::cli {

namespace {

// One config key bound to a field of TrackerOptions: the schema's defaults are the struct's.
struct Binding {
  std::string key;
  std::string doc;
  double* d = nullptr;
  int* i = nullptr;
  bool* b = nullptr;
};

std::vector<Binding> Bindings(tracking::TrackerOptions* o) {
  auto D = [](std::string k, double* p, std::string doc) {
    return Binding{k, doc, p, nullptr, nullptr};
  };
  auto I = [](std::string k, int* p, std::string doc) {
    return Binding{k, doc, nullptr, p, nullptr};
  };
  auto B = [](std::string k, bool* p, std::string doc) {
    return Binding{k, doc, nullptr, nullptr, p};
  };
  return {
      I("features.max_features", &o->features.max_features, "keypoints kept per image"),
      I("features.pyramid_levels", &o->features.pyramid_levels, "ORB pyramid levels"),
      D("features.pyramid_scale", &o->features.pyramid_scale, "ORB scale between levels"),
      I("features.fast_threshold", &o->features.fast_threshold, "FAST threshold, grey levels"),
      I("features.grid_cell_px", &o->features.grid_cell_px, "bucketing cell edge, pixels"),
      D("features.oversample", &o->features.oversample, "ORB detects this x max_features"),
      B("features.fast_grid", &o->features.fast_grid,
        "FAST per level + bucketing, descriptors of the kept only (false: OpenCV ORB detect)"),
      D("stereo.min_disparity_px", &o->stereo.min_disparity_px, "least disparity, pixels"),
      D("stereo.max_disparity_px", &o->stereo.max_disparity_px, "largest disparity, pixels"),
      D("stereo.max_row_difference_px", &o->stereo.max_row_difference_px,
        "row tolerance of a stereo match at level 0, pixels"),
      I("stereo.max_descriptor_distance", &o->stereo.max_descriptor_distance,
        "max Hamming distance of a stereo match"),
      D("stereo.ratio", &o->stereo.ratio, "stereo best / second-best ratio"),
      I("stereo.refine_window_half_px", &o->stereo.refine_window_half_px,
        "sub-pixel SAD window half size, pixels (0 = off)"),
      I("stereo.refine_search_px", &o->stereo.refine_search_px, "sub-pixel search half range, px"),
      D("stereo.max_depth_m", &o->stereo.max_depth_m, "drop stereo points beyond, m (0 = keep)"),
      D("stereo.disparity_offset_px", &o->stereo.disparity_offset_px,
        "measured minus true disparity of the rig, px: subtracted from every match"),
      I("map.max_unseen_frames", &o->map.max_unseen_frames, "cull landmarks unseen this long"),
      D("map.min_found_ratio", &o->map.min_found_ratio, "cull when found / visible is below"),
      I("map.max_landmarks", &o->map.max_landmarks, "local map size bound"),
      D("ransac.threshold_px", &o->ransac.threshold_px, "P3P RANSAC inlier threshold, pixels"),
      I("ransac.max_iterations", &o->ransac.max_iterations, "P3P RANSAC iterations bound"),
      D("ransac.probability", &o->ransac.probability, "P3P RANSAC success probability"),
      D("refine.huber_delta", &o->refine.huber_delta, "Huber scale on normalised residuals"),
      I("refine.rounds", &o->refine.rounds, "solve / reclassify rounds"),
      I("refine.iterations_per_round", &o->refine.iterations_per_round, "Ceres iterations each"),
      B("refine.compute_covariance", &o->refine.compute_covariance, "pose covariance (Ceres)"),
      D("keyframe.min_tracked_ratio", &o->keyframe.min_tracked_ratio,
        "new keyframe below this share of the last keyframe's inliers"),
      B("keyframe.reference_counts_new", &o->keyframe.reference_counts_new,
        "the ratio's reference also counts the keyframe's new landmarks"),
      I("keyframe.min_tracked", &o->keyframe.min_tracked, "new keyframe below this many inliers"),
      I("keyframe.max_frames", &o->keyframe.max_frames, "new keyframe after this many frames"),
      D("keyframe.max_translation_m", &o->keyframe.max_translation_m,
        "new keyframe after this motion, m (0 = off)"),
      D("keyframe.max_rotation_deg", &o->keyframe.max_rotation_deg,
        "new keyframe after this rotation, deg (0 = off)"),
      D("keyframe.max_translation_depth_ratio", &o->keyframe.max_translation_depth_ratio,
        "new keyframe after moving this share of the median depth (0 = off)"),
      I("keyframe.min_tracked_close", &o->keyframe.min_tracked_close,
        "new keyframe below this many close inliers (stereo; 0 = off)"),
      I("keyframe.min_new_close", &o->keyframe.min_new_close,
        "... when more close stereo points than this are untracked"),
      D("keyframe.close_depth_baselines", &o->keyframe.close_depth_baselines,
        "close = nearer than this many baselines"),
      D("search_radius_px", &o->search_radius_px, "projection search radius, pixels"),
      D("wide_search_factor", &o->wide_search_factor, "radius factor of the retry"),
      I("min_matches", &o->min_matches, "fewer matches: retry wide, then by descriptor"),
      I("match_max_distance", &o->match_max_distance, "max Hamming distance of a temporal match"),
      D("match_ratio", &o->match_ratio, "temporal best / second-best ratio"),
      D("same_point_px", &o->same_point_px,
        "keypoints this close are one corner (ratio test, new landmarks), px (0 = off)"),
      B("no_duplicate_landmarks", &o->no_duplicate_landmarks,
        "no new landmark within same_point_px of a keypoint that has one"),
      D("second_search_radius_px", &o->second_search_radius_px,
        "second search at the refined pose, pixels (0 = off)"),
      D("second_search_ratio", &o->second_search_ratio, "ratio test of the second search"),
      I("second_search_max_distance", &o->second_search_max_distance,
        "max Hamming distance of the second search"),
      I("min_inliers", &o->min_inliers, "fewer inliers: tracking lost"),
      D("sigma_px", &o->sigma_px, "measurement sigma at level 0, pixels"),
      D("max_landmark_depth_baselines", &o->max_landmark_depth_baselines,
        "new landmarks up to this depth, in baselines"),
      B("update_landmarks", &o->update_landmarks, "average keyframe stereo into landmarks"),
      B("landmarks_every_frame", &o->landmarks_every_frame,
        "new landmarks from every frame's stereo, not only at keyframes"),
      D("rgbd_min_depth_m", &o->rgbd_min_depth_m, "RGB-D least depth, m"),
      D("rgbd_max_depth_m", &o->rgbd_max_depth_m, "RGB-D largest depth, m"),
      D("rgbd_virtual_baseline_m", &o->rgbd_virtual_baseline_m, "RGB-D virtual baseline, m"),
  };
}

std::string FormatDouble(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::vector<ConfigKey> TrackConfigSchema() {
  std::vector<ConfigKey> schema = TrackerConfigSchema("");
  schema.push_back({"max_frames", ConfigType::kInt, "0", "stop after this many frames; 0 = all"});
  return schema;
}

}  // namespace

std::vector<ConfigKey> TrackerConfigSchema(const std::string& prefix) {
  tracking::TrackerOptions defaults;
  std::vector<ConfigKey> schema;
  for (const Binding& b : Bindings(&defaults)) {
    const std::string key = prefix + b.key;
    if (b.d) schema.push_back({key, ConfigType::kDouble, FormatDouble(*b.d), b.doc});
    if (b.i) schema.push_back({key, ConfigType::kInt, std::to_string(*b.i), b.doc});
    if (b.b) schema.push_back({key, ConfigType::kBool, *b.b ? "true" : "false", b.doc});
  }
  return schema;
}

tracking::TrackerOptions TrackerOptionsFrom(const Config& c, const std::string& prefix) {
  tracking::TrackerOptions o;
  for (const Binding& b : Bindings(&o)) {
    const std::string key = prefix + b.key;
    if (b.d) *b.d = c.GetDouble(key);
    if (b.i) *b.i = c.GetInt(key);
    if (b.b) *b.b = c.GetBool(key);
  }
  return o;
}

tracking::TrackerOptions LoadTrackerOptions(const std::string& config_file,
                                            const std::vector<std::string>& sets,
                                            std::map<std::string, std::string>* values) {
  Config config(TrackConfigSchema());
  config.Load(config_file, sets);
  if (values) *values = config.Values();
  return TrackerOptionsFrom(config, "");
}

void AddTrackCommand(CLI::App* app, TrackArgs* args) {
  CLI::App* sub =
      app->add_subcommand("track",
                          "Run the visual odometry front end alone on a stereo or RGB-D dataset "
                          "(docs/tracking.md)");
  sub->add_option("--data", args->data, "Dataset folder (KITTI stereo, TUM / 7-Scenes RGB-D)");
  sub->add_option("--out", args->out,
                  "Output folder (trajectory.kitti.txt, trajectory.tum.txt, report.json)");
  sub->add_option("--config", args->config, "YAML config (keys: --print-config)");
  sub->add_option("--set", args->sets, "Override a config key: key=value (repeatable)");
  sub->add_option("--format", args->format, "Dataset layout (default: detect)");
  sub->add_option("--camera-preset", args->camera_preset, "Intrinsics preset for TUM/ICL");
  sub->add_option("--max-frames", args->max_frames, "Track at most this many frames (0 = all)");
  sub->add_flag("--print-config", args->print_config,
                "Print every config key with its default and meaning (YAML), then exit");
  args->command = sub;
}

int RunTrack(const TrackArgs& args) {
  Config config(TrackConfigSchema());
  if (args.print_config) {
    std::printf("%s", config.DescribeYaml().c_str());
    return kExitOk;
  }
  if (args.data.empty()) throw InputError(ErrorContext{"--data", 0, ""}, "is required");
  if (args.out.empty()) throw InputError(ErrorContext{"--out", 0, ""}, "is required");
  config.Load(args.config, args.sets);
  if (args.max_frames > 0) config.Set("max_frames=" + std::to_string(args.max_frames));
  const tracking::TrackerOptions options = TrackerOptionsFrom(config, "");
  const int max_frames = config.GetInt("max_frames");
  if (max_frames < 0) throw InputError(ErrorContext{"", 0, "max_frames"}, "must be >= 0");

  DatasetOptions dataset_options;
  dataset_options.camera_preset = args.camera_preset;
  dataset_options.load_color = false;
  std::optional<DatasetType> type;
  if (!args.format.empty()) type = ParseDatasetType(args.format);
  const auto reader = OpenDataset(args.data, dataset_options, type);
  const DatasetInfo& info = reader->Info();
  if (!info.stereo && !info.has_depth) {
    throw InputError(args.data, "the dataset has neither stereo pairs nor depth; track needs one");
  }
  tracking::Tracker tracker(options, info.camera, info.stereo);
  EnsureDirectory(args.out);

  const std::size_t total =
      max_frames > 0 ? std::min<std::size_t>(info.num_frames, static_cast<std::size_t>(max_frames))
                     : info.num_frames;
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  StageTimes read_times;
  Trajectory trajectory;
  std::size_t frames_read = 0, frames_tracked = 0, frames_lost = 0, observations = 0;
  std::vector<double> sigma_t_m;  // sqrt of the covariance trace, translation part
  // Stereo tracks and the dataset's poses, for the disparity offset check against the poses.
  std::unordered_map<std::int64_t, std::vector<tracking::TrackObservation>> tracks;
  std::vector<Pose> supplied_poses;
  bool all_posed = info.stereo.has_value();
  std::string csv = "frame,t_s,status,keyframe,features,stereo,matches,inliers,ransac,sigma_t_m\n";
  const auto start = std::chrono::steady_clock::now();
  auto last_print = start;
  for (std::size_t i = 0; i < total; ++i) {
    Frame frame;
    {
      ScopedTimer t(&read_times, "read");
      frame = reader->Read(i);
    }
    ++frames_read;
    const tracking::TrackingResult r = tracker.Track(frame);
    if (r.status == tracking::TrackingStatus::kLost) {
      ++frames_lost;
    } else {
      ++frames_tracked;
    }
    observations += r.observations.size();
    trajectory.Add(frame.t_ns, r.T_w_c);
    all_posed = all_posed && frame.T_w_c.has_value();
    if (all_posed) {
      supplied_poses.push_back(*frame.T_w_c);
      const auto fi = static_cast<std::int64_t>(i);
      for (const tracking::Observation& o : r.observations)
        tracks[o.landmark.value()].push_back({fi, o.u, o.v, o.u_right});
      // The observation that created each new landmark (its stereo point in the keyframe).
      std::unordered_set<std::int64_t> created;
      for (const tracking::NewLandmark& n : r.new_landmarks) created.insert(n.id.value());
      const tracking::KeyframeFeatures& kf = r.keyframe_features;
      const double fb = info.camera.fx * info.stereo->baseline_m;
      for (std::size_t k = 0; r.is_keyframe && k < kf.landmarks.size(); ++k) {
        if (!kf.landmarks[k].valid() || !created.count(kf.landmarks[k].value())) continue;
        if (!std::isfinite(kf.points_c[k].z())) continue;
        const cv::Point2f& pt = kf.keypoints[k].pt;
        tracks[kf.landmarks[k].value()].push_back({fi, pt.x, pt.y, pt.x - fb / kf.points_c[k].z()});
      }
    }
    double st = NAN;
    if (r.covariance_ok) {
      st = std::sqrt(r.covariance.bottomRightCorner<3, 3>().trace());
      sigma_t_m.push_back(st);
    }
    char line[256];
    std::snprintf(line, sizeof line, "%zu,%.9f,%s,%d,%d,%d,%d,%d,%d,%.6g\n", i,
                  NsToSeconds(frame.t_ns), tracking::TrackingStatusName(r.status),
                  r.is_keyframe ? 1 : 0, r.features, r.stereo_matches, r.matches, r.inliers,
                  r.ransac_ok ? 1 : 0, st);
    csv += line;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_print > std::chrono::milliseconds(tty ? 250 : 10000) || i + 1 == total) {
      last_print = now;
      const double s = std::chrono::duration<double>(now - start).count();
      const double fps = frames_read / std::max(s, 1e-9);
      if (tty) {
        std::fprintf(stderr, "\rtrack: %zu/%zu frames  %.1f frames/s  %zu lost  %zu keyframes   ",
                     frames_read, total, fps, frames_lost, tracker.keyframes());
      } else {
        Log().info("track: {}/{} frames, {:.1f} frames/s, {} lost", frames_read, total, fps,
                   frames_lost);
      }
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  WriteTrajectory(args.out + "/trajectory.kitti.txt", trajectory, TrajectoryFormat::kKitti);
  WriteTrajectory(args.out + "/trajectory.tum.txt", trajectory, TrajectoryFormat::kTum);
  WriteFileAtomically(args.out + "/tracking.csv", [&](std::ostream& os) { os << csv; });

  const StageTimes& times = tracker.times();
  std::sort(sigma_t_m.begin(), sigma_t_m.end());
  nlohmann::json report;
  report["dataset"] = {
      {"path", info.path}, {"type", DatasetTypeName(info.type)}, {"frames", info.num_frames}};
  report["resolution"] = {{"width", info.camera.width}, {"height", info.camera.height}};
  report["mode"] = info.stereo ? "stereo" : "rgbd";
  report["frames_read"] = frames_read;
  report["frames_tracked"] = frames_tracked;
  report["frames_lost"] = frames_lost;
  report["keyframes"] = tracker.keyframes();
  report["landmarks"] = tracker.landmarks_created();
  report["landmarks_in_local_map"] = tracker.map().size();
  report["observations"] = observations;
  report["trajectory_length_m"] = trajectory.LengthM();
  report["covariance_sigma_t_m_p50"] =
      sigma_t_m.empty() ? nlohmann::json(nullptr) : nlohmann::json(sigma_t_m[sigma_t_m.size() / 2]);
  nlohmann::json timing;
  for (const char* stage : {"features", "stereo", "match", "pose", "total"})
    timing[stage] = TimingJson(times.Summary(stage));
  timing["read"] = TimingJson(read_times.Summary("read"));
  report["timing_ms"] = timing;
  const double mean_total = times.Summary("total").mean_ms;
  report["tracking_frames_per_s"] = mean_total > 0.0 ? 1000.0 / mean_total : 0.0;
  report["wall_s"] = wall_s;
  report["peak_rss_mb"] = PeakRssMb();
  report["notes"] = {
      "timing_ms.total is Tracker::Track alone (reading the images is timing_ms.read)",
      "poses are T_w_c with the world = the first tracked camera (identity)",
      "landmarks counts every landmark created; landmarks_in_local_map those left at the end"};
  if (all_posed && !supplied_poses.empty()) {
    // The rig's disparity offset measured against the dataset's poses (docs/tracking.md
    // "Far-field stereo"): what to add to stereo.disparity_offset_px.
    const tracking::DisparityOffsetEstimate e = tracking::EstimateDisparityOffset(
        tracks, supplied_poses,
        {info.camera.fx, info.camera.fy, info.camera.cx, info.camera.cy, info.stereo->baseline_m},
        tracking::DisparityOffsetOptions{});
    const double applied = options.stereo.disparity_offset_px;
    report["disparity_offset_vs_poses"] = {
        {"ok", e.ok},
        {"residual_px", e.offset_px},
        {"applied_px", applied},
        {"suggested_disparity_offset_px", applied + e.offset_px},
        {"line_residual_px", e.line_offset_px},
        {"line_slope", e.line_slope},
        {"tracks", e.tracks},
        {"samples", e.samples},
        {"disparity_px_p10_p50_p90", {e.disparity_p10_px, e.disparity_p50_px, e.disparity_p90_px}}};
    if (e.ok) {
      std::printf(
          "track: disparity offset against the dataset's poses: measured - predicted %+.3f px "
          "(line: slope %.4f, offset %+.3f px; %zu samples of %zu tracks); "
          "stereo.disparity_offset_px=%.3f would remove it\n",
          e.offset_px, e.line_slope, e.line_offset_px, e.samples, e.tracks, applied + e.offset_px);
    }
  }
  report["config"] = config.Values();
  WriteJson(args.out + "/report.json", report);

  const TimingSummary tot = times.Summary("total");
  std::printf("track: %zu frames read, %zu tracked, %zu lost, %zu keyframes, %lld landmarks\n",
              frames_read, frames_tracked, frames_lost, tracker.keyframes(),
              static_cast<long long>(tracker.landmarks_created()));
  std::printf("track: %.1f ms/frame (p50 %.1f, p95 %.1f) = %.1f frames/s, %.1f m travelled\n",
              tot.mean_ms, tot.p50_ms, tot.p95_ms, mean_total > 0 ? 1000.0 / mean_total : 0.0,
              trajectory.LengthM());
  std::printf(
      "track: written %s/trajectory.kitti.txt, trajectory.tum.txt, tracking.csv, "
      "report.json\n",
      args.out.c_str());
  return frames_lost == frames_read ? kExitFailure : kExitOk;
}

}  // namespace dg::cli
