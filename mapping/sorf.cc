#include "mapping/sorf.h"

#include <algorithm>
#include <cmath>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

// floor(x) of a cube coordinate without a libm call (the default x86-64 target has no SSE4.1
// round instruction). x is first clamped to Pack's range [-2^20, 2^20 - 1] (NaN to -2^20): the
// conversion is always defined, and points beyond 84 km (at 8 cm) land in the border cubes
// instead of wrapping around into the map. Written as the comparisons maxpd / minpd make, so
// that KeysOfRow's SIMD path gives the same cube.
constexpr double kMinCube = -static_cast<double>(kOffset), kMaxCube = kOffset - 1.0;
inline std::int32_t CubeIndex(double x) {
  double c = x > kMinCube ? x : kMinCube;
  c = c < kMaxCube ? c : kMaxCube;
  const auto i = static_cast<std::int32_t>(c);
  return i - static_cast<std::int32_t>(c < static_cast<double>(i));
}

std::int64_t KeyOf(const Eigen::Vector3f& p, double inv_c) {
  return Pack(CubeIndex(p.x() * inv_c), CubeIndex(p.y() * inv_c), CubeIndex(p.z() * inv_c));
}

// FilterDepth's per-pixel geometry: the camera's rotation and translation in float.
struct RowTransform {
  float r[9];  // row-major
  float t[3];
};

// The world point of pixel (x_over_z, y_over_z) at depth z, with the same float operations in
// the same order as Eigen's R * p_c + t, and its cube key; `valid` = z is a positive finite depth.
inline std::int64_t PixelKey(const RowTransform& T, float x_over_z, float y_over_z, float depth,
                             double inv_c) {
  const bool valid = (depth > 0.0f) & (depth <= std::numeric_limits<float>::max());
  const float z = valid ? depth : 0.0f;
  const float xc = x_over_z * z, yc = y_over_z * z;
  const float xw = (T.r[0] * xc + (T.r[1] * yc + T.r[2] * z)) + T.t[0];
  const float yw = (T.r[3] * xc + (T.r[4] * yc + T.r[5] * z)) + T.t[1];
  const float zw = (T.r[6] * xc + (T.r[7] * yc + T.r[8] * z)) + T.t[2];
  const std::int64_t key =
      Pack(CubeIndex(xw * inv_c), CubeIndex(yw * inv_c), CubeIndex(zw * inv_c));
  return key | (static_cast<std::int64_t>(!valid) << 63);
}

#if defined(__SSE2__)
// Cube coordinates floor(x * inv_c) of two floats (lanes 0-1 of x), packed into Pack's 21-bit
// fields: the SIMD form of CubeIndex (lanes 0-1 of the result, as 64-bit integers).
inline __m128i CubeField2(__m128 x, __m128d inv_c) {
  __m128d d = _mm_mul_pd(_mm_cvtps_pd(x), inv_c);
  d = _mm_max_pd(d, _mm_set1_pd(kMinCube));  // NaN -> -2^20, as CubeIndex
  d = _mm_min_pd(d, _mm_set1_pd(kMaxCube));
  const __m128d truncated = _mm_cvtepi32_pd(_mm_cvttpd_epi32(d));
  const __m128d floored =
      _mm_sub_pd(truncated, _mm_and_pd(_mm_cmplt_pd(d, truncated), _mm_set1_pd(1.0)));
  __m128i i = _mm_cvttpd_epi32(floored);  // exact: an integer-valued double
  i = _mm_and_si128(_mm_add_epi32(i, _mm_set1_epi32(static_cast<int>(kOffset))),
                    _mm_set1_epi32(static_cast<int>(kMask)));
  return _mm_unpacklo_epi32(i, _mm_setzero_si128());
}
#endif

