// Far-field stereo (docs/tracking.md "Far-field stereo"): with most points a few pixels of
// disparity away the tracker must not over- or under-estimate the motion. DG_FAR_DUMP=DIR runs
// the tracker over DG_FAR_SEQUENCE (KITTI layout with poses.txt) and writes every inlier
// observation and stereo point for the offline analysis of the disparity errors.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "io/dataset_reader.h"
#include "tests/support/test_support.h"
#include "tracking/tracker.h"
#include "tracking/stereo_matcher.h"

namespace dg::tracking {
namespace {

TEST(TrackerFarField, DumpObservations) {
  const char* seq = std::getenv("DG_FAR_SEQUENCE");
  const char* dump = std::getenv("DG_FAR_DUMP");
  if (seq == nullptr || dump == nullptr) GTEST_SKIP() << "DG_FAR_SEQUENCE / DG_FAR_DUMP not set";
  const auto reader = OpenDataset(seq, DatasetOptions{}, std::nullopt);
  TrackerOptions options;
  if (const char* h = std::getenv("DG_FAR_REFINE_HALF"))
    options.stereo.refine_window_half_px = std::atoi(h);
  Tracker tracker(options, reader->Info().camera, reader->Info().stereo);
  const std::string out = std::string(dump) + "/obs.csv";
  FILE* f = std::fopen(out.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fprintf(f, "frame,landmark,u,v,u_right,octave\n");
  FILE* fp = std::fopen((std::string(dump) + "/est.txt").c_str(), "w");
  for (std::size_t i = 0; i < reader->Size(); ++i) {
    const Frame fr = reader->Read(i);
    const TrackingResult r = tracker.Track(fr);
    for (const Observation& o : r.observations)
      std::fprintf(f, "%zu,%lld,%.4f,%.4f,%.4f,%d\n", i, static_cast<long long>(o.landmark.value()),
                   o.u, o.v, o.u_right, o.octave);
    // The observation that created each new landmark (keyframes).
    const KeyframeFeatures& kf = r.keyframe_features;
    const double fb = reader->Info().camera.fx * reader->Info().stereo->baseline_m;
    for (std::size_t k = 0; r.is_keyframe && k < kf.landmarks.size(); ++k) {
      if (!kf.landmarks[k].valid() || !std::isfinite(kf.points_c[k].z())) continue;
      std::fprintf(f, "%zu,%lld,%.4f,%.4f,%.4f,%d\n", i,
                   static_cast<long long>(kf.landmarks[k].value()), kf.keypoints[k].pt.x,
                   kf.keypoints[k].pt.y, kf.keypoints[k].pt.x - fb / kf.points_c[k].z(),
                   kf.keypoints[k].octave);
    }
    const Eigen::Matrix<double, 3, 4> m = r.T_w_c.matrix().topRows<3>();
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 4; ++b) std::fprintf(fp, "%.9g%c", m(a, b), a == 2 && b == 3 ? '\n' : ' ');
  }
  std::fclose(f);
  std::fclose(fp);
}

}  // namespace
}  // namespace dg::tracking
