#pragma once
// Tiny synthetic datasets for the reader tests: each Make* writes a small valid dataset into a
// folder; a test then breaks exactly one thing and checks the InputError it gets.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "tests/support/test_support.h"

namespace dg::test {

/// The message of the InputError `f` throws; records a failure when it throws none.
inline std::string InputErrorMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an InputError";
  return "";
}

inline std::string Fmt(const char* format, int value) {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), format, value);
  return buffer;
}

/// Writes `image` with cv::imwrite, creating parent folders.
inline void WriteImage(const std::string& path, const cv::Mat& image) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  ASSERT_TRUE(cv::imwrite(path, image)) << path;
}

/// A deterministic 8-bit grey pattern (different for each seed).
inline cv::Mat GrayPattern(int width, int height, int seed) {
  cv::Mat image(height, width, CV_8UC1);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c)
      image.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>((r * 7 + c * 3 + seed * 11) % 256);
  }
  return image;
}

inline cv::Mat ColorPattern(int width, int height, int seed) {
  cv::Mat image(height, width, CV_8UC3);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      image.at<cv::Vec3b>(r, c) = cv::Vec3b(static_cast<std::uint8_t>((r + seed) % 256),
                                            static_cast<std::uint8_t>((c * 2) % 256),
                                            static_cast<std::uint8_t>((r + c + seed * 5) % 256));
    }
  }
  return image;
}

/// 16-bit depth filled with `value`, pixel (0, 0) set to 0 (invalid).
inline cv::Mat Depth16(int width, int height, std::uint16_t value) {
  cv::Mat depth(height, width, CV_16UC1, cv::Scalar(value));
  depth.at<std::uint16_t>(0, 0) = 0;
  return depth;
}

/// Cuts `path` to `fraction` of its size (a truncated download).
inline void TruncateFile(const std::string& path, double fraction = 0.5) {
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path,
                               static_cast<std::uintmax_t>(static_cast<double>(size) * fraction));
}

inline std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/// A KITTI pose line: identity rotation, translation (0, 0, z).
inline std::string KittiPoseLine(double z) {
  char buffer[128];
  std::snprintf(buffer, sizeof(buffer), "1 0 0 0 0 1 0 0 0 0 1 %g", z);
  return buffer;
}

// ---- KITTI: 3 frames of 40x30, P0/P1 labelled, fx 500, B 0.5 m, times, poses ----
struct KittiLayout {
  int frames = 3;
  int width = 40;
  int height = 30;
  std::string left = "image_0";
  std::string right = "image_1";
  bool times = true;
  bool poses = true;
};

inline const char* kKittiCalibLabelled =
    "P0: 500 0 20 0 0 500 15 0 0 0 1 0\n"
    "P1: 500 0 20 -250 0 500 15 0 0 0 1 0\n";

inline void MakeKitti(const std::string& dir, const KittiLayout& layout = {}) {
  for (int i = 0; i < layout.frames; ++i) {
    const std::string name = Fmt("%06d.png", i);
    WriteImage(dir + "/" + layout.left + "/" + name, GrayPattern(layout.width, layout.height, i));
    WriteImage(dir + "/" + layout.right + "/" + name,
               GrayPattern(layout.width, layout.height, i + 100));
  }
  WriteTextFile(dir + "/calib.txt", kKittiCalibLabelled);
  if (layout.times) {
    std::string times;
    for (int i = 0; i < layout.frames; ++i)
      times += Fmt("%d", i) + "e-1\n";  // i * 0.1 s, exponent notation
    WriteTextFile(dir + "/times.txt", times);
  }
  if (layout.poses) {
    std::string poses;
    for (int i = 0; i < layout.frames; ++i) poses += KittiPoseLine(i * 0.5) + "\n";
    WriteTextFile(dir + "/poses.txt", poses);
  }
}

// ---- TUM: 4 frames of 32x24, rgb at 1.00 + i/30 s, depth 5 ms later, GT at 100 Hz ----
constexpr int kTumWidth = 32;
constexpr int kTumHeight = 24;

inline double TumRgbTime(int i) { return 1.0 + i / 30.0; }
inline double TumDepthTime(int i) { return TumRgbTime(i) + 0.005; }

inline std::string TumTimeName(double t) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.6f", t);
  return buffer;
}