// Keys (PixelKey) of one image row: key[u] for depth[u] at (x_over_z[u], y_over_z).
void KeysOfRow(const RowTransform& T, const float* x_over_z, float y_over_z, const float* depth,
               std::size_t width, double inv_c, std::int64_t* key) {
  std::size_t u = 0;
#if defined(__SSE2__)
  // Four pixels at a time: the float operations of PixelKey, lane by lane.
  const __m128 r0 = _mm_set1_ps(T.r[0]), r1 = _mm_set1_ps(T.r[1]), r2 = _mm_set1_ps(T.r[2]);
  const __m128 r3 = _mm_set1_ps(T.r[3]), r4 = _mm_set1_ps(T.r[4]), r5 = _mm_set1_ps(T.r[5]);
  const __m128 r6 = _mm_set1_ps(T.r[6]), r7 = _mm_set1_ps(T.r[7]), r8 = _mm_set1_ps(T.r[8]);
  const __m128 t0 = _mm_set1_ps(T.t[0]), t1 = _mm_set1_ps(T.t[1]), t2 = _mm_set1_ps(T.t[2]);
  const __m128 yz = _mm_set1_ps(y_over_z);
  const __m128 zero = _mm_setzero_ps(), max = _mm_set1_ps(std::numeric_limits<float>::max());
  const __m128d ic = _mm_set1_pd(inv_c);
  const __m128i sign = _mm_set1_epi64x(INT64_MIN);
  for (; u + 4 <= width; u += 4) {
    const __m128 d = _mm_loadu_ps(depth + u);
    const __m128 valid = _mm_and_ps(_mm_cmpgt_ps(d, zero), _mm_cmple_ps(d, max));
    const __m128 z = _mm_and_ps(d, valid);
    const __m128 xc = _mm_mul_ps(_mm_loadu_ps(x_over_z + u), z), yc = _mm_mul_ps(yz, z);
    const __m128 xw = _mm_add_ps(
        _mm_add_ps(_mm_mul_ps(r0, xc), _mm_add_ps(_mm_mul_ps(r1, yc), _mm_mul_ps(r2, z))), t0);
    const __m128 yw = _mm_add_ps(
        _mm_add_ps(_mm_mul_ps(r3, xc), _mm_add_ps(_mm_mul_ps(r4, yc), _mm_mul_ps(r5, z))), t1);
    const __m128 zw = _mm_add_ps(
        _mm_add_ps(_mm_mul_ps(r6, xc), _mm_add_ps(_mm_mul_ps(r7, yc), _mm_mul_ps(r8, z))), t2);
    const __m128i invalid = _mm_xor_si128(_mm_castps_si128(valid), _mm_set1_epi32(-1));
    for (int half = 0; half < 2; ++half) {
      // half 0: lanes 0-1, half 1: lanes 2-3 moved down
      const __m128 x2 = half ? _mm_movehl_ps(xw, xw) : xw;
      const __m128 y2 = half ? _mm_movehl_ps(yw, yw) : yw;
      const __m128 z2 = half ? _mm_movehl_ps(zw, zw) : zw;
      __m128i k = _mm_or_si128(CubeField2(x2, ic), _mm_slli_epi64(CubeField2(y2, ic), kBits));
      k = _mm_or_si128(k, _mm_slli_epi64(CubeField2(z2, ic), 2 * kBits));
      const __m128i bad =
          half ? _mm_unpackhi_epi32(invalid, invalid) : _mm_unpacklo_epi32(invalid, invalid);
      k = _mm_or_si128(k, _mm_and_si128(bad, sign));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(key + u + 2 * half), k);
    }
  }
#endif
  for (; u < width; ++u) key[u] = PixelKey(T, x_over_z[u], y_over_z, depth[u], inv_c);
}

constexpr std::uint32_t kNoCell = UINT32_MAX;

// The active-neighbour bit set of pass 3: one bit per cube index modulo 128 on each axis
// (2^21 bits, 256 KB, 10 m at 8 cm), so the 26 neighbours of a cube lie in 9 words.
constexpr int kBitsPerAxis = 7;
constexpr std::size_t kBitWords = std::size_t{1} << (3 * kBitsPerAxis - 6);

inline std::size_t BitIndex(std::int64_t x, std::int64_t y, std::int64_t z) {
  constexpr std::int64_t m = (1 << kBitsPerAxis) - 1;
  return static_cast<std::size_t>((x & m) | ((y & m) << kBitsPerAxis) |
                                  ((z & m) << (2 * kBitsPerAxis)));
}

inline std::size_t BitOf(std::int64_t key) {
  return BitIndex((key & kMask) - kOffset, ((key >> kBits) & kMask) - kOffset,
                  ((key >> (2 * kBits)) & kMask) - kOffset);
}

