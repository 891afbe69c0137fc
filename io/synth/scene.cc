#include "io/synth/scene.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <unordered_map>

namespace dg::synth {

int Scene::Add(Primitive primitive, const Material& material) {
  primitive.material = static_cast<std::uint32_t>(materials_.size());
  materials_.push_back(material);
  primitives_.push_back(primitive);
  bounds_.Extend(primitive.bounds);
  return static_cast<int>(primitives_.size()) - 1;
}

void Scene::Finalize() { bvh_ = Bvh(primitives_); }

bool Scene::InsideAnySolid(const Eigen::Vector3d& p_w, int ignore) const {
  bool inside = false;
  // Enclosures contain everything that is outside them: test them directly.
  for (std::size_t i = 0; i < primitives_.size() && !inside; ++i) {
    if (primitives_[i].inside_out && static_cast<int>(i) != ignore) {
      inside = Contains(primitives_[i], p_w);
    }
  }
  if (inside) return true;
  bvh_.ForEachContaining(p_w, [&](int i) {
    if (!inside && i != ignore && !primitives_[i].inside_out)
      inside = Contains(primitives_[i], p_w);
  });
  return inside;
}

namespace {

// Collects triangles of one primitive in its local frame; the caller transforms and culls.
struct LocalMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> faces;  // counter-clockwise seen from outside
  int AddVertex(const Eigen::Vector3d& v) {
    vertices.push_back(v);
    return static_cast<int>(vertices.size()) - 1;
  }
};

// A planar grid: origin + s*u + t*v for s, t in [0, 1], normal u x v.
void AddGrid(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
             double max_edge, LocalMesh* mesh) {
  const int nu = std::max(1, static_cast<int>(std::ceil(u.norm() / max_edge)));
  const int nv = std::max(1, static_cast<int>(std::ceil(v.norm() / max_edge)));
  const int base = static_cast<int>(mesh->vertices.size());
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i <= nu; ++i) {
      mesh->AddVertex(origin + u * (static_cast<double>(i) / nu) +
                      v * (static_cast<double>(j) / nv));
    }
  }
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const int a = base + j * (nu + 1) + i;
      const int b = a + 1;
      const int c = a + (nu + 1);
      const int d = c + 1;
      mesh->faces.emplace_back(a, b, d);
      mesh->faces.emplace_back(a, d, c);
    }
  }
}

int SegmentsForSagitta(double radius, double max_sagitta) {
  const double step = 2.0 * std::acos(std::max(-1.0, 1.0 - max_sagitta / radius));
  return std::max(8, static_cast<int>(std::ceil(2.0 * M_PI / step)));
}

