#include "eval/surface_eval.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Simple_cartesian.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace dg::eval {

namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using Point3 = Kernel::Point_3;
using Triangle3 = Kernel::Triangle_3;
using TriangleIt = std::vector<Triangle3>::const_iterator;
using AabbPrimitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIt>;
using AabbTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, AabbPrimitive>>;
using KdTraits = CGAL::Search_traits_3<Kernel>;
using KnnSearch = CGAL::Orthogonal_k_neighbor_search<KdTraits>;
using KdTree = KnnSearch::Tree;

Point3 ToPoint(const Eigen::Vector3f& v) { return {v.x(), v.y(), v.z()}; }

std::vector<Triangle3> Triangles(const Mesh& mesh) {
  std::vector<Triangle3> tris;
  tris.reserve(mesh.faces.size());
  for (const auto& f : mesh.faces) {
    Triangle3 t(ToPoint(mesh.vertices[f[0]]), ToPoint(mesh.vertices[f[1]]),
                ToPoint(mesh.vertices[f[2]]));
    if (!t.is_degenerate()) tris.push_back(t);
  }
  return tris;
}

}  // namespace

std::vector<Eigen::Vector3d> SampleSurface(const Mesh& mesh, std::size_t count,
                                           std::uint64_t seed) {
  std::vector<double> cumulative;
  cumulative.reserve(mesh.faces.size());
  double total = 0.0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices[f[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices[f[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices[f[2]].cast<double>();
    total += 0.5 * (b - a).cross(c - a).norm();
    cumulative.push_back(total);
  }
  if (!(total > 0.0))
    throw std::invalid_argument("mesh has no triangle of positive area to sample");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::vector<Eigen::Vector3d> samples(count);
  for (auto& s : samples) {
    const double r = uni(rng) * total;
    const std::size_t i = std::min<std::size_t>(
        std::lower_bound(cumulative.begin(), cumulative.end(), r) - cumulative.begin(),
        cumulative.size() - 1);
    const auto& f = mesh.faces[i];
    double u = uni(rng), v = uni(rng);
    if (u + v > 1.0) {
      u = 1.0 - u;
      v = 1.0 - v;
    }
    const Eigen::Vector3d a = mesh.vertices[f[0]].cast<double>();
    s = a + u * (mesh.vertices[f[1]].cast<double>() - a) +
        v * (mesh.vertices[f[2]].cast<double>() - a);
  }
  return samples;
}

std::vector<double> DistancesToMesh(const std::vector<Eigen::Vector3d>& points, const Mesh& mesh) {
  std::vector<double> out(points.size(), 0.0);
  if (points.empty()) return out;
  if (!mesh.faces.empty()) {
    const std::vector<Triangle3> tris = Triangles(mesh);
    if (tris.empty()) throw std::invalid_argument("mesh has only degenerate triangles");
    AabbTree tree(tris.begin(), tris.end());
    // Build both trees now: concurrent queries are safe only on fully built trees.
    tree.build();
    tree.accelerate_distance_queries();
    (void)tree.squared_distance(Point3(points[0].x(), points[0].y(), points[0].z()));
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 4096),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t i = r.begin(); i != r.end(); ++i) {
                          const Point3 p(points[i].x(), points[i].y(), points[i].z());
                          out[i] = std::sqrt(tree.squared_distance(p));
                        }
                      });
    return out;
  }
  if (mesh.vertices.empty()) throw std::invalid_argument("mesh has no vertices");
  std::vector<Point3> cloud;
  cloud.reserve(mesh.vertices.size());
  for (const auto& v : mesh.vertices) cloud.push_back(ToPoint(v));
  KdTree tree(cloud.begin(), cloud.end());
  tree.build();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const Point3 p(points[i].x(), points[i].y(), points[i].z());
                        KnnSearch search(tree, p, 1);
                        out[i] = std::sqrt(search.begin()->second);
                      }
                    });
  return out;
}

SurfaceEvalResult EvaluateSurface(const Mesh& gt, const Mesh& rec, const SurfaceEvalOptions& o) {
  if (gt.faces.empty()) throw std::invalid_argument("ground-truth mesh has no faces");
  if (rec.vertices.empty()) throw std::invalid_argument("reconstruction has no vertices");
  SurfaceEvalResult result;
  std::vector<Eigen::Vector3d> rec_points;
  rec_points.reserve(rec.vertices.size());
  for (const auto& v : rec.vertices) rec_points.push_back(v.cast<double>());
  result.accuracy_distances_m = DistancesToMesh(rec_points, gt);
  result.completeness_distances_m = DistancesToMesh(SampleSurface(gt, o.gt_samples, o.seed), rec);
  result.accuracy = ComputeDistanceStats(result.accuracy_distances_m);
  result.completeness = ComputeDistanceStats(result.completeness_distances_m);
  return result;
}

Mesh ErrorHeatMap(const Mesh& mesh, const std::vector<double>& d, double max_distance_m) {
  Mesh out = mesh;
  out.colors.resize(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const double x = std::clamp(i < d.size() ? d[i] / max_distance_m : 1.0, 0.0, 1.0);
    // Piecewise-linear blue -> cyan -> green -> yellow -> red.
    const double r = std::clamp(4.0 * x - 2.0, 0.0, 1.0);
    const double g = x < 0.75 ? std::clamp(4.0 * x, 0.0, 1.0) : std::clamp(4.0 - 4.0 * x, 0.0, 1.0);
    const double b = std::clamp(2.0 - 4.0 * x, 0.0, 1.0);
    out.colors[i] = Color8(static_cast<std::uint8_t>(255 * r), static_cast<std::uint8_t>(255 * g),
                           static_cast<std::uint8_t>(255 * b));
  }
  return out;
}

}  // namespace dg::eval
