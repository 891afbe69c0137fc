// `dualgrid bench filters`: the depth filters on identical labelled synthetic frames (issue 4):
// SORF (ALGORITHMS.md §6) against the support filter (§7) for outliers, and TVR (thesis §6.2)
// for noise. Timings are wall clock on a shared machine, so the thread's CPU time is given too:
// quote medians and compare within one run.

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "app/commands.h"
#include "app/mapping_setup.h"
#include "core/error.h"
#include "io/json_io.h"
#include "io/synth/noise.h"
#include "io/synth/renderer.h"
#include "io/synth/scene.h"
#include "io/synth/trajectories.h"
#include "mapping/sorf.h"
#include "mapping/support_filter.h"
#include "mapping/tvr_filter.h"

namespace dg::cli {

void AddBenchFiltersCommand(CLI::App* app, BenchFiltersArgs* args) {
  CLI::App* bench = app->get_subcommand("bench");  // the parent of app/bench_command.cc
  CLI::App* sub = bench->add_subcommand(
      "filters",
      "Depth filters on the same labelled frames: SORF vs support filter (time per 640x480 "
      "frame, outlier recall, inlier loss) and TVR (RMS depth error before/after)");
  sub->add_option("--frames", args->frames, "Frames of the synthetic room orbit")
      ->capture_default_str();
  sub->add_option("--outliers", args->outlier_rate, "Sparse + cluster outlier share")
      ->capture_default_str();
  sub->add_option("--noise", args->noise, "Depth noise: none | kinect | stereo")
      ->capture_default_str();
  sub->add_option("--tvr-iterations", args->tvr_iterations, "TVR primal-dual iterations")
      ->capture_default_str();
  sub->add_option("--tvr-tv-weight", args->tvr_tv_weight, "TVR alpha1 (noise units)")
      ->capture_default_str();
  sub->add_option("--tvr-tgv-weight", args->tvr_tgv_weight, "TVR alpha0 (noise units)")
      ->capture_default_str();
  sub->add_option("--set", args->sets,
                  "Override a mapping key of the filters: key=value (repeatable), e.g. "
                  "sorf.active_fraction=0.04");
  sub->add_option("--out", args->out, "Write the figures as JSON to this file");
  args->command = sub;
}

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

// Wall and CPU time of one call, milliseconds.
template <typename F>
std::pair<double, double> Time(F&& f) {
  const double cpu = ThreadCpuMs();
  const auto start = std::chrono::steady_clock::now();
  f();
  return {
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count(),
      ThreadCpuMs() - cpu};
}

struct OutlierScore : synth::OutlierRemovalScore {
  std::vector<double> wall_ms, cpu_ms;
};

// RMS of (a - truth) over pixels valid in both, split into pixels next to a jump of the truth
// (> 10 cm to a 4-neighbour) and the rest.
struct RmsSplit {
  double sum[2] = {0, 0};
  std::size_t n[2] = {0, 0};
  void Add(const cv::Mat& a, const cv::Mat& truth) {
    for (int v = 0; v < a.rows; ++v) {
      for (int u = 0; u < a.cols; ++u) {
        const float x = a.at<float>(v, u), t = truth.at<float>(v, u);
        if (!std::isfinite(x) || !std::isfinite(t)) continue;
        bool edge = false;
        for (const auto& [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
          const int uu = u + du, vv = v + dv;
          if (uu < 0 || vv < 0 || uu >= a.cols || vv >= a.rows) continue;
          const float tn = truth.at<float>(vv, uu);
          edge |= !std::isfinite(tn) || std::abs(tn - t) > 0.1f;
        }
        sum[edge] += (x - t) * (x - t);
        ++n[edge];
      }
    }
  }
  double Rms(int edge) const { return n[edge] ? std::sqrt(sum[edge] / n[edge]) : 0.0; }
  double All() const { return n[0] + n[1] ? std::sqrt((sum[0] + sum[1]) / (n[0] + n[1])) : 0.0; }
};

}  // namespace

int RunBenchFilters(const BenchFiltersArgs& args) {
  if (args.frames < 1) throw InputError(ErrorContext{"--frames", 0, ""}, "must be positive");
  synth::DepthNoiseOptions noise;
  if (args.noise == "kinect") {
    noise.model = synth::DepthNoise::kKinect;
  } else if (args.noise == "stereo") {
    noise.model = synth::DepthNoise::kStereo;
  } else if (args.noise != "none") {
    throw InputError(ErrorContext{"--noise", 0, ""},
                     "unknown noise '" + args.noise + "' (none | kinect | stereo)");
  }
  const synth::Scene scene = synth::BuildRoom(1);
  const Camera camera{525, 525, 319.5, 239.5, 640, 480};
  const Trajectory traj = synth::MakeTrajectory(synth::SceneKind::kRoom,
                                                synth::TrajectoryKind::kOrbit, args.frames, 30.0);
  const pipeline::DepthFilterOptions filter_options =
      pipeline::DepthFilterOptionsFrom(pipeline::MappingConfigFromSets(args.sets));
  mapping::Sorf sorf(filter_options.sorf);
  mapping::SupportFilter support(filter_options.support);
  mapping::TvrOptions tvr_options;
  tvr_options.iterations = args.tvr_iterations;
  tvr_options.tv_weight = args.tvr_tv_weight;
  tvr_options.tgv_weight = args.tvr_tgv_weight;
  mapping::TvrDenoiser tvr(tvr_options);
  synth::OutlierOptions outliers;
  outliers.rate = args.outlier_rate;
  outliers.flying_pixel_probability = 0.0;  // flying pixels sit on surfaces: as in bench sorf
  std::mt19937_64 rng(3);
  OutlierScore score[2];  // SORF, support
  std::vector<double> tvr_wall, tvr_cpu, sigma;
  RmsSplit before, after;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    synth::RenderedView view = synth::Render(scene, camera, traj[i].T_w_c);
    const cv::Mat truth = view.depth.clone();
    synth::ApplyDepthNoise(noise, camera, view.cos_incidence, &rng, &view.depth);
    // TVR on the noisy frame without outliers: error against the rendered truth.
    cv::Mat denoised = view.depth.clone();
    mapping::TvrResult r;
    const auto [tw, tc] = Time([&] { r = tvr.Denoise(&denoised); });
    tvr_wall.push_back(tw);
    tvr_cpu.push_back(tc);
    sigma.push_back(r.sigma_per_m);
    before.Add(view.depth, truth);
    after.Add(denoised, truth);
    // Outlier filters on the same noisy frame with labelled outliers.
    cv::Mat depth = view.depth.clone();
    const cv::Mat labels = synth::InjectOutliers(outliers, &rng, &depth);
    for (int f = 0; f < 2; ++f) {
      cv::Mat filtered = depth.clone();
      const auto [w, c] = Time([&] {
        if (f == 0) {
          sorf.FilterDepth(&filtered, camera, traj[i].T_w_c);
        } else {
          support.Filter(&filtered);
        }
      });
      score[f].wall_ms.push_back(w);
      score[f].cpu_ms.push_back(c);
      score[f].Add(depth, filtered, labels);
    }
  }
  nlohmann::json j;
  j["frames"] = traj.size();
  j["noise"] = args.noise;
  j["outlier_rate"] = args.outlier_rate;
  const char* names[2] = {"sorf", "support"};
  for (int f = 0; f < 2; ++f) {
    const OutlierScore& s = score[f];
    std::printf(
        "bench filters: %-7s 640x480, %zu frames (%s noise, %.1f %% outliers), one thread: median "
        "%.2f ms wall, %.2f ms CPU; outlier recall %.4f (sparse %.4f, clusters %.4f), inlier "
        "loss %.5f\n",
        names[f], traj.size(), args.noise.c_str(), 100.0 * args.outlier_rate, Median(s.wall_ms),
        Median(s.cpu_ms), s.Recall(), s.Recall(synth::kSparseOutlier), s.Recall(synth::kCluster),
        s.InlierLoss());
    j[names[f]] = {{"median_wall_ms", Median(s.wall_ms)},
                   {"median_cpu_ms", Median(s.cpu_ms)},
                   {"outlier_recall", s.Recall()},
                   {"sparse_recall", s.Recall(synth::kSparseOutlier)},
                   {"cluster_recall", s.Recall(synth::kCluster)},
                   {"inlier_loss", s.InlierLoss()}};
  }
  std::printf(
      "bench filters: tvr     640x480, %zu frames (%s noise), %d iterations, one thread: median "
      "%.1f ms wall, %.1f ms CPU; RMS depth error %.2f -> %.2f mm (%.2fx); away from jumps %.2f "
      "-> %.2f mm (%.2fx); at jumps %.2f -> %.2f mm; sigma_rho %.4f /m\n",
      traj.size(), args.noise.c_str(), tvr_options.iterations, Median(tvr_wall), Median(tvr_cpu),
      1e3 * before.All(), 1e3 * after.All(), before.All() / std::max(after.All(), 1e-12),
      1e3 * before.Rms(0), 1e3 * after.Rms(0), before.Rms(0) / std::max(after.Rms(0), 1e-12),
      1e3 * before.Rms(1), 1e3 * after.Rms(1), Median(sigma));
  j["tvr"] = {{"iterations", tvr_options.iterations}, {"median_wall_ms", Median(tvr_wall)},
              {"median_cpu_ms", Median(tvr_cpu)},     {"rms_before_m", before.All()},
              {"rms_after_m", after.All()},           {"rms_smooth_before_m", before.Rms(0)},
              {"rms_smooth_after_m", after.Rms(0)},   {"rms_jumps_before_m", before.Rms(1)},
              {"rms_jumps_after_m", after.Rms(1)},    {"median_sigma_per_m", Median(sigma)}};
  if (!args.out.empty()) WriteJson(args.out, j);
  return kExitOk;
}

}  // namespace dg::cli
