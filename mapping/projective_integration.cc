#include "mapping/projective_integration.h"

#include <tbb/enumerable_thread_specific.h>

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

inline std::int64_t FastFloor(double x) {
  const auto i = static_cast<std::int64_t>(x);  // truncates towards zero
  return i - static_cast<std::int64_t>(x < static_cast<double>(i));
}

// Per-thread key list with a direct-mapped cache that drops most repeats (neighbouring pixels
// cross the same blocks).
struct KeyCollector {
  static constexpr std::size_t kCacheSize = 4096;
  std::vector<std::uint64_t> keys;
  std::array<std::uint64_t, kCacheSize> cache;
  std::uint64_t last = ~std::uint64_t{0};
  std::int64_t previous_ends[6] = {0, 0, 0, 0, 0, 0};  // first and last block of the last walk
  bool has_previous = false;
  KeyCollector() { cache.fill(~std::uint64_t{0}); }
  /// True when a walk from block a to block b repeats the previous one (neighbouring pixels).
  bool Repeats(const std::int64_t* a, const std::int64_t* b) {
    const bool same = has_previous && a[0] == previous_ends[0] && a[1] == previous_ends[1] &&
                      a[2] == previous_ends[2] && b[0] == previous_ends[3] &&
                      b[1] == previous_ends[4] && b[2] == previous_ends[5];
    std::copy(a, a + 3, previous_ends);
    std::copy(b, b + 3, previous_ends + 3);
    has_previous = true;
    return same;
  }
  void Add(std::int64_t bx, std::int64_t by, std::int64_t bz) {
    std::uint64_t key;
    if (!BlockKey(bx, by, bz, &key) || key == last) return;
    last = key;
    const std::size_t slot = (key * 0x9E3779B97F4A7C15ull) >> 52;  // top 12 bits
    if (cache[slot] == key) return;
    cache[slot] = key;
    keys.push_back(key);
  }
};

// 3-D DDA (Amanatides & Woo) from a to b in block units; adds every block the segment crosses.
void WalkSegment(const Eigen::Vector3d& a, const Eigen::Vector3d& b, KeyCollector* out) {
  std::int64_t cell[3], last[3];
  for (int i = 0; i < 3; ++i) {
    cell[i] = FastFloor(a[i]);
    last[i] = FastFloor(b[i]);
  }
  // Common cases without a walk: both ends in one block, or in two face-adjacent blocks; a
  // pixel whose ends repeat its left neighbour's adds nothing new then.
  const std::int64_t dx = last[0] - cell[0], dy = last[1] - cell[1], dz = last[2] - cell[2];
  const std::int64_t manhattan = std::abs(dx) + std::abs(dy) + std::abs(dz);
  if (out->Repeats(cell, last) && manhattan <= 1) return;
  out->Add(cell[0], cell[1], cell[2]);
  if (manhattan == 0) return;
  if (manhattan == 1) {
    out->Add(last[0], last[1], last[2]);
    return;
  }
  std::int64_t step[3];
  double t_max[3], t_delta[3];
  for (int i = 0; i < 3; ++i) {
    const double dir = b[i] - a[i];
    if (dir > 0) {
      step[i] = 1;
      t_delta[i] = 1.0 / dir;
      t_max[i] = (static_cast<double>(cell[i]) + 1.0 - a[i]) * t_delta[i];
    } else if (dir < 0) {
      step[i] = -1;
      t_delta[i] = -1.0 / dir;
      t_max[i] = (a[i] - static_cast<double>(cell[i])) * t_delta[i];
    } else {
      step[i] = 0;
      t_delta[i] = std::numeric_limits<double>::infinity();
      t_max[i] = std::numeric_limits<double>::infinity();
    }
  }
  // A segment of length L blocks crosses at most 3 (L + 1) block faces; 1024 is a safety net.
  for (int iter = 0; iter < 1024; ++iter) {
    const int axis =
        t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    if (t_max[axis] > 1.0) break;
    cell[axis] += step[axis];
    t_max[axis] += t_delta[axis];
    out->Add(cell[0], cell[1], cell[2]);
    if (cell[0] == last[0] && cell[1] == last[1] && cell[2] == last[2]) break;
  }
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
std::vector<std::uint64_t> BandBlockKeys(const PreparedFrame& f) {
  const double inv_block = 1.0 / (f.voxel_size_m * kBlockDim);
  // World point in block units: s = (R_w_c p_c + t_w_c) / (8 tau); voxel i spans [i, i+1) tau.
  const Eigen::Matrix3d A = f.T_w_c.linear() * inv_block;
  const Eigen::Vector3d t = f.T_w_c.translation() * inv_block;
  const double mu = f.truncation_m;

  tbb::enumerable_thread_specific<KeyCollector> collectors;
  tbb::parallel_for(tbb::blocked_range<int>(0, f.height, 4), [&](const auto& rows) {
    KeyCollector& out = collectors.local();
    const Eigen::Vector3d ray_du = A.col(0) / f.fx;  // change of the world ray per pixel in u
    for (int v = rows.begin(); v != rows.end(); ++v) {
      // World ray of pixel (0, v), in block units per metre of depth.
      const Eigen::Vector3d ray_0 = A * Eigen::Vector3d(-f.cx / f.fx, (v - f.cy) / f.fy, 1.0);
      const float* row = f.depth_m.data() + static_cast<std::size_t>(v) * f.width;
      for (int u = 0; u < f.width; ++u) {
        const float z = row[u];
        if (std::isnan(z)) continue;
        const Eigen::Vector3d ray = ray_0 + static_cast<double>(u) * ray_du;
        const double z0 = std::max(z - mu, 1e-3);
        const double z1 = z + mu;
        WalkSegment(ray * z0 + t, ray * z1 + t, &out);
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
