#pragma once
// Procedural solid textures: a hash of the 3-D cell a surface point lies in, at two scales, so
// every surface carries corners for ORB and no two patches are identical. The finer octave fades
// out when a pixel's footprint exceeds half a cell (a cheap level of detail that avoids aliasing).

#include <Eigen/Core>
#include <cstdint>

namespace dg::synth {

struct Material {
  std::uint32_t seed = 0;
  Eigen::Vector3d albedo_rgb = Eigen::Vector3d::Constant(0.7);  ///< base colour, 0..1
  double cell_size_m = 0.04;  ///< edge of the fine texture cell, metres
  double contrast = 0.8;      ///< 0 = flat colour, 1 = full black-to-white pattern
};

/// 32-bit integer hash (lowbias32 finaliser) of a 3-D cell and a seed.
std::uint32_t HashCell(std::int64_t x, std::int64_t y, std::int64_t z, std::uint32_t seed);

/// Reflectance (RGB, 0..1) of `material` at world point `p_w` seen with pixel footprint
/// `footprint_m` (metres per pixel at that depth).
Eigen::Vector3d Shade(const Material& material, const Eigen::Vector3d& p_w, double footprint_m);

}  // namespace dg::synth