LocalMesh Tessellate(const Primitive& p, double max_edge, double max_sagitta) {
  LocalMesh m;
  const Eigen::Vector3d h = p.half_extents;
  switch (p.type) {
    case PrimitiveType::kBox: {
      for (int axis = 0; axis < 3; ++axis) {
        const int a1 = (axis + 1) % 3;
        const int a2 = (axis + 2) % 3;
        for (double sign : {-1.0, 1.0}) {
          if (!(p.mesh_faces & (1u << (2 * axis + (sign > 0 ? 1 : 0))))) continue;
          Eigen::Vector3d origin = -h;
          origin[axis] = sign * h[axis];
          Eigen::Vector3d u = Eigen::Vector3d::Zero();
          Eigen::Vector3d v = Eigen::Vector3d::Zero();
          u[a1] = 2.0 * h[a1];
          v[a2] = 2.0 * h[a2];
          // u x v points along +axis; swap for the -axis face.
          if (sign < 0) std::swap(u, v);
          AddGrid(origin, u, v, max_edge, &m);
        }
      }
      break;
    }
    case PrimitiveType::kSphere: {
      const int n_lon = SegmentsForSagitta(p.radius, max_sagitta);
      const int n_lat = std::max(4, n_lon / 2);
      for (int i = 0; i <= n_lat; ++i) {
        const double theta = M_PI * i / n_lat;
        for (int j = 0; j < n_lon; ++j) {
          const double phi = 2.0 * M_PI * j / n_lon;
          m.AddVertex(p.radius * Eigen::Vector3d(std::sin(theta) * std::cos(phi),
                                                 std::sin(theta) * std::sin(phi), std::cos(theta)));
        }
      }
      for (int i = 0; i < n_lat; ++i) {
        for (int j = 0; j < n_lon; ++j) {
          const int a = i * n_lon + j;
          const int b = i * n_lon + (j + 1) % n_lon;
          const int c = (i + 1) * n_lon + j;
          const int d = (i + 1) * n_lon + (j + 1) % n_lon;
          if (i > 0) m.faces.emplace_back(a, c, b);
          if (i < n_lat - 1) m.faces.emplace_back(b, c, d);
        }
      }
      break;
    }
    case PrimitiveType::kCylinder: {
      const int n = SegmentsForSagitta(p.radius, max_sagitta);
      const int nz = std::max(1, static_cast<int>(std::ceil(2.0 * h.z() / max_edge)));
      for (int k = 0; k <= nz; ++k) {
        const double z = -h.z() + 2.0 * h.z() * k / nz;
        for (int j = 0; j < n; ++j) {
          const double phi = 2.0 * M_PI * j / n;
          m.AddVertex(Eigen::Vector3d(p.radius * std::cos(phi), p.radius * std::sin(phi), z));
        }
      }
      for (int k = 0; k < nz; ++k) {
        for (int j = 0; j < n; ++j) {
          const int a = k * n + j;
          const int b = k * n + (j + 1) % n;
          const int c = a + n;
          const int d = b + n;
          m.faces.emplace_back(a, b, d);
          m.faces.emplace_back(a, d, c);
        }
      }
      for (double sign : {-1.0, 1.0}) {
        const int centre = m.AddVertex(Eigen::Vector3d(0, 0, sign * h.z()));
        const int ring = sign < 0 ? 0 : nz * n;
        for (int j = 0; j < n; ++j) {
          const int a = ring + j;
          const int b = ring + (j + 1) % n;
          if (sign > 0) {
            m.faces.emplace_back(centre, a, b);
          } else {
            m.faces.emplace_back(centre, b, a);
          }
        }
      }
      break;
    }
  }
  return m;
}

}  // namespace

Mesh Scene::GroundTruthMesh(double max_edge_m, double max_sagitta_m) const {
  Mesh mesh;
  constexpr double kProbe = 1e-4;  // metres off the surface, along the outward normal
  for (std::size_t pi = 0; pi < primitives_.size(); ++pi) {
    const Primitive& p = primitives_[pi];
    const LocalMesh local = Tessellate(p, max_edge_m, max_sagitta_m);
    std::vector<int> remap(local.vertices.size(), -1);
    for (const Eigen::Vector3i& f : local.faces) {
      const Eigen::Vector3d a = p.T_w_p * local.vertices[f[0]];
      const Eigen::Vector3d b = p.T_w_p * local.vertices[f[1]];
      const Eigen::Vector3d c = p.T_w_p * local.vertices[f[2]];
      Eigen::Vector3d n = (b - a).cross(c - a);
      if (n.norm() < 1e-14) continue;
      n.normalize();
      if (p.inside_out) n = -n;
      const Eigen::Vector3d probe = (a + b + c) / 3.0 + kProbe * n;
      if (InsideAnySolid(probe, static_cast<int>(pi))) continue;
      Eigen::Vector3i out;
      for (int k = 0; k < 3; ++k) {
        int& r = remap[f[k]];
        if (r < 0) {
          r = static_cast<int>(mesh.vertices.size());
          mesh.vertices.push_back((p.T_w_p * local.vertices[f[k]]).cast<float>());
        }
        out[k] = r;
      }
      if (p.inside_out) std::swap(out[1], out[2]);
      mesh.faces.push_back(out);
    }
  }
  return mesh;
}

