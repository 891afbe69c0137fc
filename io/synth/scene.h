#pragma once
// A synthetic world: analytic primitives with materials, a BVH for ray casting, and the exported
// ground-truth mesh (issue 3). World frame: z up, metres.

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "io/synth/bvh.h"
#include "io/synth/geometry.h"
#include "io/synth/texture.h"

namespace dg::synth {

class Scene {
 public:
  /// Adds a solid with its material; returns its index.
  int Add(Primitive primitive, const Material& material);
  /// Builds the acceleration structure; call after the last Add and before Cast.
  void Finalize();

  /// Nearest surface along `ray` in (t_min, t_max); hit.primitive = -1 on a miss.
  Hit Cast(const Ray& ray, double t_min = 1e-6, double t_max = 1e4) const {
    return bvh_.Cast(primitives_, ray, t_min, t_max);
  }
  const std::vector<Primitive>& primitives() const { return primitives_; }
  const Material& material_of(int primitive) const {
    return materials_[primitives_[primitive].material];
  }
  const Aabb& bounds() const { return bounds_; }

  /// Ground-truth mesh: every primitive tessellated (curved surfaces with chord error below
  /// `max_sagitta_m`, flat faces split into triangles with edges below `max_edge_m`), without the
  /// triangles hidden inside other solids or behind an enclosure (they can never be observed).
  Mesh GroundTruthMesh(double max_edge_m = 0.1, double max_sagitta_m = 2e-4) const;

  /// True when `p_w` is inside any solid (or outside an enclosure).
  bool InsideAnySolid(const Eigen::Vector3d& p_w, int ignore = -1) const;

 private:
  std::vector<Primitive> primitives_;
  std::vector<Material> materials_;
  Bvh bvh_;
  Aabb bounds_;
};

/// An ICL-NUIM-like living room, 6 x 5 x 2.8 m centred on the origin with the floor at z = 0:
/// walls, floor, ceiling, boxes (one rotated), spheres, cylinders, a staircase with sharp edges,
/// thin objects (a 1 cm shelf, 1 cm poles) and gradual curves (a large curved wall).
Scene BuildRoom(std::uint32_t seed);

/// A KITTI-like street along a ground path (points on the road surface under the camera, metres):
/// a road corridor of half-width `road_half_width_m`, building facades on both sides, parked boxes
/// and poles, and a textured ground of tiles that follow the path's slope (KITTI sequences climb
/// and descend tens of metres). Solids that would block any part of the path are left out, so the
/// path may loop and cross itself (e.g. KITTI 00).
Scene BuildStreet(const std::vector<Eigen::Vector3d>& ground_path, std::uint32_t seed,
                  double road_half_width_m = 7.0);

/// A KITTI-01-like highway along a ground path: a 20 m wide road with guard rails and posts,
/// textured open land to 180 m on each side, and sparse structures (halls, barns, trees) 20-150 m
/// from the road, so that most of what a camera sees is tens of metres away (small disparities).
Scene BuildHighway(const std::vector<Eigen::Vector3d>& ground_path, std::uint32_t seed);

}  // namespace dg::synth