// Pass 1's cache of recent cubes (Filter, FilterDepth): direct-mapped by a mix of the low bits
// of the three cube indices.
constexpr std::size_t kRecent = 1024;
inline std::size_t RecentIndex(std::int64_t key) {
  return static_cast<std::size_t>(key ^ (key >> (kBits - 3)) ^ (key >> (2 * kBits - 6))) &
         (kRecent - 1);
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
  result.keep.resize(n);
  if (n == 0) return result;
  // Pass 1: count points per cube. Neighbouring points mostly share a cube, so the last cube is
  // remembered; before the hash table, a small direct-mapped cache of recent cubes is tried (in
  // an image's order it holds the cubes of the row above).
  ResetTable();
  point_cell_.resize(n);
  recent_.assign(kRecent, Slot{kEmpty, 0});
  const double inv_c = 1.0 / options_.cube_size_m;
  std::int64_t last_key = kEmpty;
  std::uint32_t last_cell = kNoCell;
  std::int32_t run_count = 0;  // the current cell's count and depth sum, kept in registers
  float run_depth = 0.0f;
  for (std::size_t p = 0; p < n; ++p) {
    const std::int64_t key = KeyOf(points[p], inv_c);
    if (key != last_key) {
      if (last_cell != kNoCell) {
        cells_[last_cell].count = run_count;
        cells_[last_cell].depth_sum = run_depth;
      }
      Slot& recent = recent_[RecentIndex(key)];
      if (recent.key != key) recent = Slot{key, CellOf(key)};
      last_cell = recent.cell;
      last_key = key;
      run_count = cells_[last_cell].count;
      run_depth = cells_[last_cell].depth_sum;
    }
    ++run_count;
    run_depth += depth[p];
    point_cell_[p] = last_cell;
  }
  cells_[last_cell].count = run_count;
  cells_[last_cell].depth_sum = run_depth;
  Classify(fx, &result.active_cubes);
  for (std::size_t p = 0; p < n; ++p) {
    const std::uint8_t k = keep_cell_[point_cell_[p]];
    result.keep[p] = k;
    result.removed += !k;
  }
  return result;
}

void Sorf::ResetTable() {
  // Start at the previous frame's table size: consecutive frames see similar numbers of cubes.
  const std::size_t size = std::max<std::size_t>(4096, slots_.size());
  slots_.assign(size, Slot{kEmpty, 0});
  cells_.clear();
}

std::uint32_t Sorf::Find(std::int64_t key) const {
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t i = Hash(key) & mask;; i = (i + 1) & mask) {
    if (slots_[i].key == key) return slots_[i].cell;
    if (slots_[i].key == kEmpty) return kNoCell;
  }
}

std::uint32_t Sorf::CellOf(std::int64_t key) {
  std::size_t mask = slots_.size() - 1;
  std::size_t i = Hash(key) & mask;
  for (; slots_[i].key != kEmpty; i = (i + 1) & mask) {
    if (slots_[i].key == key) return slots_[i].cell;
  }
  const auto cell = static_cast<std::uint32_t>(cells_.size());
  cells_.push_back(Cell{key, 0, 0.0f, 0, 0});
  if (2 * cells_.size() > slots_.size()) {
    // Grow: rebuild the slots from the cells (their indices do not change).
    slots_.assign(2 * slots_.size(), Slot{kEmpty, 0});
    mask = slots_.size() - 1;
    for (std::uint32_t c = 0; c < cells_.size(); ++c) {
      std::size_t j = Hash(cells_[c].key) & mask;
      while (slots_[j].key != kEmpty) j = (j + 1) & mask;
      slots_[j] = Slot{cells_[c].key, c};
    }
  } else {
    slots_[i] = Slot{key, cell};
  }
  return cell;
}

