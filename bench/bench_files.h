#pragma once
// The two files `dualgrid bench mapping` hands to its peer executables (dg_bench_open3d,
// dg_bench_pcl_sor), so both sides see bit-identical input. Header-only and free of dualgrid
// libraries: the peers link only Open3D or PCL. Little-endian hosts only (x86-64, arm64).
//
// Frame file (`frames.bin`), depth images with their poses:
//   char[8] "DGBFRM01", int32 width, int32 height, float64 fx, fy, cx, cy, int32 count,
//   then per frame: float64[16] T_w_c (row-major 4x4, camera -> world, OpenCV camera frame),
//   float32[width * height] depth in metres along the optical axis, row-major, NaN = invalid.
// Cloud file (`clouds.bin`), labelled point clouds:
//   char[8] "DGBCLD01", int32 count, then per cloud: uint32 n, float32[3 n] x y z (world,
//   metres), uint8[n] labels (0 = inlier, anything else = outlier; io/synth/noise.h labels).

#include <array>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

namespace dg::bench {

struct BenchCamera {
  std::int32_t width = 0;
  std::int32_t height = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
};

struct DepthFrame {
  std::array<double, 16> T_w_c{};  ///< row-major 4x4
  std::vector<float> depth_m;      ///< width * height, NaN = invalid
};

struct LabelledCloud {
  std::vector<float> xyz;            ///< 3 n
  std::vector<std::uint8_t> labels;  ///< n; 0 = inlier
  std::size_t size() const { return labels.size(); }
};

inline constexpr char kFrameMagic[8] = {'D', 'G', 'B', 'F', 'R', 'M', '0', '1'};
inline constexpr char kCloudMagic[8] = {'D', 'G', 'B', 'C', 'L', 'D', '0', '1'};

namespace detail {
template <typename T>
void Put(std::ostream& os, const T* data, std::size_t n) {
  os.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(sizeof(T) * n));
}
template <typename T>
void Get(std::istream& is, T* data, std::size_t n, const std::string& path) {
  is.read(reinterpret_cast<char*>(data), static_cast<std::streamsize>(sizeof(T) * n));
  if (!is) throw std::runtime_error(path + ": truncated file");
}
inline std::ifstream Open(const std::string& path, const char (&magic)[8]) {
  std::ifstream is(path, std::ios::binary);
  if (!is) throw std::runtime_error(path + ": cannot open");
  char got[8];
  Get(is, got, 8, path);
  if (std::memcmp(got, magic, 8) != 0) {
    throw std::runtime_error(path + ": not a " + std::string(magic, 8) + " file");
  }
  return is;
}
}  // namespace detail

inline void WriteFrames(std::ostream& os, const BenchCamera& camera,
                        const std::vector<DepthFrame>& frames) {
  detail::Put(os, kFrameMagic, 8);
  detail::Put(os, &camera.width, 1);
  detail::Put(os, &camera.height, 1);
  const double k[4] = {camera.fx, camera.fy, camera.cx, camera.cy};
  detail::Put(os, k, 4);
  const auto count = static_cast<std::int32_t>(frames.size());
  detail::Put(os, &count, 1);
  for (const DepthFrame& f : frames) {
    if (f.depth_m.size() != static_cast<std::size_t>(camera.width) * camera.height) {
      throw std::invalid_argument("WriteFrames: depth size differs from the camera");
    }
    detail::Put(os, f.T_w_c.data(), 16);
    detail::Put(os, f.depth_m.data(), f.depth_m.size());
  }
}

/// Throws std::runtime_error naming the file for a missing, foreign or truncated file.
inline std::vector<DepthFrame> ReadFrames(const std::string& path, BenchCamera* camera) {
  std::ifstream is = detail::Open(path, kFrameMagic);
  detail::Get(is, &camera->width, 1, path);
  detail::Get(is, &camera->height, 1, path);
  double k[4];
  detail::Get(is, k, 4, path);
  camera->fx = k[0], camera->fy = k[1], camera->cx = k[2], camera->cy = k[3];
  std::int32_t count = 0;
  detail::Get(is, &count, 1, path);
  if (camera->width <= 0 || camera->height <= 0 || count < 0 || camera->width > 1 << 16 ||
      camera->height > 1 << 16) {
    throw std::runtime_error(path + ": bad header");
  }
  std::vector<DepthFrame> frames(static_cast<std::size_t>(count));
  for (DepthFrame& f : frames) {
    detail::Get(is, f.T_w_c.data(), 16, path);
    f.depth_m.resize(static_cast<std::size_t>(camera->width) * camera->height);
    detail::Get(is, f.depth_m.data(), f.depth_m.size(), path);
  }
  return frames;
}

inline void WriteClouds(std::ostream& os, const std::vector<LabelledCloud>& clouds) {
  detail::Put(os, kCloudMagic, 8);
  const auto count = static_cast<std::int32_t>(clouds.size());
  detail::Put(os, &count, 1);
  for (const LabelledCloud& c : clouds) {
    if (c.xyz.size() != 3 * c.labels.size()) {
      throw std::invalid_argument("WriteClouds: xyz and labels differ in size");
    }
    const auto n = static_cast<std::uint32_t>(c.labels.size());
    detail::Put(os, &n, 1);
    detail::Put(os, c.xyz.data(), c.xyz.size());
    detail::Put(os, c.labels.data(), c.labels.size());
  }
}

/// Throws std::runtime_error naming the file for a missing, foreign or truncated file.
inline std::vector<LabelledCloud> ReadClouds(const std::string& path) {
  std::ifstream is = detail::Open(path, kCloudMagic);
  std::int32_t count = 0;
  detail::Get(is, &count, 1, path);
  if (count < 0) throw std::runtime_error(path + ": bad header");
  std::vector<LabelledCloud> clouds(static_cast<std::size_t>(count));
  for (LabelledCloud& c : clouds) {
    std::uint32_t n = 0;
    detail::Get(is, &n, 1, path);
    if (n > (1u << 28)) throw std::runtime_error(path + ": bad cloud size");
    c.xyz.resize(3 * static_cast<std::size_t>(n));
    c.labels.resize(n);
    detail::Get(is, c.xyz.data(), c.xyz.size(), path);
    detail::Get(is, c.labels.data(), c.labels.size(), path);
  }
  return clouds;
}

}  // namespace dg::bench
