#include "mapping/sorf.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dg::mapping {

namespace {

constexpr std::int64_t kEmpty = INT64_MIN;
constexpr int kBits = 21;  // per axis: cubes in [-2^20, 2^20) (84 km at 8 cm)
constexpr std::int64_t kMask = (std::int64_t{1} << kBits) - 1;
constexpr std::int64_t kOffset = std::int64_t{1} << (kBits - 1);

std::int64_t Pack(std::int64_t x, std::int64_t y, std::int64_t z) {
  return ((x + kOffset) & kMask) | (((y + kOffset) & kMask) << kBits) |
         (((z + kOffset) & kMask) << (2 * kBits));
}

// floor() without a libm call (the default x86-64 target has no SSE4.1 round instruction).
inline std::int64_t FastFloor(double x) {
  const auto i = static_cast<std::int64_t>(x);
  return i - (x < static_cast<double>(i));
}

std::uint64_t Hash(std::int64_t key) {
  std::uint64_t h = static_cast<std::uint64_t>(key);
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdULL;
  h ^= h >> 33;
  return h;
}

}  // namespace

void SorfOptions::Check() const {
  auto fail = [](const char* key, const char* why) {
    throw InputError(ErrorContext{"", 0, key}, why);
  };
  if (!(cube_size_m > 0.0)) fail("sorf.cube_size_m", "must be positive");
  if (!(active_fraction >= 0.0)) fail("sorf.active_fraction", "must be >= 0");
  if (min_points < 1) fail("sorf.min_points", "must be >= 1");
  if (min_active_neighbours < 0 || min_active_neighbours > 26) {
    fail("sorf.min_active_neighbours", "must be in [0, 26]");
  }
  if (min_component_points < 0) fail("sorf.min_component_points", "must be >= 0");
}

Sorf::Sorf(const SorfOptions& options) : options_(options) { options_.Check(); }

