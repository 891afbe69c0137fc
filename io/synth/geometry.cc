#include "io/synth/geometry.h"

#include <algorithm>
#include <cmath>

namespace dg::synth {

double Aabb::Entry(const Ray& ray, double t_max) const {
  double t0 = 0.0;
  double t1 = t_max;
  for (int a = 0; a < 3; ++a) {
    double ta = (min[a] - ray.origin[a]) * ray.inv_dir[a];
    double tb = (max[a] - ray.origin[a]) * ray.inv_dir[a];
    if (ta > tb) std::swap(ta, tb);
    // NaN (0 * inf when the origin lies on a slab plane) leaves t0/t1 unchanged.
    t0 = ta > t0 ? ta : t0;
    t1 = tb < t1 ? tb : t1;
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0;
}

namespace {

Aabb TransformedBox(const Eigen::Isometry3d& T_w_p, const Eigen::Vector3d& half) {
  // Bounds of a rotated box: centre +- |R| * half.
  Aabb box;
  const Eigen::Vector3d extent = T_w_p.linear().cwiseAbs() * half;
  box.min = T_w_p.translation() - extent;
  box.max = T_w_p.translation() + extent;
  return box;
}

}  // namespace

Primitive Primitive::Box(const Eigen::Isometry3d& T_w_p, const Eigen::Vector3d& half_extents,
                         std::uint32_t material) {
  Primitive p;
  p.type = PrimitiveType::kBox;
  p.T_w_p = T_w_p;
  p.T_p_w = T_w_p.inverse();
  p.half_extents = half_extents;
  p.material = material;
  p.bounds = TransformedBox(T_w_p, half_extents);
  return p;
}

Primitive Primitive::Sphere(const Eigen::Vector3d& centre, double radius, std::uint32_t material) {
  Primitive p;
  p.type = PrimitiveType::kSphere;
  p.T_w_p = Eigen::Isometry3d::Identity();
  p.T_w_p.translation() = centre;
  p.T_p_w = p.T_w_p.inverse();
  p.radius = radius;
  p.half_extents = Eigen::Vector3d::Constant(radius);
  p.material = material;
  p.bounds = TransformedBox(p.T_w_p, p.half_extents);
  return p;
}

Primitive Primitive::Cylinder(const Eigen::Isometry3d& T_w_p, double radius, double half_height,
                              std::uint32_t material) {
  Primitive p;
  p.type = PrimitiveType::kCylinder;
  p.T_w_p = T_w_p;
  p.T_p_w = T_w_p.inverse();
  p.radius = radius;
  p.half_extents = Eigen::Vector3d(radius, radius, half_height);
  p.material = material;
  p.bounds = TransformedBox(T_w_p, p.half_extents);
  return p;
}

namespace {

bool IntersectBox(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                  double t_min, double t_max, double* t_out, Eigen::Vector3d* n_p) {
  double t0 = -std::numeric_limits<double>::infinity();
  double t1 = std::numeric_limits<double>::infinity();
  int axis0 = 0;
  double sign0 = 1.0;
  int axis1 = 0;
  double sign1 = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double h = p.half_extents[a];
    if (std::abs(d[a]) < 1e-15) {
      if (o[a] < -h || o[a] > h) return false;
      continue;
    }
    const double inv = 1.0 / d[a];
    double ta = (-h - o[a]) * inv;  // plane at -h
    double tb = (h - o[a]) * inv;   // plane at +h
    double sa = -1.0;
    double sb = 1.0;
    if (ta > tb) {
      std::swap(ta, tb);
      std::swap(sa, sb);
    }
    if (ta > t0) {
      t0 = ta;
      axis0 = a;
      sign0 = sa;
    }
    if (tb < t1) {
      t1 = tb;
      axis1 = a;
      sign1 = sb;
    }
    if (t0 > t1) return false;
  }
  double t;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  if (t0 > t_min) {
    t = t0;
    n[axis0] = sign0;
  } else if (t1 > t_min) {  // origin inside the box: exit face
    t = t1;
    n[axis1] = sign1;
  } else {
    return false;
  }
  if (t >= t_max) return false;
  *t_out = t;
  *n_p = n;
  return true;
}

bool IntersectSphere(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                     double t_min, double t_max, double* t_out, Eigen::Vector3d* n_p) {
  const double b = o.dot(d);
  const double c = o.squaredNorm() - p.radius * p.radius;
  const double disc = b * b - c;
  if (disc < 0.0) return false;
  const double s = std::sqrt(disc);
  double t = -b - s;
  if (t <= t_min) t = -b + s;
  if (t <= t_min || t >= t_max) return false;
  *t_out = t;
  *n_p = (o + t * d) / p.radius;
  return true;
}

bool IntersectCylinder(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                       double t_min, double t_max, double* t_out, Eigen::Vector3d* n_p) {
  const double h = p.half_extents.z();
  const double r2 = p.radius * p.radius;
  double best = t_max;
  Eigen::Vector3d best_n;
  bool found = false;
  // Side: (ox + t dx)^2 + (oy + t dy)^2 = r^2.
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-15) {
    const double b = o.x() * d.x() + o.y() * d.y();
    const double c = o.x() * o.x() + o.y() * o.y() - r2;
    const double disc = b * b - a * c;
    if (disc >= 0.0) {
      const double s = std::sqrt(disc);
      for (double t : {(-b - s) / a, (-b + s) / a}) {
        if (t <= t_min || t >= best) continue;
        const double z = o.z() + t * d.z();
        if (std::abs(z) > h) continue;
        best = t;
        best_n = Eigen::Vector3d(o.x() + t * d.x(), o.y() + t * d.y(), 0.0) / p.radius;
        found = true;
        break;
      }
    }
  }
  // Caps at z = +-h.
  if (std::abs(d.z()) > 1e-15) {
    for (double zc : {-h, h}) {
      const double t = (zc - o.z()) / d.z();
      if (t <= t_min || t >= best) continue;
      const double x = o.x() + t * d.x();
      const double y = o.y() + t * d.y();
      if (x * x + y * y > r2) continue;
      best = t;
      best_n = Eigen::Vector3d(0.0, 0.0, zc > 0 ? 1.0 : -1.0);
      found = true;
    }
  }
  if (!found) return false;
  *t_out = best;
  *n_p = best_n;
  return true;
}

}  // namespace

