// dg_bench_pcl_sor: the PCL peer of `dualgrid bench mapping`. Runs pcl::StatisticalOutlierRemoval
// (meanK 50, stddev multiplier 1 unless told otherwise) on every labelled cloud of a cloud file
// (bench/bench_files.h) and prints one JSON object on stdout: per-cloud time (kd-tree build and
// filter, one thread: PCL's SOR is serial), outlier recall and inlier loss.
//
//   dg_bench_pcl_sor --clouds FILE [--mean-k 50] [--stddev 1.0]

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "bench/bench_files.h"

namespace {

int Run(int argc, char** argv) {
  std::string clouds_path;
  int mean_k = 50;
  double stddev = 1.0;
  for (int i = 1; i < argc; ++i) {
    const std::string key = argv[i];
    if (i + 1 >= argc) throw std::runtime_error("flag " + key + " needs a value");
    const std::string value = argv[++i];
    if (key == "--clouds") {
      clouds_path = value;
    } else if (key == "--mean-k") {
      mean_k = std::stoi(value);
    } else if (key == "--stddev") {
      stddev = std::stod(value);
    } else {
      throw std::runtime_error("unknown flag " + key);
    }
  }
  if (clouds_path.empty() || mean_k < 1) {
    throw std::runtime_error("usage: dg_bench_pcl_sor --clouds FILE [--mean-k K] [--stddev S]");
  }
  const std::vector<dg::bench::LabelledCloud> clouds = dg::bench::ReadClouds(clouds_path);
  std::vector<double> ms;
  std::size_t inliers = 0, lost = 0, outliers = 0, removed = 0;
  for (const dg::bench::LabelledCloud& c : clouds) {
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    cloud->resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      (*cloud)[i] = pcl::PointXYZ(c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]);
    }
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setInputCloud(cloud);
    sor.setMeanK(mean_k);
    sor.setStddevMulThresh(stddev);
    pcl::Indices kept_indices;
    const auto start = std::chrono::steady_clock::now();
    sor.filter(kept_indices);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
    std::vector<std::uint8_t> kept(c.size(), 0);
    for (const auto i : kept_indices) kept[static_cast<std::size_t>(i)] = 1;
    for (std::size_t i = 0; i < c.size(); ++i) {
      if (c.labels[i] == 0) {
        ++inliers;
        lost += !kept[i];
      } else {
        ++outliers;
        removed += !kept[i];
      }
    }
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  std::printf("{\"peer\": \"pcl StatisticalOutlierRemoval\", \"mean_k\": %d, \"stddev\": %.3f, ",
              mean_k, stddev);
  std::printf("\"clouds\": %zu, \"ms\": [", clouds.size());
  for (std::size_t i = 0; i < ms.size(); ++i) std::printf(i ? ", %.3f" : "%.3f", ms[i]);
  std::printf("], \"inliers\": %zu, \"inliers_lost\": %zu, \"outliers\": %zu, ", inliers, lost,
              outliers);
  std::printf("\"outliers_removed\": %zu, \"outlier_recall\": %.6f, \"inlier_loss\": %.6f, ",
              removed, outliers ? double(removed) / outliers : 0.0,
              inliers ? double(lost) / inliers : 0.0);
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
