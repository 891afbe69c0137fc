// dg_bench_open3d: the Open3D peer of `dualgrid bench mapping`. Integrates the depth frames of a
// frame file (bench/bench_files.h) with Open3D's CPU ScalableTSDFVolume (legacy pipeline, no
// colour, weight 1 per measurement: the same rule as dualgrid's `weighted` with constant weight),
// prints one JSON object with the per-frame times on stdout and writes the extracted mesh as PLY.
//
//   dg_bench_open3d --frames FILE --voxel-size M --sdf-trunc M --depth-trunc M [--mesh OUT.ply]
//                   [--passes N]
//
// Conventions: Open3D wants the extrinsic T_c_w (world -> camera) and takes the depth image as
// float metres here (depth scale 1, so no quantisation); depths outside (min, depth_trunc) are set
// to 0 (invalid), as dualgrid treats them. sdf_trunc is in metres. Threads: OpenMP, so the caller
// sets OMP_NUM_THREADS.

#include <open3d/camera/PinholeCameraIntrinsic.h>
#include <open3d/geometry/Image.h>
#include <open3d/geometry/RGBDImage.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>
#include <open3d/pipelines/integration/ScalableTSDFVolume.h>
#include <open3d/pipelines/integration/UniformTSDFVolume.h>
#include <open3d/utility/Logging.h>
#include <sys/resource.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "bench/bench_files.h"

namespace {

double Ms(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

void PrintArray(const std::vector<double>& v) {
  std::printf("[");
  for (std::size_t i = 0; i < v.size(); ++i) std::printf(i ? ", %.4f" : "%.4f", v[i]);
  std::printf("]");
}

int Run(int argc, char** argv) {
  std::string frames_path, mesh_path;
  double voxel_size = 0.0, sdf_trunc = 0.0, depth_trunc = 10.0, min_depth = 0.1;
  int passes = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string key = argv[i];
    if (i + 1 >= argc) throw std::runtime_error("flag " + key + " needs a value");
    const std::string value = argv[++i];
    if (key == "--frames") {
      frames_path = value;
    } else if (key == "--mesh") {
      mesh_path = value;
    } else if (key == "--voxel-size") {
      voxel_size = std::stod(value);
    } else if (key == "--sdf-trunc") {
      sdf_trunc = std::stod(value);
    } else if (key == "--depth-trunc") {
      depth_trunc = std::stod(value);
    } else if (key == "--min-depth") {
      min_depth = std::stod(value);
    } else if (key == "--passes") {
      passes = std::stoi(value);
    } else {
      throw std::runtime_error("unknown flag " + key);
    }
  }
  if (frames_path.empty() || !(voxel_size > 0) || !(sdf_trunc > 0) || passes < 1) {
    throw std::runtime_error(
        "usage: dg_bench_open3d --frames FILE --voxel-size M --sdf-trunc M [--depth-trunc M] "
        "[--min-depth M] [--mesh OUT.ply] [--passes N]");
  }
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);

  dg::bench::BenchCamera cam;
  const std::vector<dg::bench::DepthFrame> frames = dg::bench::ReadFrames(frames_path, &cam);
  const open3d::camera::PinholeCameraIntrinsic intrinsic(cam.width, cam.height, cam.fx, cam.fy,
                                                         cam.cx, cam.cy);
  // Images and extrinsics are prepared before timing: only Integrate() is measured.
  std::vector<open3d::geometry::RGBDImage> images;
  std::vector<Eigen::Matrix4d> extrinsics;
  for (const dg::bench::DepthFrame& f : frames) {
    open3d::geometry::Image depth;
    depth.Prepare(cam.width, cam.height, 1, 4);
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) {
        const float z = f.depth_m[static_cast<std::size_t>(v) * cam.width + u];
        *depth.PointerAt<float>(u, v) =
            (std::isfinite(z) && z >= min_depth && z <= depth_trunc) ? z : 0.0f;
      }
    }
    images.emplace_back(open3d::geometry::Image(), depth);
    Eigen::Matrix4d T_w_c;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) T_w_c(r, c) = f.T_w_c[4 * r + c];
    }
    extrinsics.push_back(T_w_c.inverse());  // Open3D's extrinsic is T_c_w
  }

  open3d::pipelines::integration::ScalableTSDFVolume volume(
      voxel_size, sdf_trunc, open3d::pipelines::integration::TSDFVolumeColorType::NoColor);
  std::vector<std::vector<double>> ms(static_cast<std::size_t>(passes));
  double extract_ms = 0.0;
  std::size_t vertices = 0, triangles = 0, units = 0;
  for (int pass = 0; pass < passes; ++pass) {
    for (std::size_t i = 0; i < images.size(); ++i) {
      const auto start = std::chrono::steady_clock::now();
      volume.Integrate(images[i], intrinsic, extrinsics[i]);
      ms[pass].push_back(Ms(start));
    }
    if (pass == 0) {  // the mesh of one pass over the frames, as dualgrid evaluates its own
      units = volume.volume_units_.size();
      const auto start = std::chrono::steady_clock::now();
      const auto mesh = volume.ExtractTriangleMesh();
      extract_ms = Ms(start);
      vertices = mesh->vertices_.size();
      triangles = mesh->triangles_.size();
      if (!mesh_path.empty() &&
          !open3d::io::WriteTriangleMesh(mesh_path, *mesh, false, false, false, false, false)) {
        throw std::runtime_error(mesh_path + ": cannot write the mesh");
      }
    }
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const int res = volume.volume_unit_resolution_;
  std::printf("{\"peer\": \"open3d ScalableTSDFVolume\", \"frames\": %zu, \"passes\": %d, ",
              images.size(), passes);
  std::printf("\"voxel_size_m\": %.6f, \"sdf_trunc_m\": %.6f, \"depth_trunc_m\": %.3f, ",
              voxel_size, sdf_trunc, depth_trunc);
  std::printf("\"integrate_ms\": [");
  for (int pass = 0; pass < passes; ++pass) {
    if (pass) std::printf(", ");
    PrintArray(ms[pass]);
  }
  std::printf("], \"extract_ms\": %.3f, \"vertices\": %zu, \"triangles\": %zu, ", extract_ms,
              vertices, triangles);
  std::printf("\"volume_units\": %zu, \"voxels\": %zu, \"bytes_per_voxel_payload\": %zu, ", units,
              units * static_cast<std::size_t>(res * res * res),
              sizeof(open3d::geometry::TSDFVoxel));
  std::printf("\"peak_rss_mb\": %.1f}\n", usage.ru_maxrss / 1024.0);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
}