namespace {

Eigen::Isometry3d Placed(double x, double y, double z, double yaw_rad = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

class MaterialMaker {
 public:
  explicit MaterialMaker(std::uint32_t seed) : rng_(seed) {}
  Material Make(double cell_size_m, double contrast = 0.8) {
    std::uniform_real_distribution<double> u(0.35, 0.95);
    Material m;
    m.seed = static_cast<std::uint32_t>(rng_());
    m.albedo_rgb = Eigen::Vector3d(u(rng_), u(rng_), u(rng_));
    std::uniform_real_distribution<double> s(0.8, 1.25);
    m.cell_size_m = cell_size_m * s(rng_);
    m.contrast = contrast;
    return m;
  }
  std::mt19937& rng() { return rng_; }

 private:
  std::mt19937 rng_;
};

}  // namespace

Scene BuildRoom(std::uint32_t seed) {
  Scene scene;
  MaterialMaker mat(seed);
  const double hx = 3.0, hy = 2.5, hz = 1.4;
  Primitive room = Primitive::Box(Placed(0, 0, hz), Eigen::Vector3d(hx, hy, hz), 0);
  room.inside_out = true;
  scene.Add(room, mat.Make(0.05));

  // Staircase against the wall x = -3: six solid steps, 0.25 m deep, 0.18 m rise, sharp edges.
  for (int i = 0; i < 6; ++i) {
    const double height = 0.18 * (6 - i);
    scene.Add(Primitive::Box(Placed(-hx + 0.125 + 0.25 * i, 1.9, height / 2),
                             Eigen::Vector3d(0.125, 0.5, height / 2), 0),
              mat.Make(0.03));
  }
  // Table with four legs, a box and a small sphere on it.
  scene.Add(Primitive::Box(Placed(0.8, -0.6, 0.74), Eigen::Vector3d(0.6, 0.4, 0.02), 0),
            mat.Make(0.03));
  for (double sx : {-1.0, 1.0}) {
    for (double sy : {-1.0, 1.0}) {
      scene.Add(
          Primitive::Cylinder(Placed(0.8 + sx * 0.52, -0.6 + sy * 0.32, 0.36), 0.025, 0.36, 0),
          mat.Make(0.02));
    }
  }
  scene.Add(Primitive::Box(Placed(0.55, -0.45, 0.84, 0.3), Eigen::Vector3d(0.1, 0.15, 0.08), 0),
            mat.Make(0.02));
  scene.Add(Primitive::Sphere(Eigen::Vector3d(1.1, -0.8, 0.76 + 0.12), 0.12, 0), mat.Make(0.02));
  // Boxes on the floor, one rotated by 30 degrees.
  scene.Add(Primitive::Box(Placed(1.9, 1.3, 0.25), Eigen::Vector3d(0.3, 0.3, 0.25), 0),
            mat.Make(0.04));
  scene.Add(Primitive::Box(Placed(-0.8, -1.7, 0.2, M_PI / 6), Eigen::Vector3d(0.35, 0.2, 0.2), 0),
            mat.Make(0.04));
  // Spheres and cylinders.
  scene.Add(Primitive::Sphere(Eigen::Vector3d(1.6, -1.6, 0.3), 0.3, 0), mat.Make(0.03));
  scene.Add(Primitive::Cylinder(Placed(-1.8, -0.5, 0.5), 0.18, 0.5, 0), mat.Make(0.03));
  // Gradual curve: a large cylindrical wall section intruding into the corner (x>0, y>0).
  scene.Add(Primitive::Cylinder(Placed(3.7, 3.0, hz), 1.7, hz, 0), mat.Make(0.05));
  // Thin objects: a 1 cm shelf on the wall y = -2.5, poles of 1 cm and 1.2 cm diameter, a frame.
  scene.Add(Primitive::Box(Placed(-0.4, -hy + 0.15, 1.5), Eigen::Vector3d(0.6, 0.15, 0.005), 0),
            mat.Make(0.02));
  scene.Add(Primitive::Cylinder(Placed(2.3, -0.2, 0.75), 0.005, 0.75, 0), mat.Make(0.01));
  scene.Add(Primitive::Cylinder(Placed(-1.2, 0.9, 0.6), 0.006, 0.6, 0), mat.Make(0.01));
  scene.Add(Primitive::Box(Placed(hx - 0.01, -0.8, 1.5), Eigen::Vector3d(0.01, 0.4, 0.3), 0),
            mat.Make(0.02));
  scene.Finalize();
  return scene;
}

namespace {

// Points of the path on a hash grid, to test quickly whether a solid would block the road.
class PathIndex {
 public:
  /// One densified sample of the road surface.
  struct Sample {
    Eigen::Vector3d p;
  };

