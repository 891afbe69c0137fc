#include "mapping/ray_probe.h"

#include <cmath>

#include "core/error.h"
#include "mapping/vdb_types.h"

namespace dg::mapping {

void RayProbeOptions::Check() const {
  if (!(step_m >= 0.0) || !std::isfinite(step_m)) {
    throw InputError(ErrorContext{"", 0, "step_m"}, "must be >= 0 (0 = a quarter voxel)");
  }
  if (!(min_weight >= 0.0) || !std::isfinite(min_weight)) {
    throw InputError(ErrorContext{"", 0, "min_weight"}, "must be >= 0");
  }
}

struct TsdfProbe::Impl {
  Impl(const TsdfGrid& grid, const RayProbeOptions& o)
      : options(o),
        tsdf(grid.impl().tsdf->getConstAccessor()),
        weight(grid.impl().weight->getConstAccessor()),
        voxel_size_m(grid.voxel_size_m()) {}
  RayProbeOptions options;
  openvdb::FloatGrid::ConstAccessor tsdf;
  openvdb::FloatGrid::ConstAccessor weight;
  double voxel_size_m;
};

TsdfProbe::TsdfProbe(const TsdfGrid& grid, const RayProbeOptions& options) {
  options.Check();
  impl_ = std::make_unique<Impl>(grid, options);
}

TsdfProbe::~TsdfProbe() = default;

std::optional<double> TsdfProbe::Sample(const Eigen::Vector3d& p_w) {
  // Index space: voxel ijk has its centre at (ijk + 0.5) * tau (docs/mapping.md).
  const Eigen::Vector3d q = p_w / impl_->voxel_size_m - Eigen::Vector3d::Constant(0.5);
  const Eigen::Vector3d base = q.array().floor();
  const Eigen::Vector3d f = q - base;
  const openvdb::Coord c0(static_cast<int>(base.x()), static_cast<int>(base.y()),
                          static_cast<int>(base.z()));
  const float min_weight = static_cast<float>(impl_->options.min_weight);
  double value = 0.0;
  for (int corner = 0; corner < 8; ++corner) {
    const int dx = corner & 1, dy = (corner >> 1) & 1, dz = (corner >> 2) & 1;
    const openvdb::Coord c = c0.offsetBy(dx, dy, dz);
    float d = 0.0f;
    if (!impl_->tsdf.probeValue(c, d)) return std::nullopt;  // not observed
    if (min_weight > 0.0f && impl_->weight.getValue(c) < min_weight) return std::nullopt;
    const double w =
        (dx ? f.x() : 1.0 - f.x()) * (dy ? f.y() : 1.0 - f.y()) * (dz ? f.z() : 1.0 - f.z());
    value += w * d;
  }
  return value;
}

std::optional<double> TsdfProbe::ZeroCrossing(const Eigen::Vector3d& origin,
                                              const Eigen::Vector3d& dir, double t_min_m,
                                              double t_max_m) {
  const double step =
      impl_->options.step_m > 0.0 ? impl_->options.step_m : 0.25 * impl_->voxel_size_m;
  std::optional<double> previous;
  double previous_t = t_min_m;
  const int steps = static_cast<int>(std::floor((t_max_m - t_min_m) / step + 1e-9));
  for (int i = 0; i <= steps; ++i) {
    const double t = t_min_m + i * step;
    const std::optional<double> d = Sample(origin + t * dir);
    if (d && previous && *previous >= 0.0 && *d < 0.0) {
      return previous_t + step * (*previous / (*previous - *d));
    }
    previous = d;
    previous_t = t;
  }
  return std::nullopt;
}

}  // namespace dg::mapping