SorfResult Sorf::Filter(const std::vector<Eigen::Vector3f>& points, const std::vector<float>& depth,
                        double fx) {
  SorfResult result;
  const std::size_t n = points.size();
  result.keep.assign(n, 0);
  if (n == 0) return result;
  // Pass 1: count points per cube. Neighbouring pixels mostly share a cube, so the last cube is
  // remembered; the open-addressing table grows to stay at most half full.
  point_key_.resize(n);
  // Start at the previous frame's table size: consecutive frames see similar numbers of cubes.
  std::size_t size = std::max<std::size_t>(4096, table_.size());
  table_.assign(size, Cell{kEmpty, 0, 0.0f, 0, 0});
  std::size_t used = 0;
  std::size_t mask = size - 1;
  auto slot_of = [&](std::int64_t key) {
    std::size_t i = Hash(key) & mask;
    while (table_[i].key != kEmpty && table_[i].key != key) i = (i + 1) & mask;
    return i;
  };
  auto grow = [&] {
    std::vector<Cell> old;
    old.swap(table_);
    size *= 2;
    mask = size - 1;
    table_.assign(size, Cell{kEmpty, 0, 0.0f, 0, 0});
    for (const Cell& c : old) {
      if (c.key != kEmpty) table_[slot_of(c.key)] = c;
    }
  };
  const double inv_c = 1.0 / options_.cube_size_m;
  std::int64_t last_key = kEmpty;
  std::size_t last_slot = 0;
  for (std::size_t p = 0; p < n; ++p) {
    const std::int64_t key =
        Pack(FastFloor(points[p].x() * inv_c), FastFloor(points[p].y() * inv_c),
             FastFloor(points[p].z() * inv_c));
    point_key_[p] = key;
    if (key != last_key) {
      last_slot = slot_of(key);
      if (table_[last_slot].key == kEmpty) {
        if (2 * (used + 1) > size) {
          grow();
          last_slot = slot_of(key);
        }
        table_[last_slot].key = key;
        ++used;
      }
      last_key = key;
    }
    ++table_[last_slot].count;
    table_[last_slot].depth_sum += depth[p];
  }
  auto find = [&](std::int64_t key) -> Cell* {
    const std::size_t i = slot_of(key);
    return table_[i].key == key ? &table_[i] : nullptr;
  };
  // Pass 2: active or potential, by the density-scaled threshold.
  const double cf = options_.cube_size_m * fx;
  for (Cell& cell : table_) {
    if (cell.key == kEmpty) continue;
    const double z = std::max(1e-3, static_cast<double>(cell.depth_sum) / cell.count);
    const double expected = (cf / z) * (cf / z);
    const double thresh =
        std::max<double>(options_.min_points, options_.active_fraction * expected);
    cell.state = cell.count >= thresh ? 2 : 1;
  }
  // Pass 3: a potential cube survives with enough active neighbours.
  for (Cell& cell : table_) {
    if (cell.state != 1) continue;
    const std::int64_t k = cell.key;
    const std::int64_t x = (k & kMask) - kOffset, y = ((k >> kBits) & kMask) - kOffset,
                       z = ((k >> (2 * kBits)) & kMask) - kOffset;
    int active = 0;
    for (int dz = -1; dz <= 1 && active < options_.min_active_neighbours; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const Cell* nb = find(Pack(x + dx, y + dy, z + dz));
          active += nb && nb->state == 2;
        }
      }
    }
    if (active >= options_.min_active_neighbours) cell.state = 3;
  }
  // Pass 4: drop 26-connected groups of kept cubes that hold few points.
  auto unpack = [](std::int64_t k) {
    return Eigen::Matrix<std::int64_t, 3, 1>((k & kMask) - kOffset,
                                             ((k >> kBits) & kMask) - kOffset,
                                             ((k >> (2 * kBits)) & kMask) - kOffset);
  };
  if (options_.min_component_points > 0) {
    // A cube holding min_component_points itself is in a big enough group: no search. From every
    // other kept cube, search its group until it holds enough points or meets a cube already
    // known to be in a big group; a group searched to the end without either is dropped whole.
    constexpr std::uint32_t kUndecided = 0, kBig = 1, kSmall = 2;
    auto kept = [](const Cell& c) { return c.state == 2 || c.state == 3; };
    for (Cell& c : table_) {
      c.component = kept(c) && c.count >= options_.min_component_points ? kBig : kUndecided;
    }
    for (std::size_t i = 0; i < table_.size(); ++i) {
      Cell& seed = table_[i];
      if (!kept(seed) || seed.component != kUndecided) continue;
      members_.assign(1, static_cast<std::uint32_t>(i));
      seed.component = kSmall;  // provisional: marks "visited" during the search
      long points_in_group = seed.count;
      bool big = false;
      for (std::size_t m = 0; m < members_.size() && !big; ++m) {
        const auto q = unpack(table_[members_[m]].key);
        for (int dz = -1; dz <= 1 && !big; ++dz) {
          for (int dy = -1; dy <= 1 && !big; ++dy) {
            for (int dx = -1; dx <= 1 && !big; ++dx) {
              Cell* nb = find(Pack(q.x() + dx, q.y() + dy, q.z() + dz));
              if (!nb || !kept(*nb) || nb == &table_[members_[m]]) continue;
              if (nb->component == kBig) {
                big = true;
              } else if (nb->component == kUndecided) {
                nb->component = kSmall;
                members_.push_back(static_cast<std::uint32_t>(nb - table_.data()));
                points_in_group += nb->count;
                big = points_in_group >= options_.min_component_points;
              }
            }
          }
        }
      }
      for (std::uint32_t c : members_) {
        table_[c].component = big ? kBig : kSmall;
        if (!big) table_[c].state = 4;
      }
    }
  }
  for (const Cell& cell : table_) {
    if (cell.state == 2) result.active_cubes.push_back(unpack(cell.key).cast<int>());
  }
  last_key = kEmpty;
  std::uint8_t state = 0;
  for (std::size_t p = 0; p < n; ++p) {
    if (point_key_[p] != last_key) {
      last_key = point_key_[p];
      state = find(last_key)->state;
    }
    const std::uint8_t s = state;
    result.keep[p] = s == 2 || s == 3;
    result.removed += !result.keep[p];
  }
  return result;
}

std::size_t Sorf::FilterDepth(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c,
                              std::vector<Eigen::Vector3i>* active_cubes) {
  cv::Mat& depth = *depth_m;
  points_.clear();
  depths_.clear();
  pixels_.clear();
  const Eigen::Matrix3f R = T_w_c.linear().cast<float>();
  const Eigen::Vector3f t = T_w_c.translation().cast<float>();
  for (int v = 0; v < depth.rows; ++v) {
    const float* row = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u) {
      const float z = row[u];
      if (!(z > 0.0f) || !std::isfinite(z)) continue;
      const Eigen::Vector3f p_c(static_cast<float>((u - camera.cx) / camera.fx) * z,
                                static_cast<float>((v - camera.cy) / camera.fy) * z, z);
      points_.push_back(R * p_c + t);
      depths_.push_back(z);
      pixels_.push_back(v * depth.cols + u);
    }
  }
  SorfResult r = Filter(points_, depths_, camera.fx);
  for (std::size_t i = 0; i < pixels_.size(); ++i) {
    if (!r.keep[i]) depth.ptr<float>(pixels_[i] / depth.cols)[pixels_[i] % depth.cols] = NAN;
  }
  if (active_cubes) *active_cubes = std::move(r.active_cubes);
  return r.removed;
}

}  // namespace dg::mapping
