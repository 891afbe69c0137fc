#include "tracking/features.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <memory>
#include <opencv2/features2d.hpp>

#include "core/error.h"

namespace dg::tracking {

void FeatureOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (max_features < 10) fail("features.max_features", "must be >= 10");
  if (pyramid_levels < 1 || pyramid_levels > 12) fail("features.pyramid_levels", "must be 1..12");
  if (!(pyramid_scale > 1.0 && pyramid_scale <= 2.0))
    fail("features.pyramid_scale", "must be in (1, 2]");
  if (fast_threshold < 1 || fast_threshold > 100) fail("features.fast_threshold", "must be 1..100");
  if (grid_cell_px < 8) fail("features.grid_cell_px", "must be >= 8");
  if (!(oversample >= 1.0 && oversample <= 10.0)) fail("features.oversample", "must be in [1, 10]");
  if (edge_threshold_px < 16) fail("features.edge_threshold_px", "must be >= 16 (ORB patch)");
}

struct FeatureExtractor::Impl {
  cv::Ptr<cv::ORB> orb;
};

FeatureExtractor::FeatureExtractor(const FeatureOptions& options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  options_.Check();
  impl_->orb = cv::ORB::create(static_cast<int>(options_.max_features * options_.oversample),
                               static_cast<float>(options_.pyramid_scale), options_.pyramid_levels,
                               options_.edge_threshold_px, 0, 2, cv::ORB::HARRIS_SCORE, 31,
                               options_.fast_threshold);
}

FeatureExtractor::~FeatureExtractor() = default;
FeatureExtractor::FeatureExtractor(FeatureExtractor&&) noexcept = default;
FeatureExtractor& FeatureExtractor::operator=(FeatureExtractor&&) noexcept = default;

Features FeatureExtractor::Extract(const cv::Mat& gray) const {
  CV_Assert(gray.type() == CV_8UC1);
  std::vector<cv::KeyPoint> all;
  cv::Mat all_descriptors;
  impl_->orb->detectAndCompute(gray, cv::noArray(), all, all_descriptors);
  const std::vector<int> keep =
      BucketKeypoints(all, gray.cols, gray.rows, options_.grid_cell_px, options_.max_features);
  Features f;
  f.keypoints.reserve(keep.size());
  f.descriptors.create(static_cast<int>(keep.size()), 32, CV_8UC1);
  for (std::size_t i = 0; i < keep.size(); ++i) {
    f.keypoints.push_back(all[keep[i]]);
    all_descriptors.row(keep[i]).copyTo(f.descriptors.row(static_cast<int>(i)));
  }
  return f;
}

std::vector<int> BucketKeypoints(const std::vector<cv::KeyPoint>& keypoints, int width, int height,
                                 int cell_px, int max_keypoints) {
  const int n = static_cast<int>(keypoints.size());
  if (n <= max_keypoints) {
    std::vector<int> all(n);
    for (int i = 0; i < n; ++i) all[i] = i;
    return all;
  }
  const int cols = (width + cell_px - 1) / cell_px;
  const int rows = (height + cell_px - 1) / cell_px;
  const int per_cell = (max_keypoints + cols * rows - 1) / (cols * rows);
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return keypoints[a].response > keypoints[b].response; });
  std::vector<int> count(static_cast<std::size_t>(cols * rows), 0);
  std::vector<char> taken(n, 0);
  int kept = 0;
  for (int i : order) {
    const int cx = std::clamp(static_cast<int>(keypoints[i].pt.x) / cell_px, 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(keypoints[i].pt.y) / cell_px, 0, rows - 1);
    int& c = count[static_cast<std::size_t>(cy * cols + cx)];
    if (c < per_cell && kept < max_keypoints) {
      ++c;
      taken[i] = 1;
      ++kept;
    }
  }
  for (int i : order) {
    if (kept >= max_keypoints) break;
    if (!taken[i]) {
      taken[i] = 1;
      ++kept;
    }
  }
  std::vector<int> result;
  result.reserve(kept);
  for (int i = 0; i < n; ++i)
    if (taken[i]) result.push_back(i);
  return result;
}

int DescriptorDistance(const unsigned char* a, const unsigned char* b) {
  int d = 0;
  for (int k = 0; k < 4; ++k) {
    std::uint64_t x, y;
    std::memcpy(&x, a + 8 * k, 8);
    std::memcpy(&y, b + 8 * k, 8);
    d += __builtin_popcountll(x ^ y);
  }
  return d;
}

}  // namespace dg::tracking
