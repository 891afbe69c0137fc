#pragma once
// Analytic primitives of the synthetic world (issue 3): oriented boxes, spheres and capped
// cylinders, with exact ray intersection. Ground truth is analytic; the GT mesh tessellates the
// same primitives finely (scene.h).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>

namespace dg::synth {

struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d dir;      ///< unit length
  Eigen::Vector3d inv_dir;  ///< 1 / dir per component (inf for 0)
  Ray(const Eigen::Vector3d& o, const Eigen::Vector3d& d) : origin(o), dir(d) {
    inv_dir = d.cwiseInverse();
  }
};

struct Aabb {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d max = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void Extend(const Eigen::Vector3d& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  void Extend(const Aabb& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  Eigen::Vector3d Center() const { return 0.5 * (min + max); }
  /// Slab test: entry distance if the ray hits within [0, t_max], else +inf.
  double Entry(const Ray& ray, double t_max) const;
};

enum class PrimitiveType : std::uint8_t { kBox, kSphere, kCylinder };

/// One solid. `T_w_p` places the primitive frame in the world: a box spans
/// [-half_extents, half_extents] in it, a cylinder has its axis along local z with
/// |z| <= half_extents.z() and radius `radius`, a sphere is centred at the origin.
struct Primitive {
  PrimitiveType type = PrimitiveType::kBox;
  Eigen::Isometry3d T_w_p = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_p_w = Eigen::Isometry3d::Identity();  ///< inverse of T_w_p, cached
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();
  double radius = 0.0;
  std::uint32_t material = 0;  ///< index of this solid's material in the scene
  bool inside_out = false;     ///< a box seen from inside (a room's enclosure): normals point in
  /// Boxes: faces that go into the GT mesh, bit 2*axis + (1 for the + face), e.g. 1 << 5 = top
  /// only (street ground tiles, whose other faces are buried).
  std::uint8_t mesh_faces = 0x3F;
  Aabb bounds;  ///< world-space bounds

  static Primitive Box(const Eigen::Isometry3d& T_w_p, const Eigen::Vector3d& half_extents,
                       std::uint32_t material);
  static Primitive Sphere(const Eigen::Vector3d& centre, double radius, std::uint32_t material);
  /// Capped cylinder with axis along the z axis of T_w_p.
  static Primitive Cylinder(const Eigen::Isometry3d& T_w_p, double radius, double half_height,
                            std::uint32_t material);
};

struct Hit {
  double t = std::numeric_limits<double>::infinity();  ///< distance along the ray, metres
  Eigen::Vector3d normal_w = Eigen::Vector3d::Zero();  ///< outward unit normal, world frame
  int primitive = -1;                                  ///< index in the scene, -1 = miss
};

/// True when world point `p_w` lies strictly inside the solid (for an inside-out box: outside it).
bool Contains(const Primitive& p, const Eigen::Vector3d& p_w);

/// Nearest intersection of `ray` with `p` at t in (t_min, hit->t); updates `hit` and returns true
/// when closer than the current hit.
bool Intersect(const Primitive& p, const Ray& ray, double t_min, Hit* hit);

}  // namespace dg::synth
