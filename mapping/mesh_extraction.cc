#include "mapping/mesh_extraction.h"

#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/error.h"
#include "mapping/vdb_types.h"

namespace dg::mapping {

void MeshOptions::Check() const {
  if (!std::isfinite(min_weight) || min_weight < 0.0) {
    throw InputError(ErrorContext{"", 0, "min_weight"},
                     "must be finite and >= 0, got " + std::to_string(min_weight));
  }
}

namespace {

constexpr std::int32_t kInvalid = -1;

struct VertexInfo {
  bool valid = false;
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  Eigen::Vector3f rgb = Eigen::Vector3f::Zero();  // 0..255
};

// Masks one vertex and computes its normal and colour from the 8 corners of its cell.
template <typename TsdfAcc, typename WeightAcc, typename ColorAcc>
VertexInfo EvaluateVertex(const openvdb::Vec3d& index_pos, float min_weight, TsdfAcc& tsdf,
                          WeightAcc& weight, ColorAcc* color) {
  VertexInfo info;
  const openvdb::Coord origin(static_cast<int>(std::floor(index_pos.x())),
                              static_cast<int>(std::floor(index_pos.y())),
                              static_cast<int>(std::floor(index_pos.z())));
  // Corner c = (a, b, e) with a, b, e in {0, 1} stored at index a*4 + b*2 + e.
  std::array<float, 8> value;
  std::array<Color8, 8> rgb;
  for (int c = 0; c < 8; ++c) {
    const openvdb::Coord ijk = origin.offsetBy(c >> 2, (c >> 1) & 1, c & 1);
    if (!tsdf.probeValue(ijk, value[c])) return info;  // unobserved corner
    if (weight.getValue(ijk) < min_weight) return info;
    if (color) rgb[c] = UnpackColor(color->getValue(ijk));
  }
  info.valid = true;
  const Eigen::Vector3d f(std::clamp(index_pos.x() - origin.x(), 0.0, 1.0),
                          std::clamp(index_pos.y() - origin.y(), 0.0, 1.0),
                          std::clamp(index_pos.z() - origin.z(), 0.0, 1.0));
  // Trilinear weights per axis: w(0) = 1 - f, w(1) = f.
  auto wt = [&f](int axis, int bit) { return bit ? f[axis] : 1.0 - f[axis]; };
  Eigen::Vector3d grad = Eigen::Vector3d::Zero();
  Eigen::Vector3d col = Eigen::Vector3d::Zero();
  for (int c = 0; c < 8; ++c) {
    const int a = c >> 2, b = (c >> 1) & 1, e = c & 1;
    const double v = value[c];
    const double sa = a ? 1.0 : -1.0, sb = b ? 1.0 : -1.0, se = e ? 1.0 : -1.0;
    grad.x() += sa * v * wt(1, b) * wt(2, e);
    grad.y() += sb * v * wt(0, a) * wt(2, e);
    grad.z() += se * v * wt(0, a) * wt(1, b);
    if (color) col += wt(0, a) * wt(1, b) * wt(2, e) * rgb[c].cast<double>();
  }
  // Smoother where the neighbourhood is observed: central differences at the 8 corners
  // (a 4^3 stencil), blended trilinearly; the cell's own gradient otherwise.
  Eigen::Vector3d wide = Eigen::Vector3d::Zero();
  bool have_wide = true;
  for (int c = 0; c < 8 && have_wide; ++c) {
    const int a = c >> 2, b = (c >> 1) & 1, e = c & 1;
    const openvdb::Coord ijk = origin.offsetBy(a, b, e);
    Eigen::Vector3d g;
    for (int axis = 0; axis < 3 && have_wide; ++axis) {
      openvdb::Coord plus = ijk, minus = ijk;
      plus[axis] += 1;
      minus[axis] -= 1;
      float vp = 0.0f, vm = 0.0f;
      have_wide = tsdf.probeValue(plus, vp) && tsdf.probeValue(minus, vm);
      g[axis] = 0.5 * (static_cast<double>(vp) - vm);
    }
    wide += wt(0, a) * wt(1, b) * wt(2, e) * g;
  }
  if (have_wide) grad = wide;
  const double norm = grad.norm();
  if (norm > 1e-12) info.normal = (grad / norm).cast<float>();
  info.rgb = col.cast<float>();
  return info;
}

}  // namespace

Mesh ExtractMesh(const TsdfGrid& grid, const MeshOptions& options) {
  options.Check();
  const TsdfGrid::Impl& g = grid.impl();
  openvdb::tools::VolumeToMesh mesher(/*isovalue=*/0.0, /*adaptivity=*/0.0);
  mesher(*g.tsdf);

  const std::size_t point_count = mesher.pointListSize();
  const openvdb::tools::PointList& points = mesher.pointList();
  const openvdb::math::Transform& transform = g.tsdf->transform();
  const bool use_color = options.compute_colors && g.color != nullptr;
  const float min_weight = static_cast<float>(options.min_weight);

  std::vector<VertexInfo> info(point_count);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, point_count, 1024), [&](const auto& r) {
    openvdb::tree::ValueAccessor<const TsdfTree> tsdf(g.tsdf->tree());
    openvdb::tree::ValueAccessor<const WeightTree> weight(g.weight->tree());
    std::unique_ptr<openvdb::tree::ValueAccessor<const ColorTree>> color;
    if (use_color) {
      color = std::make_unique<openvdb::tree::ValueAccessor<const ColorTree>>(g.color->tree());
    }
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const openvdb::Vec3d p(points[i]);
      info[i] = EvaluateVertex(transform.worldToIndex(p), min_weight, tsdf, weight, color.get());
    }
  });

  // Faces: quads split along the shorter diagonal. OpenVDB winds its polygons so that their
  // right-hand normal points towards increasing values, i.e. towards free space (D > 0): kept.
  std::vector<Eigen::Vector3i> faces;
  auto pos = [&points](std::uint32_t i) {
    return Eigen::Vector3f(points[i][0], points[i][1], points[i][2]);
  };
  openvdb::tools::PolygonPoolList& pools = mesher.polygonPoolList();
  for (std::size_t n = 0; n < mesher.polygonPoolListSize(); ++n) {
    const openvdb::tools::PolygonPool& pool = pools[n];
    for (std::size_t q = 0; q < pool.numQuads(); ++q) {
      const openvdb::Vec4I& quad = pool.quad(q);
      if (!info[quad[0]].valid || !info[quad[1]].valid || !info[quad[2]].valid ||
          !info[quad[3]].valid) {
        continue;
      }
      const int a = static_cast<int>(quad[0]), b = static_cast<int>(quad[1]);
      const int c = static_cast<int>(quad[2]), d = static_cast<int>(quad[3]);
      if ((pos(a) - pos(c)).squaredNorm() <= (pos(b) - pos(d)).squaredNorm()) {
        faces.emplace_back(a, b, c);
        faces.emplace_back(a, c, d);
      } else {
        faces.emplace_back(a, b, d);
        faces.emplace_back(b, c, d);
      }
    }
    for (std::size_t t = 0; t < pool.numTriangles(); ++t) {
      const openvdb::Vec3I& tri = pool.triangle(t);
      if (!info[tri[0]].valid || !info[tri[1]].valid || !info[tri[2]].valid) continue;
      faces.emplace_back(static_cast<int>(tri[0]), static_cast<int>(tri[1]),
                         static_cast<int>(tri[2]));
    }
  }

  // Keep only vertices that a face uses, in their original order.
  std::vector<std::int32_t> remap(point_count, kInvalid);
  for (const auto& f : faces) {
    for (int k = 0; k < 3; ++k) remap[f[k]] = 0;
  }
  Mesh mesh;
  for (std::size_t i = 0; i < point_count; ++i) {
    if (remap[i] == kInvalid) continue;
    remap[i] = static_cast<std::int32_t>(mesh.vertices.size());
    mesh.vertices.push_back(pos(static_cast<std::uint32_t>(i)));
    if (options.compute_normals) mesh.normals.push_back(info[i].normal);
    if (use_color) {
      const Eigen::Vector3f& c = info[i].rgb;
      mesh.colors.emplace_back(static_cast<std::uint8_t>(std::clamp(std::lround(c.x()), 0L, 255L)),
                               static_cast<std::uint8_t>(std::clamp(std::lround(c.y()), 0L, 255L)),
                               static_cast<std::uint8_t>(std::clamp(std::lround(c.z()), 0L, 255L)));
    }
  }
  for (auto& f : faces) f = Eigen::Vector3i(remap[f[0]], remap[f[1]], remap[f[2]]);
  mesh.faces = std::move(faces);

  if (options.compute_normals) {
    // Where the gradient vanishes (rare, e.g. symmetric clamped corners), use the area-weighted
    // normal of the adjacent faces.
    std::vector<Eigen::Vector3f> fallback;
    for (const auto& f : mesh.faces) {
      for (int k = 0; k < 3; ++k) {
        if (mesh.normals[f[k]].squaredNorm() > 0.0f) continue;
        if (fallback.empty()) fallback.assign(mesh.vertices.size(), Eigen::Vector3f::Zero());
        const Eigen::Vector3f& p0 = mesh.vertices[f[0]];
        fallback[f[k]] += (mesh.vertices[f[1]] - p0).cross(mesh.vertices[f[2]] - p0);
      }
    }
    for (std::size_t i = 0; i < fallback.size(); ++i) {
      if (mesh.normals[i].squaredNorm() > 0.0f) continue;
      const float n = fallback[i].norm();
      mesh.normals[i] = n > 0.0f ? Eigen::Vector3f(fallback[i] / n) : Eigen::Vector3f::UnitZ();
    }
  }
  return mesh;
}

}  // namespace dg::mapping
