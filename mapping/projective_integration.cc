#include "mapping/projective_integration.h"

#include <tbb/enumerable_thread_specific.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <array>
#include <cassert>
#include <limits>
#include <memory>

#include "core/error.h"

namespace dg::mapping::internal {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// cos(theta) between the viewing ray of pixel (u, v) and the surface normal from central (or
// one-sided) differences of the back-projected depth; 1 where no normal can be estimated.
float ViewCosine(const std::vector<float>& depth, int width, int height, const Camera& cam, int u,
                 int v) {
  auto point = [&](int uu, int vv) -> Eigen::Vector3f {
    const float z = depth[static_cast<std::size_t>(vv) * width + uu];
    return Eigen::Vector3f(static_cast<float>((uu - cam.cx) / cam.fx) * z,
                           static_cast<float>((vv - cam.cy) / cam.fy) * z, z);
  };
  auto valid = [&](int uu, int vv) {
    return uu >= 0 && vv >= 0 && uu < width && vv < height &&
           !std::isnan(depth[static_cast<std::size_t>(vv) * width + uu]);
  };
  auto difference = [&](int du, int dv, Eigen::Vector3f* out) {
    const bool plus = valid(u + du, v + dv), minus = valid(u - du, v - dv);
    if (plus && minus) {
      *out = point(u + du, v + dv) - point(u - du, v - dv);
    } else if (plus) {
      *out = point(u + du, v + dv) - point(u, v);
    } else if (minus) {
      *out = point(u, v) - point(u - du, v - dv);
    } else {
      return false;
    }
    return true;
  };
  Eigen::Vector3f du, dv;
  if (!difference(1, 0, &du) || !difference(0, 1, &dv)) return 1.0f;
  const Eigen::Vector3f n = du.cross(dv);
  const Eigen::Vector3f p = point(u, v);
  const float denom = n.norm() * p.norm();
  if (!(denom > 0.0f)) return 1.0f;
  return std::abs(n.dot(p)) / denom;
}

// Block keys: the block index (origin / 8) of each axis offset by 2^20 into 21 bits.
constexpr int kKeyBits = 21;
constexpr std::int64_t kKeyOffset = std::int64_t{1} << (kKeyBits - 1);
constexpr std::uint64_t kKeyMask = (std::uint64_t{1} << kKeyBits) - 1;

inline bool BlockKey(std::int64_t bx, std::int64_t by, std::int64_t bz, std::uint64_t* key) {
  if (bx < -kKeyOffset || bx >= kKeyOffset || by < -kKeyOffset || by >= kKeyOffset ||
      bz < -kKeyOffset || bz >= kKeyOffset) {
    return false;  // more than 2^20 blocks from the origin: ignored
  }
  *key = (static_cast<std::uint64_t>(bx + kKeyOffset) << (2 * kKeyBits)) |
         (static_cast<std::uint64_t>(by + kKeyOffset) << kKeyBits) |
         static_cast<std::uint64_t>(bz + kKeyOffset);
  return true;
}

inline openvdb::Coord KeyToOrigin(std::uint64_t key) {
  auto axis = [&](int shift) {
    return static_cast<int>(static_cast<std::int64_t>((key >> shift) & kKeyMask) - kKeyOffset) *
           kBlockDim;
  };
  return openvdb::Coord(axis(2 * kKeyBits), axis(kKeyBits), axis(0));
}

// floor(x) for |x| < 2^30 (block coordinates; larger values are clamped first, beyond any key).
constexpr float kFloorLimit = 1073741824.0f;
inline std::int32_t FloorToInt(float x) {
  x = std::clamp(x, -kFloorLimit, kFloorLimit);
  const auto i = static_cast<std::int32_t>(x);  // truncates towards zero
  return i - static_cast<std::int32_t>(x < static_cast<float>(i));
}

constexpr std::uint64_t kNoKey = ~std::uint64_t{0};

inline std::uint64_t CellKey(std::int64_t bx, std::int64_t by, std::int64_t bz) {
  std::uint64_t key;
  return BlockKey(bx, by, bz, &key) ? key : kNoKey;
}

// Per-thread key list with a direct-mapped cache that drops most repeats, and the blocks of the
// last walk: neighbouring pixels mostly cross the same blocks in the same order, and a walk that
// repeats the previous one adds nothing. (Keys are single 64-bit words on purpose: copying the
// blocks' coordinate triples compiled to 16-byte loads of values just stored 8 bytes at a time,
// a store-forwarding stall that cost more than the whole walk.)
struct KeyCollector {
  static constexpr std::size_t kCacheSize = 4096;
  /// Walks longer than this many blocks are added as they go and not remembered.
  static constexpr int kMaxRemembered = 16;
  std::vector<std::uint64_t> keys;
  std::array<std::uint64_t, kCacheSize> cache;
  std::uint64_t last = kNoKey;
  // Two walk buffers: the previous walk and the one being built (swapped, never copied).
  std::uint64_t walks[2][kMaxRemembered];
  int previous_count = 0;  // 0: nothing to compare with
  int previous = 0;        // index of the previous walk in `walks`
  // Row buffers of BandBlockKeys: the segment ends in block units and their blocks, per axis.
  std::array<std::vector<float>, 3> end_a, end_b;
  std::array<std::vector<std::int32_t>, 3> cell_a, cell_b;
  std::vector<std::int32_t> crossing_order;  // CrossingOrder of each pixel's segment
  std::vector<std::uint8_t> repeats;         // 1: the pixel's walk repeats its left neighbour's
  KeyCollector() { cache.fill(kNoKey); }
  void ResizeRow(int width) {
    for (int k = 0; k < 3; ++k) {
      end_a[k].resize(width);
      end_b[k].resize(width);
      cell_a[k].resize(width);
      cell_b[k].resize(width);
    }
    crossing_order.resize(width);
    repeats.resize(width);
  }
  std::uint64_t* Scratch() { return walks[1 - previous]; }
  void Add(std::uint64_t key) {
    if (key == kNoKey || key == last) return;
    last = key;
    const std::size_t slot = (key * 0x9E3779B97F4A7C15ull) >> 52;  // top 12 bits
    if (cache[slot] == key) return;
    cache[slot] = key;
    keys.push_back(key);
  }
  /// Adds the walk in Scratch()[0 .. count) unless it repeats the previous walk; it becomes the
  /// previous walk.
  void AddWalk(int count) {
    const std::uint64_t* walk = Scratch();
    if (count == previous_count) {
      const std::uint64_t* before = walks[previous];
      int i = 0;
      while (i < count && walk[i] == before[i]) ++i;
      if (i == count) return;
    }
    for (int i = 0; i < count; ++i) Add(walk[i]);
    previous = 1 - previous;
    previous_count = count;
  }
};

// The distance from a to the first face the segment a -> b crosses along axis k (cell = floor(a)).
inline double FaceDistance(const float* a, const float* b, const std::int32_t* cell, int k) {
  return b[k] > a[k] ? static_cast<double>(cell[k]) + 1.0 - a[k]
                     : static_cast<double>(a[k]) - static_cast<double>(cell[k]);
}

// The parameter t in [0, 1] at which the segment a -> b first crosses a face normal to the axis
// (ends in blocks ca and cb along it); +inf when its block does not change along the axis.
inline float CrossingParameter(float a, float b, std::int32_t ca, std::int32_t cb) {
  if (ca == cb) return std::numeric_limits<float>::infinity();
  const float caf = static_cast<float>(ca);
  return (b > a ? (caf + 1.0f) - a : a - caf) / std::abs(b - a);
}

// The order in which a segment crosses its first faces, from the axes' CrossingParameter:
// first + 4 * second, first = argmin t (a tie goes to the larger axis, as in WalkSegment's
// DDA), second = the argmin of the other two. It fixes the walk of a segment whose end blocks
// are two faces apart, or three faces on three different axes.
inline std::int32_t CrossingOrder(float t0, float t1, float t2) {
  const bool lt01 = t0 < t1, lt02 = t0 < t2, lt12 = t1 < t2;
  const int first = (lt01 && lt02) ? 0 : ((!lt01 && lt12) ? 1 : 2);
  const int last = (!lt01 && !lt02) ? 0 : ((lt01 && !lt12) ? 1 : 2);
  return 12 - 3 * first - 4 * last;  // = first + 4 (3 - first - last)
}

// CrossingOrder of every pixel of the row in `out`; with SSE2 four pixels at a time (the same
// float operations).
void CrossingOrders(int width, KeyCollector* out) {
  int u = 0;
#if defined(__SSE2__)
  const __m128 v_inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
  const __m128 v_one = _mm_set1_ps(1.0f);
  const __m128 v_abs = _mm_castsi128_ps(_mm_set1_epi32(0x7FFFFFFF));
  const __m128i v_int1 = _mm_set1_epi32(1), v_int2 = _mm_set1_epi32(2),
                v_int12 = _mm_set1_epi32(12);
  for (; u + 4 <= width; u += 4) {
    __m128 t[3];
    for (int k = 0; k < 3; ++k) {
      const __m128 a = _mm_loadu_ps(out->end_a[k].data() + u);
      const __m128 b = _mm_loadu_ps(out->end_b[k].data() + u);
      const __m128i ca =
          _mm_loadu_si128(reinterpret_cast<const __m128i*>(out->cell_a[k].data() + u));
      const __m128i cb =
          _mm_loadu_si128(reinterpret_cast<const __m128i*>(out->cell_b[k].data() + u));
      const __m128 same = _mm_castsi128_ps(_mm_cmpeq_epi32(ca, cb));
      const __m128 up = _mm_cmpgt_ps(b, a);
      const __m128 caf = _mm_cvtepi32_ps(ca);
      const __m128 num = Select(up, _mm_sub_ps(_mm_add_ps(caf, v_one), a), _mm_sub_ps(a, caf));
      const __m128 tk = _mm_div_ps(num, _mm_and_ps(_mm_sub_ps(b, a), v_abs));
      t[k] = Select(same, v_inf, tk);
    }
    const __m128i lt01 = _mm_castps_si128(_mm_cmplt_ps(t[0], t[1]));
    const __m128i lt02 = _mm_castps_si128(_mm_cmplt_ps(t[0], t[2]));
    const __m128i lt12 = _mm_castps_si128(_mm_cmplt_ps(t[1], t[2]));
    // first: 0 where lt01 & lt02, 1 where !lt01 & lt12, else 2; last likewise.
    const __m128i first0 = _mm_and_si128(lt01, lt02), first1 = _mm_andnot_si128(lt01, lt12);
    const __m128i first = _mm_or_si128(_mm_and_si128(first1, v_int1),
                                       _mm_andnot_si128(_mm_or_si128(first0, first1), v_int2));
    const __m128i last0 = _mm_andnot_si128(_mm_or_si128(lt01, lt02), _mm_set1_epi32(-1));
    const __m128i last1 = _mm_andnot_si128(lt12, lt01);
    const __m128i last = _mm_or_si128(_mm_and_si128(last1, v_int1),
                                      _mm_andnot_si128(_mm_or_si128(last0, last1), v_int2));
    const __m128i order =
        _mm_sub_epi32(_mm_sub_epi32(v_int12, _mm_add_epi32(_mm_slli_epi32(first, 1), first)),
                      _mm_slli_epi32(last, 2));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out->crossing_order.data() + u), order);
  }