  PathIndex(const std::vector<Eigen::Vector3d>& path, double cell) : cell_(cell) {
    // Densify to <= 1 m spacing so gaps between samples cannot hide a crossing.
    for (std::size_t i = 0; i + 1 < path.size(); ++i) {
      const double len = (path[i + 1] - path[i]).head<2>().norm();
      const int n = std::max(1, static_cast<int>(std::ceil(len)));
      for (int k = 0; k < n; ++k) Insert({path[i] + (path[i + 1] - path[i]) * (double(k) / n)});
    }
    if (!path.empty()) Insert({path.back()});
  }

  /// Calls `visit(sample)` for the samples within `reach` (per axis) of `c`.
  template <typename Visit>
  void ForEachNear(const Eigen::Vector2d& c, double reach, Visit&& visit) const {
    const int x0 = Key(c.x() - reach), x1 = Key(c.x() + reach);
    const int y0 = Key(c.y() - reach), y1 = Key(c.y() + reach);
    for (int x = x0; x <= x1; ++x) {
      for (int y = y0; y <= y1; ++y) {
        auto it = cells_.find(Pack(x, y));
        if (it == cells_.end()) continue;
        for (const Sample& s : it->second) visit(s);
      }
    }
  }

  /// Minimum horizontal distance from the path to an oriented rectangle (centre, yaw, half sizes).
  double DistanceToRectangle(const Eigen::Vector2d& c, double yaw, const Eigen::Vector2d& half,
                             double search) const {
    double best = std::numeric_limits<double>::infinity();
    const double cs = std::cos(yaw), sn = std::sin(yaw);
    ForEachNear(c, half.norm() + search, [&](const Sample& s) {
      const Eigen::Vector2d d = s.p.head<2>() - c;
      const Eigen::Vector2d local(cs * d.x() + sn * d.y(), -sn * d.x() + cs * d.y());
      best = std::min(best, (local.cwiseAbs() - half).cwiseMax(0.0).norm());
    });
    return best;
  }

 private:
  int Key(double v) const { return static_cast<int>(std::floor(v / cell_)); }
  static std::int64_t Pack(int x, int y) {
    return static_cast<std::int64_t>(
        (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) << 32) |
        static_cast<std::uint32_t>(y));
  }
  void Insert(const Sample& s) { cells_[Pack(Key(s.p.x()), Key(s.p.y()))].push_back(s); }
  double cell_;
  std::unordered_map<std::int64_t, std::vector<Sample>> cells_;
};

// The path's horizontal arc length, and the road surface and heading at any arc length.
class PathFrame {
 public:
  explicit PathFrame(const std::vector<Eigen::Vector3d>& ground_path) : path_(ground_path) {
    xy_.reserve(path_.size());
    for (const auto& p : path_) xy_.push_back(p.head<2>());
    s_.assign(path_.size(), 0.0);
    for (std::size_t i = 1; i < xy_.size(); ++i) s_[i] = s_[i - 1] + (xy_[i] - xy_[i - 1]).norm();
  }
  double total() const { return s_.empty() ? 0.0 : s_.back(); }
  /// The road surface point and the unit tangent at arc length `arc` (clamped to the path).
  void At(double arc, Eigen::Vector3d* pos, Eigen::Vector2d* tangent) const {
    if (path_.size() == 1) {
      *pos = path_[0];
      *tangent = Eigen::Vector2d::UnitX();
      return;
    }
    auto it = std::upper_bound(s_.begin(), s_.end(), arc);
    std::size_t i =
        std::min<std::size_t>(std::max<std::ptrdiff_t>(it - s_.begin(), 1), s_.size() - 1);
    const double seg = std::max(1e-9, s_[i] - s_[i - 1]);
    const double f = std::clamp((arc - s_[i - 1]) / seg, 0.0, 1.0);
    *pos = path_[i - 1] + f * (path_[i] - path_[i - 1]);
    const Eigen::Vector2d d = xy_[i] - xy_[i - 1];
    *tangent = d.norm() > 1e-9 ? Eigen::Vector2d(d.normalized()) : Eigen::Vector2d::UnitX();
  }

