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
  result.keep.resize(points.size());
  result.removed = FilterPoints(points.data(), depth.data(), points.size(), fx, result.keep.data(),
                                &result.active_cubes);
  return result;
}

std::size_t Sorf::FilterPoints(const Eigen::Vector3f* points, const float* depth, std::size_t n,
                               double fx, std::uint8_t* keep,
                               std::vector<Eigen::Vector3i>* active_cubes) {
  if (n == 0) return 0;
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
    // Stop counting once enough neighbours are active: only the test below uses the count.
    const int need = options_.min_active_neighbours;
    int active = 0;
    for (int dz = -1; dz <= 1 && active < need; ++dz) {
      for (int dy = -1; dy <= 1 && active < need; ++dy) {
        for (int dx = -1; dx <= 1 && active < need; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const Cell* nb = find(Pack(x + dx, y + dy, z + dz));
          active += nb && nb->state == 2;
        }
      }
    }
    if (active >= need) cell.state = 3;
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
  if (active_cubes) {
    active_cubes->clear();
    for (const Cell& cell : table_) {
      if (cell.state == 2) active_cubes->push_back(unpack(cell.key).cast<int>());
    }
  }
  last_key = kEmpty;
  std::uint8_t kept_state = 0;
  std::size_t removed = 0;
  for (std::size_t p = 0; p < n; ++p) {
    if (point_key_[p] != last_key) {
      last_key = point_key_[p];
      const std::uint8_t s = find(last_key)->state;
      kept_state = s == 2 || s == 3;
    }
    keep[p] = kept_state;
    removed += !kept_state;
  }
  return removed;
}

std::size_t Sorf::FilterDepth(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c,
                              std::vector<Eigen::Vector3i>* active_cubes) {
  cv::Mat& depth = *depth_m;
  const int width = depth.cols, height = depth.rows;
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  // Room for every pixel, filled up to n (no per-point growth checks).
  if (points_.size() < pixels) {
    points_.resize(pixels);
    depths_.resize(pixels);
    pixels_.resize(pixels);
    keep_.resize(pixels);
  }
  // (u - cx) / fx per column and (v - cy) / fy per row, each rounded to float once: the same
  // values as computing them per pixel.
  column_x_.resize(static_cast<std::size_t>(width));
  for (int u = 0; u < width; ++u) {
    column_x_[static_cast<std::size_t>(u)] = static_cast<float>((u - camera.cx) / camera.fx);
  }
  const Eigen::Matrix3f R = T_w_c.linear().cast<float>();
  const Eigen::Vector3f t = T_w_c.translation().cast<float>();
  std::size_t n = 0;
  for (int v = 0; v < height; ++v) {
    const float* row = depth.ptr<float>(v);
    const float y = static_cast<float>((v - camera.cy) / camera.fy);
    for (int u = 0; u < width; ++u) {
      const float z = row[u];
      if (!(z > 0.0f) || !std::isfinite(z)) continue;
      const Eigen::Vector3f p_c(column_x_[static_cast<std::size_t>(u)] * z, y * z, z);
      points_[n] = R * p_c + t;
      depths_[n] = z;
      pixels_[n] = v * width + u;
      ++n;
    }
  }
  const std::size_t removed =
      FilterPoints(points_.data(), depths_.data(), n, camera.fx, keep_.data(), active_cubes);
  for (std::size_t i = 0; i < n; ++i) {
    if (!keep_[i]) depth.ptr<float>(pixels_[i] / width)[pixels_[i] % width] = NAN;
  }
  return removed;
}

}  // namespace dg::mapping