void Sorf::Classify(double fx, std::vector<Eigen::Vector3i>* active_cubes) {
  // Pass 2 (ALGORITHMS.md §6, step 2): active or potential, by the density-scaled threshold.
  if (active_bits_.empty()) active_bits_.assign(kBitWords, 0);
  const double cf = options_.cube_size_m * fx;
  for (Cell& cell : cells_) {
    const double z = std::max(1e-3, static_cast<double>(cell.depth_sum) / cell.count);
    const double expected = (cf / z) * (cf / z);
    const double thresh =
        std::max<double>(options_.min_points, options_.active_fraction * expected);
    cell.state = cell.count >= thresh ? 2 : 1;
    if (cell.state == 2) {
      const std::size_t b = BitOf(cell.key);
      active_bits_[b >> 6] |= std::uint64_t{1} << (b & 63);
    }
  }
  auto active_bit = [&](std::int64_t x, std::int64_t y, std::int64_t z) {
    const std::size_t b = BitIndex(x, y, z);
    return static_cast<int>((active_bits_[b >> 6] >> (b & 63)) & 1);
  };
  // Pass 3 (§6, step 3): a potential cube survives with enough active neighbours. The bit set
  // holds every active cube (and their aliases 128 cubes apart), so its count is an upper bound:
  // the cube of an isolated outlier fails on it without touching the hash table; the others are
  // counted exactly, stopping once enough neighbours are active.
  const int need = options_.min_active_neighbours;
  for (Cell& cell : cells_) {
    if (cell.state != 1) continue;
    const std::int64_t k = cell.key;
    const std::int64_t x = (k & kMask) - kOffset, y = ((k >> kBits) & kMask) - kOffset,
                       z = ((k >> (2 * kBits)) & kMask) - kOffset;
    int bound = 0;
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          bound += active_bit(x + dx, y + dy, z + dz);
        }
      }
    }
    if (bound < need) continue;
    int active = 0;
    for (int dz = -1; dz <= 1 && active < need; ++dz) {
      for (int dy = -1; dy <= 1 && active < need; ++dy) {
        for (int dx = -1; dx <= 1 && active < need; ++dx) {
          if ((dx == 0 && dy == 0 && dz == 0) || !active_bit(x + dx, y + dy, z + dz)) continue;
          const std::uint32_t nb = Find(Pack(x + dx, y + dy, z + dz));
          active += nb != kNoCell && cells_[nb].state == 2;
        }
      }
    }
    if (active >= need) cell.state = 3;
  }
  for (const Cell& cell : cells_) {
    if (cell.state == 2) {
      const std::size_t b = BitOf(cell.key);
      active_bits_[b >> 6] &= ~(std::uint64_t{1} << (b & 63));
    }
  }
  // Pass 4 (our step 4, docs/mapping.md "SORF"): drop 26-connected groups of kept cubes that hold
  // few points.
  auto kept = [](const Cell& c) { return c.state == 2 || c.state == 3; };
  if (options_.min_component_points > 0) {
    // A cube holding min_component_points itself is in a big enough group: no search. From every
    // other kept cube, search its group until it holds enough points or meets a cube already
    // known to be in a big group; a group searched to the end without either is dropped whole.
    constexpr std::uint32_t kUndecided = 0, kBig = 1, kSmall = 2;
    for (Cell& c : cells_) {
      c.component = kept(c) && c.count >= options_.min_component_points ? kBig : kUndecided;
    }
    for (std::uint32_t i = 0; i < cells_.size(); ++i) {
      Cell& seed = cells_[i];
      if (!kept(seed) || seed.component != kUndecided) continue;
      members_.assign(1, i);
      seed.component = kSmall;  // provisional: marks "visited" during the search
      long points_in_group = seed.count;
      bool big = false;
      for (std::size_t m = 0; m < members_.size() && !big; ++m) {
        const std::int64_t k = cells_[members_[m]].key;
        const std::int64_t x = (k & kMask) - kOffset, y = ((k >> kBits) & kMask) - kOffset,
                           z = ((k >> (2 * kBits)) & kMask) - kOffset;
        for (int dz = -1; dz <= 1 && !big; ++dz) {
          for (int dy = -1; dy <= 1 && !big; ++dy) {
            for (int dx = -1; dx <= 1 && !big; ++dx) {
              if (dx == 0 && dy == 0 && dz == 0) continue;
              const std::uint32_t nb_index = Find(Pack(x + dx, y + dy, z + dz));
              if (nb_index == kNoCell) continue;
              Cell& nb = cells_[nb_index];
              if (!kept(nb)) continue;
              if (nb.component == kBig) {
                big = true;
              } else if (nb.component == kUndecided) {
                nb.component = kSmall;
                members_.push_back(nb_index);
                points_in_group += nb.count;
                big = points_in_group >= options_.min_component_points;
              }
            }
          }
        }
      }
      for (std::uint32_t c : members_) {
        cells_[c].component = big ? kBig : kSmall;
        if (!big) cells_[c].state = 4;
      }
    }
  }
  keep_cell_.resize(cells_.size());
  for (std::size_t c = 0; c < cells_.size(); ++c) keep_cell_[c] = kept(cells_[c]);
  if (active_cubes) {
    active_cubes->clear();
    for (const Cell& cell : cells_) {
      if (cell.state != 2) continue;
      const std::int64_t k = cell.key;
      active_cubes->emplace_back(static_cast<int>((k & kMask) - kOffset),
                                 static_cast<int>(((k >> kBits) & kMask) - kOffset),
                                 static_cast<int>(((k >> (2 * kBits)) & kMask) - kOffset));
    }
  }
}