bool Intersect(const Primitive& p, const Ray& ray, double t_min, Hit* hit) {
  // Work in the primitive frame; rotations preserve t.
  const Eigen::Vector3d o = p.T_p_w * ray.origin;
  const Eigen::Vector3d d = p.T_p_w.linear() * ray.dir;
  double t = 0.0;
  Eigen::Vector3d n_p;
  bool ok = false;
  switch (p.type) {
    case PrimitiveType::kBox:
      ok = IntersectBox(p, o, d, t_min, hit->t, &t, &n_p);
      break;
    case PrimitiveType::kSphere:
      ok = IntersectSphere(p, o, d, t_min, hit->t, &t, &n_p);
      break;
    case PrimitiveType::kCylinder:
      ok = IntersectCylinder(p, o, d, t_min, hit->t, &t, &n_p);
      break;
  }
  if (!ok) return false;
  hit->t = t;
  hit->normal_w = p.T_w_p.linear() * (p.inside_out ? -n_p : n_p);
  return true;
}

bool Contains(const Primitive& p, const Eigen::Vector3d& p_w) {
  const Eigen::Vector3d q = p.T_p_w * p_w;
  bool inside = false;
  switch (p.type) {
    case PrimitiveType::kBox:
      inside = (q.cwiseAbs() - p.half_extents).maxCoeff() < 0.0;
      break;
    case PrimitiveType::kSphere:
      inside = q.norm() < p.radius;
      break;
    case PrimitiveType::kCylinder:
      inside = std::abs(q.z()) < p.half_extents.z() && q.head<2>().norm() < p.radius;
      break;
  }
  return p.inside_out ? !inside : inside;
}

}  // namespace dg::synth