#endif
  for (; u < width; ++u) {
    float t[3];
    for (int k = 0; k < 3; ++k) {
      t[k] = CrossingParameter(out->end_a[k][u], out->end_b[k][u], out->cell_a[k][u],
                               out->cell_b[k][u]);
    }
    out->crossing_order[u] = CrossingOrder(t[0], t[1], t[2]);
  }
}

// Whether a pixel's walk repeats its left neighbour's, so that it adds nothing: both valid, the
// same end blocks, and these one block, one face, two faces, or three faces on three axes apart,
// crossed in the same order.
void MarkRepeatedWalks(const float* row, int width, KeyCollector* out) {
  auto repeats = [&](int u) {
    if (u == 0 || std::isnan(row[u]) || std::isnan(row[u - 1])) return false;
    std::int32_t manhattan = 0, changed = 0;
    for (int k = 0; k < 3; ++k) {
      if (out->cell_a[k][u] != out->cell_a[k][u - 1] || out->cell_b[k][u] != out->cell_b[k][u - 1])
        return false;
      manhattan += std::abs(out->cell_b[k][u] - out->cell_a[k][u]);
      changed += out->cell_b[k][u] != out->cell_a[k][u];
    }
    return manhattan <= 1 || ((manhattan == 2 || (manhattan == 3 && changed == 3)) &&
                              out->crossing_order[u] == out->crossing_order[u - 1]);
  };
  int u = 0;
  for (; u < std::min(width, 4); ++u) out->repeats[u] = repeats(u);
#if defined(__SSE2__)
  // The same test four pixels at a time.
  const __m128i v_two = _mm_set1_epi32(2);
  for (; u + 4 <= width; u += 4) {
    const __m128 depth = _mm_loadu_ps(row + u), depth_left = _mm_loadu_ps(row + u - 1);
    __m128i same = _mm_castps_si128(
        _mm_and_ps(_mm_cmpord_ps(depth, depth), _mm_cmpord_ps(depth_left, depth_left)));
    __m128i manhattan = _mm_setzero_si128(), unchanged = _mm_setzero_si128();
    for (int k = 0; k < 3; ++k) {
      auto load = [u](const std::vector<std::int32_t>& v, int offset) {
        return _mm_loadu_si128(reinterpret_cast<const __m128i*>(v.data() + u + offset));
      };
      const __m128i ca = load(out->cell_a[k], 0), cb = load(out->cell_b[k], 0);
      same = _mm_and_si128(same, _mm_cmpeq_epi32(ca, load(out->cell_a[k], -1)));
      same = _mm_and_si128(same, _mm_cmpeq_epi32(cb, load(out->cell_b[k], -1)));
      unchanged = _mm_or_si128(unchanged, _mm_cmpeq_epi32(ca, cb));
      const __m128i d = _mm_sub_epi32(cb, ca);
      const __m128i sign = _mm_srai_epi32(d, 31);
      manhattan = _mm_add_epi32(manhattan, _mm_sub_epi32(_mm_xor_si128(d, sign), sign));
    }
    const __m128i order =
        _mm_loadu_si128(reinterpret_cast<const __m128i*>(out->crossing_order.data() + u));
    const __m128i order_left =
        _mm_loadu_si128(reinterpret_cast<const __m128i*>(out->crossing_order.data() + u - 1));
    const __m128i short_walk = _mm_cmpgt_epi32(v_two, manhattan);  // manhattan <= 1
    // Two crossings, or three on three axes: the crossing order fixes the walk.
    const __m128i ordered =
        _mm_or_si128(_mm_cmpeq_epi32(manhattan, v_two),
                     _mm_andnot_si128(unchanged, _mm_cmpeq_epi32(manhattan, _mm_set1_epi32(3))));
    const __m128i same_order = _mm_and_si128(ordered, _mm_cmpeq_epi32(order, order_left));
    same = _mm_and_si128(same, _mm_or_si128(short_walk, same_order));
    const int mask = _mm_movemask_ps(_mm_castsi128_ps(same));
    for (int lane = 0; lane < 4; ++lane) out->repeats[u + lane] = (mask >> lane) & 1;
  }
#endif
  for (; u < width; ++u) out->repeats[u] = repeats(u);
}

