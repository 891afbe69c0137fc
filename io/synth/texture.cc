#include "io/synth/texture.h"

#include <algorithm>
#include <cmath>

namespace dg::synth {

std::uint32_t HashCell(std::int64_t x, std::int64_t y, std::int64_t z, std::uint32_t seed) {
  std::uint32_t h = seed * 0x9E3779B9u;
  for (std::int64_t v : {x, y, z}) {
    h ^= static_cast<std::uint32_t>(v) + 0x7F4A7C15u + (h << 6) + (h >> 2);
    h ^= h >> 16;
    h *= 0x7FEB352Du;
    h ^= h >> 15;
    h *= 0x846CA68Bu;
    h ^= h >> 16;
  }
  return h;
}

namespace {

double CellValue(const Eigen::Vector3d& p, double cell, std::uint32_t seed) {
  const auto x = static_cast<std::int64_t>(std::floor(p.x() / cell));
  const auto y = static_cast<std::int64_t>(std::floor(p.y() / cell));
  const auto z = static_cast<std::int64_t>(std::floor(p.z() / cell));
  return (HashCell(x, y, z, seed) & 0xFFFF) / 65535.0;
}

// 1 when the footprint is well below the cell, fading to 0 at half a cell.
double Detail(double cell, double footprint_m) {
  return std::clamp(2.0 - 4.0 * footprint_m / cell, 0.0, 1.0);
}

}  // namespace

Eigen::Vector3d Shade(const Material& m, const Eigen::Vector3d& p_w, double footprint_m) {
  // Offsets keep the cell grids of the two octaves from sharing edges.
  const double coarse_cell = 4.0 * m.cell_size_m;
  const double coarse = CellValue(p_w + Eigen::Vector3d(0.013, 0.029, 0.007), coarse_cell, m.seed);
  const double fine = CellValue(p_w, m.cell_size_m, m.seed ^ 0xA5A5A5A5u);
  const double wc = Detail(coarse_cell, footprint_m);
  const double wf = Detail(m.cell_size_m, footprint_m);
  const double pattern = 0.5 * (0.5 + wc * (coarse - 0.5)) + 0.5 * (0.5 + wf * (fine - 0.5));
  const double k = (1.0 - m.contrast) + m.contrast * 2.0 * pattern;  // mean 1
  return (m.albedo_rgb * k).cwiseMin(1.0);
}

}  // namespace dg::synth