inline void MakeTum(const std::string& dir, int frames = 4, bool camera_txt = true,
                    bool groundtruth = true) {
  std::string rgb = "# color images\n# file: 'x.bag'\n# timestamp filename\n";
  std::string depth = "# depth maps\n# file: 'x.bag'\n# timestamp filename\n";
  for (int i = 0; i < frames; ++i) {
    const std::string tr = TumTimeName(TumRgbTime(i));
    const std::string td = TumTimeName(TumDepthTime(i));
    WriteImage(dir + "/rgb/" + tr + ".png", ColorPattern(kTumWidth, kTumHeight, i));
    WriteImage(dir + "/depth/" + td + ".png",
               Depth16(kTumWidth, kTumHeight, static_cast<std::uint16_t>(5000 + 1000 * i)));
    rgb += tr + " rgb/" + tr + ".png\n";
    depth += td + " depth/" + td + ".png\n";
  }
  WriteTextFile(dir + "/rgb.txt", rgb);
  WriteTextFile(dir + "/depth.txt", depth);
  if (camera_txt)
    WriteTextFile(dir + "/camera.txt", "# fx fy cx cy width height\n30 31 15.5 11.5 32 24\n");
  if (groundtruth) {
    std::string gt = "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n";
    for (int k = 0; k < 100 * frames / 30 + 20; ++k) {
      const double t = 0.99 + k * 0.01;
      char line[160];
      std::snprintf(line, sizeof(line), "%.4f %.4f 0 0 0 0 0 1\n", t, t);  // tx = t
      gt += line;
    }
    WriteTextFile(dir + "/groundtruth.txt", gt);
  }
}

// ---- 7-Scenes: 3 frames of 32x24, colour JPEG, depth mm, 4x4 poses ----
constexpr int kScenesWidth = 32;
constexpr int kScenesHeight = 24;

inline std::string SevenScenesPose(double tx) {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer),
                "1.0e+00 0.0e+00 0.0e+00 %.6e\n0.0e+00 1.0e+00 0.0e+00 0.0e+00\n"
                "0.0e+00 0.0e+00 1.0e+00 0.0e+00\n0.0e+00 0.0e+00 0.0e+00 1.0e+00\n",
                tx);
  return buffer;
}

inline void MakeSevenScenes(const std::string& dir, int frames = 3, int first = 0) {
  WriteTextFile(dir + "/camera-intrinsics.txt", "30 0 16\n0 30 12\n0 0 1\n");
  for (int n = first; n < first + frames; ++n) {
    const std::string base = dir + "/" + Fmt("frame-%06d", n);
    WriteImage(base + ".color.jpg", ColorPattern(kScenesWidth, kScenesHeight, n));
    cv::Mat depth =
        Depth16(kScenesWidth, kScenesHeight, static_cast<std::uint16_t>(1000 + 100 * n));
    depth.at<std::uint16_t>(0, 1) = 65535;
    WriteImage(base + ".depth.png", depth);
    WriteTextFile(base + ".pose.txt", SevenScenesPose(0.1 * n));
  }
}

// ---- Posed depth: 3 frames of 32x24, 16-bit linear depth (mm), colour, TUM poses ----
inline const char* kPosedManifest =
    "# test manifest\n"
    "depth_dir: depth\n"
    "color_dir: color\n"
    "intrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}\n"
    "poses: poses.txt\n"
    "pose_format: tum\n"
    "depth_encoding: linear\n"
    "depth_scale: 0.001\n";

inline void MakePosedDepth(const std::string& dir, int frames = 3,
                           const std::string& manifest = kPosedManifest) {
  std::string poses = "# t tx ty tz qx qy qz qw\n";
  for (int i = 0; i < frames; ++i) {
    WriteImage(dir + "/depth/" + Fmt("%04d.png", i),
               Depth16(32, 24, static_cast<std::uint16_t>(1500 + i)));
    WriteImage(dir + "/color/" + Fmt("%04d.jpg", i), ColorPattern(32, 24, i));
    poses += Fmt("%d.5 ", 10 + i) + Fmt("%d 0 0 0 0 0 1\n", i);
  }
  WriteTextFile(dir + "/poses.txt", poses);
  WriteTextFile(dir + "/posed_depth.yaml", manifest);
}

}  // namespace dg::test