// 3-D DDA (Amanatides & Woo) from a to b in block units, cell = floor(a), last = floor(b); adds
// every block the segment crosses. Division-free: the parameter t_i at which the segment next
// crosses a face normal to axis i is kept scaled by the product S of the non-zero |b_j - a_j|,
// so t_i = num_i / |d_i| becomes num_i * S / |d_i| (a product of the other axes' |d_j|) and
// t = 1 becomes S.
void WalkSegment(const float* a, const float* b, const std::int32_t* cell0,
                 const std::int32_t* last, int crossing_order, KeyCollector* out) {
  std::uint64_t* const walk = out->Scratch();
  std::int64_t cell[3] = {cell0[0], cell0[1], cell0[2]};
  walk[0] = CellKey(cell[0], cell[1], cell[2]);
  const std::int64_t manhattan =
      std::abs(last[0] - cell[0]) + std::abs(last[1] - cell[1]) + std::abs(last[2] - cell[2]);
  if (manhattan <= 1) {  // both ends in one block, or in two face-adjacent blocks
    walk[1] = CellKey(last[0], last[1], last[2]);
    out->AddWalk(1 + static_cast<int>(manhattan));
    return;
  }
  const bool three_axes =
      manhattan == 3 && cell[0] != last[0] && cell[1] != last[1] && cell[2] != last[2];
  if (manhattan == 2 || three_axes) {  // most walks: the crossing order decides the middle blocks
    int count = 1;
    for (const int axis : {crossing_order & 3, crossing_order >> 2}) {
      cell[axis] += last[axis] > cell[axis] ? 1 : -1;
      walk[count++] = CellKey(cell[0], cell[1], cell[2]);
      if (count == manhattan) break;
    }
    walk[count++] = CellKey(last[0], last[1], last[2]);
    out->AddWalk(count);
    return;
  }
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::int64_t step[3];
  double abs_d[3];
  for (int k = 0; k < 3; ++k) {
    const double dir = static_cast<double>(b[k]) - a[k];
    step[k] = dir > 0 ? 1 : (dir < 0 ? -1 : 0);
    abs_d[k] = step[k] != 0 ? std::abs(dir) : 1.0;
  }
  // other[k]: the product of the other axes' non-zero |d_j|; S = other[k] * |d_k|.
  const double other[3] = {abs_d[1] * abs_d[2], abs_d[0] * abs_d[2], abs_d[0] * abs_d[1]};
  const double scale = abs_d[0] * abs_d[1] * abs_d[2];
  double t_max[3];
  for (int k = 0; k < 3; ++k)
    t_max[k] = step[k] != 0 ? FaceDistance(a, b, cell0, k) * other[k] : kInf;
  int count = 1;
  // A segment of length L blocks crosses at most 3 (L + 1) block faces; 1024 is a safety net.
  for (int iter = 0; iter < 1024; ++iter) {
    const int axis =
        t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    if (t_max[axis] > scale) break;
    cell[axis] += step[axis];
    t_max[axis] += other[axis];
    const std::uint64_t key = CellKey(cell[0], cell[1], cell[2]);
    if (count < KeyCollector::kMaxRemembered) {
      walk[count++] = key;
    } else {  // too long to remember: added as it goes
      out->Add(key);
    }
    if (cell[0] == last[0] && cell[1] == last[1] && cell[2] == last[2]) break;
  }
  out->AddWalk(count);
}

}  // namespace

