#pragma once
// ORB features with grid bucketing (issue 5): keypoints spread over the whole image so that the
// pose is constrained everywhere, not only by the most textured corner.

#include <memory>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <string>
#include <vector>

namespace dg::tracking {

struct FeatureOptions {
  /// Keypoints kept per image after bucketing (upper bound).
  int max_features = 1500;
  /// ORB pyramid levels and scale factor between levels.
  int pyramid_levels = 4;
  double pyramid_scale = 1.2;
  /// FAST threshold, grey levels (OpenCV ORB's fastThreshold).
  int fast_threshold = 12;
  /// Bucketing grid cell edge, pixels; each cell keeps at most max_features / cells keypoints
  /// (the best by Harris response), and the left-over budget goes to the best of the rest.
  int grid_cell_px = 48;
  /// ORB detects this many times max_features before bucketing.
  double oversample = 2.0;
  /// Pixels next to the border without keypoints (ORB needs its patch).
  int edge_threshold_px = 19;
  /// true: FAST on each pyramid level (the best oversample x the level's share of max_features
  /// by FAST score), bucketing, then the intensity-centroid angle and the ORB descriptor of the
  /// kept keypoints only. false: OpenCV ORB detectAndCompute of oversample x max_features
  /// (Harris score, a descriptor for each), then bucketing. The first is faster (docs/tracking.md).
  bool fast_grid = true;

  /// Throws InputError(key) for an out-of-range field.
  void Check() const;
};

/// Keypoints and their 256-bit ORB descriptors (row i of `descriptors`, CV_8UC1, 32 bytes).
struct Features {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  std::size_t size() const { return keypoints.size(); }
};

/// Extracts features from one grey image. Synchronous; keeps the ORB detector between calls.
class FeatureExtractor {
 public:
  explicit FeatureExtractor(const FeatureOptions& options);
  ~FeatureExtractor();
  FeatureExtractor(FeatureExtractor&&) noexcept;
  FeatureExtractor& operator=(FeatureExtractor&&) noexcept;

  /// `gray` is CV_8UC1. Keypoints are bucketed on a grid (see FeatureOptions::grid_cell_px).
  Features Extract(const cv::Mat& gray) const;
  const FeatureOptions& options() const { return options_; }

 private:
  Features ExtractOrb(const cv::Mat& gray) const;
  Features ExtractFastGrid(const cv::Mat& gray) const;
  struct Impl;
  FeatureOptions options_;
  std::unique_ptr<Impl> impl_;
};

/// Keeps at most `max_keypoints`, at most ceil(max / cells) per grid cell (best response first);
/// the remaining budget is filled with the best keypoints overall. Returns the kept indices in
/// ascending order.
std::vector<int> BucketKeypoints(const std::vector<cv::KeyPoint>& keypoints, int width, int height,
                                 int cell_px, int max_keypoints);

/// Hamming distance of two 32-byte ORB descriptors.
int DescriptorDistance(const unsigned char* a, const unsigned char* b);

}  // namespace dg::tracking