 private:
  const std::vector<Eigen::Vector3d>& path_;
  std::vector<Eigen::Vector2d> xy_;
  std::vector<double> s_;
};

// Ground: tiles along the path, each tilted to pass through the road surface at its two ends,
// `tile_half_width` to each side, lengthened at the joints so that turns leave no wedge; the top
// `top_offset_m` above the road surface.
void AddGroundTiles(const PathFrame& path, double tile_half_width, const Material& ground,
                    Scene* scene, double top_offset_m = 0.0) {
  const double tile_step = 5.0;
  std::vector<Eigen::Vector3d> keys;
  for (double arc = 0.0; arc < path.total() + tile_step; arc += tile_step) {
    Eigen::Vector3d p;
    Eigen::Vector2d t;
    path.At(std::min(arc, path.total()), &p, &t);
    if (keys.empty() || (p.head<2>() - keys.back().head<2>()).norm() > 0.5) keys.push_back(p);
  }
  if (keys.size() == 1) keys.push_back(keys[0] + Eigen::Vector3d(1, 0, 0));
  auto heading = [&](std::size_t i) {
    const Eigen::Vector2d d = (keys[i + 1] - keys[i]).head<2>();
    return std::atan2(d.y(), d.x());
  };
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    const Eigen::Vector3d a = keys[i], b = keys[i + 1];
    const double length = (b - a).head<2>().norm();
    const double yaw = heading(i);
    double turn = 0.0;
    for (std::size_t j : {i - 1, i + 1}) {
      if (j + 1 < keys.size() && j < keys.size()) {
        turn = std::max(turn, std::abs(std::remainder(heading(j) - yaw, 2.0 * M_PI)));
      }
    }
    const double extension = 0.5 + tile_half_width * std::tan(std::min(turn, 1.2) / 2.0);
    const double pitch = std::atan2(b.z() - a.z(), length);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitY()))
                     .toRotationMatrix();
    const double thickness = 1.0;
    const double half_length = 0.5 * length / std::cos(pitch) + extension;
    T.translation() = 0.5 * (a + b);
    T.translation() += (top_offset_m - 0.5 * thickness) * T.linear().col(2);
    Primitive tile =
        Primitive::Box(T, Eigen::Vector3d(half_length, tile_half_width, 0.5 * thickness), 0);
    tile.mesh_faces = 1u << 5;  // only the top is ever seen
    scene->Add(tile, ground);
  }
}

}  // namespace