PreparedFrame PrepareFrame(const IntegratorOptions& options, const cv::Mat& depth_m,
                           const Camera& camera, const Pose& T_w_c, const cv::Mat& color,
                           const TsdfGrid& grid, const PoseUncertainty& pose) {
  camera.Check("camera");
  pose.Check();
  if (depth_m.type() != CV_32FC1 || depth_m.cols != camera.width || depth_m.rows != camera.height) {
    throw InputError(ErrorContext{"", 0, "depth"},
                     "expected a CV_32FC1 image of " + std::to_string(camera.width) + "x" +
                         std::to_string(camera.height) + " (the camera), got type " +
                         std::to_string(depth_m.type()) + " of " + std::to_string(depth_m.cols) +
                         "x" + std::to_string(depth_m.rows));
  }
  if (!color.empty() &&
      (color.type() != CV_8UC3 || color.cols != depth_m.cols || color.rows != depth_m.rows)) {
    throw InputError(ErrorContext{"", 0, "color"},
                     "expected an empty image or a CV_8UC3 image of the depth's size " +
                         std::to_string(depth_m.cols) + "x" + std::to_string(depth_m.rows));
  }
  PreparedFrame f;
  f.width = camera.width;
  f.height = camera.height;
  f.fx = static_cast<float>(camera.fx);
  f.fy = static_cast<float>(camera.fy);
  f.cx = static_cast<float>(camera.cx);
  f.cy = static_cast<float>(camera.cy);
  f.T_w_c = T_w_c;
  f.R_c_w = T_w_c.linear().transpose();
  f.t_c_w = -(f.R_c_w * T_w_c.translation());
  f.voxel_size_m = grid.voxel_size_m();
  f.truncation_m = static_cast<float>(grid.truncation_m());
  f.truncation = options.truncation;
  f.logistic_k_per_m = static_cast<float>(
      options.logistic_k_per_m > 0.0 ? options.logistic_k_per_m : 4.0 / grid.truncation_m());
  f.constant_weight = static_cast<float>(options.constant_weight);
  if (!color.empty() && grid.has_color()) f.color = &color;

  const std::size_t pixels = static_cast<std::size_t>(f.width) * f.height;
  f.depth_m.resize(pixels);
  const float min_z = static_cast<float>(std::max(options.min_depth_m, 0.0));
  const float max_z = static_cast<float>(options.max_depth_m);
  tbb::parallel_for(tbb::blocked_range<int>(0, f.height, 16), [&](const auto& rows) {
    for (int v = rows.begin(); v != rows.end(); ++v) {
      const float* in = depth_m.ptr<float>(v);
      float* out = f.depth_m.data() + static_cast<std::size_t>(v) * f.width;
      for (int u = 0; u < f.width; ++u) {
        const float z = in[u];
        out[u] = (z > 0.0f && z >= min_z && z <= max_z) ? z : kNaN;  // NaN fails both tests
      }
    }
  });

  // Zero pose uncertainty keeps the plain weights (and the constant path) exactly.
  const bool pose_aware = options.pose_aware_weights && !pose.IsZero();
  const bool per_pixel =
      options.weight_mode != WeightMode::kConstant || options.weight_by_view_angle || pose_aware;
  if (per_pixel) {
    f.weight.assign(pixels, 0.0f);
    tbb::parallel_for(tbb::blocked_range<int>(0, f.height, 16), [&](const auto& rows) {
      for (int v = rows.begin(); v != rows.end(); ++v) {
        for (int u = 0; u < f.width; ++u) {
          const std::size_t i = static_cast<std::size_t>(v) * f.width + u;
          const float z = f.depth_m[i];
          if (std::isnan(z)) continue;
          const double cos_theta = options.weight_by_view_angle
                                       ? ViewCosine(f.depth_m, f.width, f.height, camera, u, v)
                                       : 1.0;
          f.weight[i] =
              static_cast<float>(MeasurementWeight(options, z, camera.fx, cos_theta, pose));
        }
      }
    });
  }
  return f;
}