std::size_t Sorf::FilterDepth(cv::Mat* depth_m, const Camera& camera, const Pose& T_w_c,
                              std::vector<Eigen::Vector3i>* active_cubes) {
  cv::Mat& depth = *depth_m;
  const int width = depth.cols, height = depth.rows;
  const auto w = static_cast<std::size_t>(width);
  pixel_cell_.resize(w * static_cast<std::size_t>(height));
  row_keys_.assign(2 * w, kEmpty);
  // (u - cx) / fx per column and (v - cy) / fy per row, each rounded to float once: the same
  // values as computing them per pixel.
  column_x_.resize(w);
  for (int u = 0; u < width; ++u) {
    column_x_[static_cast<std::size_t>(u)] = static_cast<float>((u - camera.cx) / camera.fx);
  }
  const Eigen::Matrix3f R = T_w_c.linear().cast<float>();
  const Eigen::Vector3f t = T_w_c.translation().cast<float>();
  const double inv_c = 1.0 / options_.cube_size_m;
  // Pass 1, fused with the unprojection: count points per cube. A pixel's cube is mostly its left
  // or upper neighbour's, so both are tried, then Filter's cache of recent cubes, before the
  // hash table.
  ResetTable();
  recent_.assign(kRecent, Slot{kEmpty, 0});
  RowTransform T;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T.r[3 * i + j] = R(i, j);
    T.t[i] = t(i);
  }
  std::int64_t last_key = kEmpty;
  std::uint32_t last_cell = kNoCell;
  std::int32_t run_count = 0;  // the current cell's count and depth sum, kept in registers
  float run_depth = 0.0f;
  for (int v = 0; v < height; ++v) {
    const float* row = depth.ptr<float>(v);
    const float y = static_cast<float>((v - camera.cy) / camera.fy);
    std::uint32_t* cell_row = pixel_cell_.data() + static_cast<std::size_t>(v) * w;
    const std::uint32_t* cell_above = v > 0 ? cell_row - w : cell_row;
    std::int64_t* keys = row_keys_.data() + (v & 1) * w;
    const std::int64_t* keys_above = row_keys_.data() + ((v + 1) & 1) * w;
    // Keys of the row's pixels, negative where the depth is invalid.
    KeysOfRow(T, column_x_.data(), y, row, w, inv_c, keys);
    for (std::size_t u = 0; u < w; ++u) {
      const std::int64_t key = keys[u];
      if (key < 0) {
        cell_row[u] = kNoCell;
        continue;
      }
      if (key != last_key) {
        if (last_cell != kNoCell) {
          cells_[last_cell].count = run_count;
          cells_[last_cell].depth_sum = run_depth;
        }
        if (key == keys_above[u]) {
          last_cell = cell_above[u];
        } else {
          Slot& recent = recent_[RecentIndex(key)];
          if (recent.key != key) recent = Slot{key, CellOf(key)};
          last_cell = recent.cell;
        }
        last_key = key;
        run_count = cells_[last_cell].count;
        run_depth = cells_[last_cell].depth_sum;
      }
      cell_row[u] = last_cell;
      ++run_count;
      run_depth += row[u];
    }
  }
  if (last_cell != kNoCell) {
    cells_[last_cell].count = run_count;
    cells_[last_cell].depth_sum = run_depth;
  }
  if (cells_.empty()) {
    if (active_cubes) active_cubes->clear();
    return 0;
  }
  Classify(camera.fx, active_cubes);
  // Removed pixels become NaN; invalid pixels read the extra keep flag at index cells_.size(),
  // which is 1.
  keep_cell_.push_back(1);
  const std::uint8_t* keep = keep_cell_.data();
  const std::size_t no_cell = cells_.size();
  std::size_t kept = 0, valid = 0;
  for (int v = 0; v < height; ++v) {
    float* row = depth.ptr<float>(v);
    const std::uint32_t* cell_row = pixel_cell_.data() + static_cast<std::size_t>(v) * w;
    for (std::size_t u = 0; u < w; ++u) {
      const bool has_cell = cell_row[u] != kNoCell;
      const std::uint8_t k = keep[has_cell ? cell_row[u] : no_cell];
      if (!k) row[u] = NAN;
      kept += k & has_cell;
      valid += has_cell;
    }
  }
  const std::size_t removed = valid - kept;
  return removed;
}

}  // namespace dg::mapping