Scene BuildStreet(const std::vector<Eigen::Vector3d>& ground_path, std::uint32_t seed,
                  double road_half_width_m) {
  Scene scene;
  MaterialMaker mat(seed);
  std::mt19937& rng = mat.rng();
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double w = road_half_width_m;
  PathIndex index(ground_path, 10.0);
  const PathFrame path(ground_path);
  const double total = path.total();
  auto at = [&](double arc, Eigen::Vector3d* pos, Eigen::Vector2d* tangent) {
    path.At(arc, pos, tangent);
  };
  // Wide enough to carry the buildings.
  AddGroundTiles(path, w + 16.0, mat.Make(0.08, 0.6), &scene);

  for (double side : {-1.0, 1.0}) {
    // Facades, founded 2 m below the road so that slopes leave no gap under them.
    for (double arc = 0.0; arc < total;) {
      const double length = 8.0 + 12.0 * uni(rng);
      const double depth = 6.0 + 6.0 * uni(rng);
      const double height = 6.0 + 14.0 * uni(rng);
      const double setback = 0.5 + 2.0 * uni(rng);
      Eigen::Vector3d p;
      Eigen::Vector2d t;
      at(arc + 0.5 * length, &p, &t);
      const Eigen::Vector2d n(-t.y(), t.x());
      const Eigen::Vector2d c = p.head<2>() + side * (w + setback + 0.5 * depth) * n;
      const double yaw = std::atan2(t.y(), t.x());
      const Eigen::Vector2d half2(0.5 * length, 0.5 * depth);
      if (index.DistanceToRectangle(c, yaw, half2, w) > w - 0.5) {
        Primitive building =
            Primitive::Box(Placed(c.x(), c.y(), p.z() + 0.5 * height - 1.0, yaw),
                           Eigen::Vector3d(0.5 * length, 0.5 * depth, 0.5 * height + 1.0), 0);
        building.mesh_faces = 0x3F & ~(1u << 4);  // the buried base is never seen
        scene.Add(building, mat.Make(0.15));
      }
      arc += length + 4.0 * uni(rng);
    }
    // Poles and parked boxes between road and facades.
    for (double arc = 5.0 * uni(rng); arc < total; arc += 6.0 + 10.0 * uni(rng)) {
      Eigen::Vector3d p;
      Eigen::Vector2d t;
      at(arc, &p, &t);
      const Eigen::Vector2d n(-t.y(), t.x());
      const double yaw = std::atan2(t.y(), t.x());
      if (uni(rng) < 0.4) {
        const Eigen::Vector2d c = p.head<2>() + side * (w - 0.6) * n;
        if (index.DistanceToRectangle(c, 0.0, Eigen::Vector2d(0.1, 0.1), w) > w - 1.5) {
          scene.Add(Primitive::Cylinder(Placed(c.x(), c.y(), p.z() + 2.0), 0.08, 2.0, 0),
                    mat.Make(0.05));
        }
      } else {
        const Eigen::Vector2d c = p.head<2>() + side * (w - 2.2) * n;
        const Eigen::Vector3d half3(2.0, 0.85, 0.7);
        if (index.DistanceToRectangle(c, yaw, half3.head<2>(), w) > 2.0) {
          scene.Add(Primitive::Box(Placed(c.x(), c.y(), p.z() + half3.z(), yaw), half3, 0),
                    mat.Make(0.06));
        }
      }
    }
  }
  scene.Finalize();
  return scene;
}

