#pragma once
// Cloud-to-mesh surface evaluation (issue 3, ALGORITHMS.md §12, docs/evaluation.md):
//  - accuracy: distance of each reconstruction vertex to the nearest GT triangle;
//  - completeness: distance of each of >= 10^6 area-weighted GT samples to the nearest
//    reconstruction triangle (or point, for a cloud without faces).
// Distances use a CGAL AABB tree (triangles) or a CGAL kd-tree (points), queried in parallel (TBB).

#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "eval/distance_stats.h"

namespace dg::eval {

struct SurfaceEvalOptions {
  std::size_t gt_samples = 1'000'000;  ///< area-weighted samples on the GT mesh (completeness)
  std::uint64_t seed = 1;              ///< sampling seed
};

struct SurfaceEvalResult {
  DistanceStats accuracy;                        ///< reconstruction -> GT
  DistanceStats completeness;                    ///< GT samples -> reconstruction
  std::vector<double> accuracy_distances_m;      ///< one per reconstruction vertex
  std::vector<double> completeness_distances_m;  ///< one per GT sample
};

/// Samples `count` points uniformly by area on the triangles of `mesh` (deterministic for `seed`).
/// Throws std::invalid_argument when the mesh has no triangle of positive area.
std::vector<Eigen::Vector3d> SampleSurface(const Mesh& mesh, std::size_t count, std::uint64_t seed);

/// Distance from each point to the nearest triangle of `mesh` (or nearest vertex when the mesh has
/// no faces).
std::vector<double> DistancesToMesh(const std::vector<Eigen::Vector3d>& points, const Mesh& mesh);

/// Throws std::invalid_argument when `gt` has no faces or `reconstruction` no vertices.
SurfaceEvalResult EvaluateSurface(const Mesh& gt, const Mesh& reconstruction,
                                  const SurfaceEvalOptions& options = {});

/// `mesh` with vertex colours mapping `distances_m` (one per vertex) from blue (0) through green
/// and yellow to red (>= max_distance_m).
Mesh ErrorHeatMap(const Mesh& mesh, const std::vector<double>& distances_m, double max_distance_m);

}  // namespace dg::eval