namespace {

// The sorted, unique keys of every block crossed by the truncation band of a valid ray.
// Per image row, a first pass (which the compiler vectorises) computes every pixel's segment
// ends and their blocks in float; the second pass walks the segments whose blocks differ from
// their left neighbour's.
std::vector<std::uint64_t> BandBlockKeys(const PreparedFrame& f) {
  const double inv_block = 1.0 / (f.voxel_size_m * kBlockDim);
  // World point in block units: s = (R_w_c p_c + t_w_c) / (8 tau); voxel i spans [i, i+1) tau.
  const Eigen::Matrix3d A = f.T_w_c.linear() * inv_block;
  const Eigen::Vector3d t = f.T_w_c.translation() * inv_block;
  const float mu = f.truncation_m;
  constexpr float kMinNear = 1e-3f;  // m: the band starts no nearer than this
  const int width = f.width;

  tbb::enumerable_thread_specific<KeyCollector> collectors;
  tbb::parallel_for(tbb::blocked_range<int>(0, f.height, 4), [&](const auto& rows) {
    KeyCollector& out = collectors.local();
    out.ResizeRow(width);
    const Eigen::Vector3d ray_du = A.col(0) / f.fx;  // change of the world ray per pixel in u
    for (int v = rows.begin(); v != rows.end(); ++v) {
      // World ray of pixel (0, v), in block units per metre of depth.
      const Eigen::Vector3d ray_0 = A * Eigen::Vector3d(-f.cx / f.fx, (v - f.cy) / f.fy, 1.0);
      const float* row = f.depth_m.data() + static_cast<std::size_t>(v) * width;
      for (int k = 0; k < 3; ++k) {
        const float r0 = static_cast<float>(ray_0[k]), du = static_cast<float>(ray_du[k]);
        const float tk = static_cast<float>(t[k]);
        float* const a = out.end_a[k].data();
        float* const b = out.end_b[k].data();
        std::int32_t* const ca = out.cell_a[k].data();
        std::int32_t* const cb = out.cell_b[k].data();
        int u = 0;
#if defined(__SSE2__)
        // The scalar loop below, four pixels at a time (the same float operations; SSE2 is part
        // of x86-64).
        const __m128 v_mu = _mm_set1_ps(mu), v_min = _mm_set1_ps(kMinNear), v_one = _mm_set1_ps(1);
        const __m128 v_r0 = _mm_set1_ps(r0), v_du = _mm_set1_ps(du), v_t = _mm_set1_ps(tk);
        const __m128 v_lo = _mm_set1_ps(-kFloorLimit), v_hi = _mm_set1_ps(kFloorLimit);
        const __m128 v_lane = _mm_set_ps(3, 2, 1, 0);
        auto floor_to_int = [&](__m128 x) {
          x = _mm_min_ps(_mm_max_ps(x, v_lo), v_hi);
          const __m128i i = _mm_cvttps_epi32(x);
          const __m128 below = _mm_cmplt_ps(x, _mm_cvtepi32_ps(i));  // all ones: subtract 1
          return _mm_add_epi32(i, _mm_castps_si128(below));
        };
        for (; u + 4 <= width; u += 4) {
          const __m128 depth = _mm_loadu_ps(row + u);
          const __m128 valid = _mm_cmpord_ps(depth, depth);
          const __m128 z = Select(valid, depth, v_one);
          const __m128 uf = _mm_add_ps(_mm_set1_ps(static_cast<float>(u)), v_lane);
          const __m128 ray = _mm_add_ps(v_r0, _mm_mul_ps(uf, v_du));
          const __m128 a_u =
              _mm_add_ps(_mm_mul_ps(ray, _mm_max_ps(_mm_sub_ps(z, v_mu), v_min)), v_t);
          const __m128 b_u = _mm_add_ps(_mm_mul_ps(ray, _mm_add_ps(z, v_mu)), v_t);
          _mm_storeu_ps(a + u, a_u);
          _mm_storeu_ps(b + u, b_u);
          _mm_storeu_si128(reinterpret_cast<__m128i*>(ca + u), floor_to_int(a_u));
          _mm_storeu_si128(reinterpret_cast<__m128i*>(cb + u), floor_to_int(b_u));
        }
#endif
        for (; u < width; ++u) {
          const float depth = row[u];
          const float z = depth == depth ? depth : 1.0f;  // NaN: any finite value, skipped
          const float ray = r0 + static_cast<float>(u) * du;
          const float z0 = z - mu;
          const float a_u = ray * (z0 < kMinNear ? kMinNear : z0) + tk;
          const float b_u = ray * (z + mu) + tk;
          a[u] = a_u;
          b[u] = b_u;
          ca[u] = FloorToInt(a_u);
          cb[u] = FloorToInt(b_u);
        }
      }
      CrossingOrders(width, &out);
      MarkRepeatedWalks(row, width, &out);
      for (int u = 0; u < width; ++u) {
        if (out.repeats[u] || std::isnan(row[u])) continue;
        const std::int32_t ends[6] = {out.cell_a[0][u], out.cell_a[1][u], out.cell_a[2][u],
                                      out.cell_b[0][u], out.cell_b[1][u], out.cell_b[2][u]};
        const float a[3] = {out.end_a[0][u], out.end_a[1][u], out.end_a[2][u]};
        const float b[3] = {out.end_b[0][u], out.end_b[1][u], out.end_b[2][u]};
        WalkSegment(a, b, ends, ends + 3, out.crossing_order[u], &out);
      }
    }
  });
  std::vector<std::uint64_t> keys;
  for (const KeyCollector& c : collectors) keys.insert(keys.end(), c.keys.begin(), c.keys.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

}  // namespace

namespace {

/// Accessors of one grid's trees (the colour tree optional).
struct GridAccessors {
  explicit GridAccessors(TsdfGrid::Impl& g) : tsdf(g.tsdf->tree()), weight(g.weight->tree()) {
    if (g.color) {
      color = std::make_unique<openvdb::tree::ValueAccessor<ColorTree>>(g.color->tree());
    }
  }
  /// The leaves of the block at `origin`, false when it is not allocated. The trees share one
  /// topology (TsdfGrid invariant): when the tsdf leaf exists the others do too.
  bool Probe(const openvdb::Coord& origin, BlockRefs* b) {
    b->tsdf = tsdf.probeLeaf(origin);
    if (b->tsdf == nullptr) return false;
    b->weight = weight.probeLeaf(origin);
    if (color) b->color = color->probeLeaf(origin);
    assert(b->weight && (!color || b->color));
    return true;
  }
  openvdb::tree::ValueAccessor<TsdfTree> tsdf;
  openvdb::tree::ValueAccessor<WeightTree> weight;
  std::unique_ptr<openvdb::tree::ValueAccessor<ColorTree>> color;
};

}  // namespace

std::vector<BlockRefs> AllocateBlocks(const PreparedFrame& f, TsdfGrid* grid) {
  assert(grid != nullptr);
  const std::vector<std::uint64_t> keys = BandBlockKeys(f);
  // Existing blocks are looked up serially; new leaves are built in parallel (their first touch
  // of fresh memory dominates) and inserted serially: OpenVDB trees are not safe for concurrent
  // topology changes.
  GridAccessors acc(grid->impl());
  std::vector<BlockRefs> blocks(keys.size());
  std::vector<std::size_t> missing;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (!acc.Probe(KeyToOrigin(keys[i]), &blocks[i])) missing.push_back(i);
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, missing.size(), 16), [&](const auto& r) {
    for (std::size_t m = r.begin(); m != r.end(); ++m) {
      BlockRefs& b = blocks[missing[m]];
      const openvdb::Coord origin = KeyToOrigin(keys[missing[m]]);
      b.tsdf = new TsdfLeaf(origin, kTsdfBackground, false);
      b.weight = new WeightLeaf(origin, kWeightBackground, false);
      if (acc.color) b.color = new ColorLeaf(origin, kColorBackground, false);
    }
  });
  for (const std::size_t i : missing) {  // the trees take ownership
    acc.tsdf.addLeaf(blocks[i].tsdf);
    acc.weight.addLeaf(blocks[i].weight);
    if (acc.color) acc.color->addLeaf(blocks[i].color);
  }
  return blocks;
}

std::vector<BlockRefs> FindBlocks(const PreparedFrame& f, TsdfGrid* grid) {
  assert(grid != nullptr);
  GridAccessors acc(grid->impl());
  std::vector<BlockRefs> blocks;
  for (const std::uint64_t key : BandBlockKeys(f)) {
    BlockRefs b;
    if (acc.Probe(KeyToOrigin(key), &b)) blocks.push_back(b);
  }
  return blocks;
}

void StampMetadata(const std::string& name, const IntegratorOptions& options, TsdfGrid* grid) {
  grid->SetMetadata("integrator", name);
  grid->SetMetadata("integrator_parameters", DescribeOptions(options));
}

}  // namespace dg::mapping::internal