Scene BuildHighway(const std::vector<Eigen::Vector3d>& ground_path, std::uint32_t seed) {
  Scene scene;
  MaterialMaker mat(seed);
  std::mt19937& rng = mat.rng();
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double w = 10.0;  // road half-width: two lanes each way
  PathIndex index(ground_path, 10.0);
  const PathFrame path(ground_path);
  const double total = path.total();
  // Asphalt with little texture (as on a real highway, where the near road gives few corners),
  // and textured open land beyond the rails to past the farthest structures, 5 cm lower so that
  // the road covers it.
  constexpr double kFarthestM = 150.0;
  AddGroundTiles(path, w + 1.5, mat.Make(0.1, 0.08), &scene);
  AddGroundTiles(path, kFarthestM + 30.0, mat.Make(0.6, 0.7), &scene, -0.05);

  const Material rail = mat.Make(0.5, 0.15);  // plain metal: few corners
  const Material post = mat.Make(0.5, 0.15);
  for (double side : {-1.0, 1.0}) {
    // Guard rails: a beam 0.3 m high on posts, in 4 m pieces that follow the curve.
    constexpr double kPieceM = 4.0;
    for (double arc = 0.0; arc < total; arc += kPieceM) {
      Eigen::Vector3d p;
      Eigen::Vector2d t;
      path.At(arc + 0.5 * kPieceM, &p, &t);
      const Eigen::Vector2d n(-t.y(), t.x());
      const Eigen::Vector2d c = p.head<2>() + side * (w + 0.5) * n;
      const double yaw = std::atan2(t.y(), t.x());
      if (index.DistanceToRectangle(c, yaw, Eigen::Vector2d(0.5 * kPieceM, 0.1), w) < w - 0.5) {
        continue;  // the path crosses here
      }
      scene.Add(Primitive::Box(Placed(c.x(), c.y(), p.z() + 0.75, yaw),
                               Eigen::Vector3d(0.5 * kPieceM + 0.05, 0.08, 0.15), 0),
                rail);
      scene.Add(Primitive::Cylinder(Placed(c.x(), c.y(), p.z() + 0.3), 0.06, 0.3, 0), post);
    }
    // Lamp and sign posts at the road edge.
    for (double arc = 40.0 * uni(rng); arc < total; arc += 40.0 + 30.0 * uni(rng)) {
      Eigen::Vector3d p;
      Eigen::Vector2d t;
      path.At(arc, &p, &t);
      const Eigen::Vector2d c = p.head<2>() + side * (w + 3.0) * Eigen::Vector2d(-t.y(), t.x());
      if (index.DistanceToRectangle(c, 0.0, Eigen::Vector2d(0.15, 0.15), w) < w - 1.0) continue;
      scene.Add(Primitive::Cylinder(Placed(c.x(), c.y(), p.z() + 4.0), 0.12, 4.0, 0),
                mat.Make(0.05));
    }
    // Sparse structures 20-150 m from the road: barns and halls (boxes), trees (a trunk under a
    // crown), far apart, so that most of what the camera sees is far.
    for (double arc = 30.0 * uni(rng); arc < total; arc += 15.0 + 35.0 * uni(rng)) {
      Eigen::Vector3d p;
      Eigen::Vector2d t;
      path.At(arc, &p, &t);
      const Eigen::Vector2d n(-t.y(), t.x());
      const double distance = 20.0 + (kFarthestM - 20.0) * uni(rng);
      const Eigen::Vector2d c = p.head<2>() + side * distance * n;
      const double yaw = std::atan2(t.y(), t.x()) + 0.6 * (uni(rng) - 0.5);
      if (uni(rng) < 0.55) {
        const Eigen::Vector3d half(5.0 + 12.0 * uni(rng), 4.0 + 8.0 * uni(rng),
                                   0.5 * (5.0 + 20.0 * uni(rng)) + 1.0);
        if (index.DistanceToRectangle(c, yaw, half.head<2>(), w) < w + 5.0) continue;
        Primitive building =
            Primitive::Box(Placed(c.x(), c.y(), p.z() + half.z() - 1.0, yaw), half, 0);
        building.mesh_faces = 0x3F & ~(1u << 4);  // the buried base is never seen
        scene.Add(building, mat.Make(1.2));
      } else {
        const double crown = 2.0 + 3.0 * uni(rng);
        const double trunk = 2.0 + 3.0 * uni(rng);
        if (index.DistanceToRectangle(c, 0.0, Eigen::Vector2d(crown, crown), w) < w + 5.0) continue;
        scene.Add(
            Primitive::Cylinder(Placed(c.x(), c.y(), p.z() + 0.5 * trunk), 0.3, 0.5 * trunk, 0),
            mat.Make(0.1));
        scene.Add(Primitive::Sphere(Eigen::Vector3d(c.x(), c.y(), p.z() + trunk + crown), crown, 0),
                  mat.Make(0.8));
      }
    }
  }
  scene.Finalize();
  return scene;
}

}  // namespace dg::synth
