#include "mapping/support_filter.h"

#include <cmath>
#include <limits>

#include "core/error.h"

namespace dg::mapping {

namespace {

struct Direction {
  int du, dv;
};
// The 16 paths of seed 001 §2.1 (the SGM set): 8 neighbours and 8 knight steps.
constexpr Direction kDirections[16] = {{1, 0},  {-1, 0}, {0, 1},  {0, -1},  {1, 1}, {-1, -1},
                                       {1, -1}, {-1, 1}, {2, 1},  {-2, -1}, {1, 2}, {-1, -2},
                                       {2, -1}, {-2, 1}, {1, -2}, {-1, 2}};

}  // namespace

void SupportFilterOptions::Check() const {
  auto fail = [](const char* key, const char* why) {
    throw InputError(ErrorContext{"", 0, key}, why);
  };
  if (min_support_pairs < 0) fail("support.min_support_pairs", "must be >= 0");
  if (!(max_relative_step > 0.0) || !std::isfinite(max_relative_step)) {
    fail("support.max_relative_step", "must be positive");
  }
}

SupportFilter::SupportFilter(const SupportFilterOptions& options) : options_(options) {
  options_.Check();
}

void SupportFilter::ComputeSupport(const cv::Mat& depth, cv::Mat* support_out) {
  CV_Assert(depth.type() == CV_32FC1);
  const int rows = depth.rows, cols = depth.cols;
  clean_.create(rows, cols, CV_32FC1);
  for (int v = 0; v < rows; ++v) {
    const float* in = depth.ptr<float>(v);
    float* out = clean_.ptr<float>(v);
    for (int u = 0; u < cols; ++u) {
      out[u] =
          in[u] > 0.0f && std::isfinite(in[u]) ? in[u] : std::numeric_limits<float>::quiet_NaN();
    }
  }
  cv::Mat& support = *support_out;
  support.create(rows, cols, CV_32SC1);
  support.setTo(0);
  // Run lengths live in a ring of 3 rows per direction (paths step at most 2 rows), so that one
  // sweep bottom-up serves the directions with dv > 0 (and dv = 0), one sweep top-down those with
  // dv < 0, and everything a sweep touches stays in cache.
  run_.assign(16 * 3 * static_cast<std::size_t>(cols), 0);
  auto row_pass = [&](int dir, int v) {
    const Direction& d = kDirections[dir];
    std::uint16_t* run = run_.data() + (3 * dir + v % 3) * static_cast<std::size_t>(cols);
    const int vn = v + d.dv;
    if (vn < 0 || vn >= rows) {
      std::fill(run, run + cols, std::uint16_t{0});
      return;
    }
    // T(x, x + d) with the depth-relative tolerance: |a - b| <= k (a + b), k = rel / 2.
    const float k = static_cast<float>(0.5 * options_.max_relative_step);
    const int u_lo = std::max(0, -d.du), u_hi = std::min(cols, cols - d.du);  // x + d inside
    const float* z = clean_.ptr<float>(v);
    const float* zn = clean_.ptr<float>(vn) + d.du;
    const std::uint16_t* run_n =
        run_.data() + (3 * dir + vn % 3) * static_cast<std::size_t>(cols) + d.du;
    std::int32_t* s = support.ptr<std::int32_t>(v);
    for (int u = 0; u < u_lo; ++u) run[u] = 0;
    for (int u = u_hi; u < cols; ++u) run[u] = 0;
    if (d.dv == 0 && d.du > 0) {  // within the row: visit x + d first
      for (int u = u_hi - 1; u >= u_lo; --u) {
        const bool t = std::abs(z[u] - zn[u]) <= k * (z[u] + zn[u]);
        run[u] = t ? static_cast<std::uint16_t>(run_n[u] + 1) : std::uint16_t{0};
        s[u] += run[u];
      }
    } else {
      for (int u = u_lo; u < u_hi; ++u) {
        const bool t = std::abs(z[u] - zn[u]) <= k * (z[u] + zn[u]);
        run[u] = t ? static_cast<std::uint16_t>(run_n[u] + 1) : std::uint16_t{0};
        s[u] += run[u];
      }
    }
  };
  for (int v = rows - 1; v >= 0; --v) {
    for (int dir = 0; dir < 16; ++dir) {
      if (kDirections[dir].dv >= 0) row_pass(dir, v);
    }
  }
  for (int v = 0; v < rows; ++v) {
    for (int dir = 0; dir < 16; ++dir) {
      if (kDirections[dir].dv < 0) row_pass(dir, v);
    }
  }
}

std::size_t SupportFilter::Filter(cv::Mat* depth_m) {
  cv::Mat& depth = *depth_m;
  ComputeSupport(depth, &support_);
  std::size_t removed = 0;
  const std::int32_t t_s = options_.min_support_pairs;
  for (int v = 0; v < depth.rows; ++v) {
    float* z = depth.ptr<float>(v);
    const float* clean = clean_.ptr<float>(v);
    const std::int32_t* s = support_.ptr<std::int32_t>(v);
    for (int u = 0; u < depth.cols; ++u) {
      if (!std::isnan(clean[u]) && s[u] < t_s) {
        z[u] = std::numeric_limits<float>::quiet_NaN();
        ++removed;
      }
    }
  }
  return removed;
}

}  // namespace dg::mapping
