#include "mapping/rfusion_integrator.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <cassert>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <ctime>
#include <unordered_map>
#include <vector>

#include "mapping/depth_noise.h"
#include "mapping/projective_integration.h"

namespace dg::mapping {

namespace {

constexpr int kVoxels = kBlockDim * kBlockDim * kBlockDim;  // 512
// Voxel masks of a block: one byte per z-row of 8 voxels, row = x * 8 + y, bit z (the layout of
// OpenVDB's value masks, so LocalIndex(x, y, z) = 8 * row + z).
constexpr int kRows = kBlockDim * kBlockDim;  // 64
using RowMask = std::array<std::uint8_t, kRows>;

inline int LocalIndex(int x, int y, int z) {
  return (x << (2 * kBlockLog2Dim)) | (y << kBlockLog2Dim) | z;
}

// A band voxel (in a kept difference term) and its Gauss-Seidel row, see step 4, with every
// coefficient divided by A_vv: x_GS = r + sum_a own_a (x_lo + x_hi) + lo_a (2 x_lo - x_lo2) +
// hi_a (2 x_hi - x_hi2).
struct BandVoxel {
  std::uint16_t padded;   ///< index in the block's padded 12^3 copy
  std::uint8_t own_axes;  ///< bit a: the term on axis a centred at v is kept
  std::uint8_t unused = 0;
  float r;      ///< (W xbar + w y) / A_vv
  float own;    ///< 2 lambda_v / A_vv (for the axes of own_axes)
  float lo[3];  ///< lambda of the term centred at v - e_a / A_vv (or 0)
  float hi[3];  ///< lambda of the term centred at v + e_a / A_vv (or 0)
};
static_assert(sizeof(BandVoxel) == 36, "the sweeps stream the band rows: keep them small");

// What the solve keeps of a voxel of S.
struct VoxelRow {
  float wsum;    ///< W + w
  float rhs;     ///< W xbar + w y
  float lambda;  ///< lambda_v
};

// One block of the solve: a block the frame updates (index < frame_blocks) or an observed grid
// block beside one (constants).
struct SolveBlock {
  openvdb::Coord origin;
  std::array<int, 6> neighbour;  ///< -x, +x, -y, +y, -z, +z (or -1)
  internal::BlockRefs refs;      ///< the frame's leaves (frame blocks)
  /// The block's values: the leaf's D, which holds the iterate for the voxels of S (frame blocks)
  /// and the grid value elsewhere.
  const float* x = nullptr;
  RowMask in_s;    ///< voxels of S (frame blocks; none in constant blocks)
  RowMask usable;  ///< observed (before or now) and not clamped
  RowMask centre;  ///< in S, not clamped, lambda > 0: may centre a term
};

// Per frame block: the system's diagonal data and the band rows.
struct FrameBlockData {
  std::array<VoxelRow, kVoxels> row;  ///< voxels of S
  std::array<RowMask, 3> terms_on;    ///< per axis: the voxels centring a kept term on it
  std::vector<BandVoxel> band;        ///< the block's band voxels, in colour order (step 4)
  std::size_t unknowns = 0;           ///< voxels of S in the block
  std::size_t terms = 0;              ///< kept difference terms centred in the block
};

// Scratch memory of one frame's solve, kept per calling thread so that a live map does not
// allocate (and page-fault in) a few megabytes per frame. Integrate never runs twice at once on
// one thread, so one workspace per thread serves any number of integrators and grids.
struct Workspace {
  std::vector<SolveBlock> blocks;  ///< [0, block_count): frame blocks, then constant neighbours
  std::size_t block_count = 0;
  std::vector<FrameBlockData> frame;  ///< [0, frame_blocks)
  std::unordered_map<std::uint64_t, int> index;
  std::array<std::vector<std::size_t>, 2> parity;

  SolveBlock& Add() {
    if (block_count == blocks.size()) blocks.emplace_back();
    return blocks[block_count++];
  }
};

constexpr int kHalo = 2;
constexpr int kPadded = kBlockDim + 2 * kHalo;  // 12
inline int PaddedIndex(int x, int y, int z) {
  return ((x + kHalo) * kPadded + (y + kHalo)) * kPadded + (z + kHalo);
}

inline std::uint64_t OriginKey(const openvdb::Coord& o) {
  auto axis = [](int v) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(v >> kBlockLog2Dim) +
                                      (std::int64_t{1} << 20)) &
           ((std::uint64_t{1} << 21) - 1);
  };
  return (axis(o.x()) << 42) | (axis(o.y()) << 21) | axis(o.z());
}

// Padded index -> local index (interior cells only).
struct PaddedToLocal {
  std::array<std::uint16_t, kPadded * kPadded * kPadded> table{};
  PaddedToLocal() {
    for (int x = 0; x < kBlockDim; ++x) {
      for (int y = 0; y < kBlockDim; ++y) {
        for (int z = 0; z < kBlockDim; ++z) {
          table[static_cast<std::size_t>(PaddedIndex(x, y, z))] =
              static_cast<std::uint16_t>(LocalIndex(x, y, z));
        }
      }
    }
  }
  std::uint16_t operator[](std::size_t padded) const { return table[padded]; }
};
const PaddedToLocal kPaddedToLocal;

inline int Popcount8(std::uint8_t v) { return __builtin_popcount(v); }

// The masks of a block before the frame: observed = the leaf's value mask, usable = observed and
// |D| < 1 - eps; nothing in S yet.
void ObservedMasks(const TsdfLeaf::NodeMaskType& mask, const float* D, float clamp_limit,
                   SolveBlock* sb) {
  for (int r = 0; r < kRows; ++r) {
    const auto observed = mask.template getWord<std::uint8_t>(static_cast<openvdb::Index>(r));
    unsigned clamped = 0;
    for (int z = 0; z < kBlockDim; ++z) {
      clamped |= static_cast<unsigned>(std::abs(D[r * kBlockDim + z]) >= clamp_limit) << z;
    }
    const auto rr = static_cast<std::size_t>(r);
    sb->usable[rr] = static_cast<std::uint8_t>(observed & ~clamped);
    sb->in_s[rr] = 0;
    sb->centre[rr] = 0;
  }
}

// A voxel reached from (block b, local l) by k steps along `axis` (|k| <= 2 < 8, so it lies in b
// or its face neighbour).
struct Loc {
  int block = -1;
  int index = 0;
};

inline Loc Step(const std::vector<SolveBlock>& blocks, int b, const std::array<int, 3>& l, int axis,
                int k) {
  std::array<int, 3> p = l;
  p[axis] += k;
  if (p[axis] < 0) {
    b = blocks[static_cast<std::size_t>(b)].neighbour[static_cast<std::size_t>(2 * axis)];
    p[axis] += kBlockDim;
  } else if (p[axis] >= kBlockDim) {
    b = blocks[static_cast<std::size_t>(b)].neighbour[static_cast<std::size_t>(2 * axis + 1)];
    p[axis] -= kBlockDim;
  }
  return Loc{b, LocalIndex(p[0], p[1], p[2])};
}

inline std::array<int, 3> LocalCoords(int i) {
  return {i >> (2 * kBlockLog2Dim), (i >> kBlockLog2Dim) & (kBlockDim - 1), i & (kBlockDim - 1)};
}

// Copies a per-voxel array of the block (`data(block)`, the iterate x) and two layers of each face
// neighbour (`none` where there is none; never read as data, the terms need observed voxels)
// into the padded 12^3 array. Edges and corners of the padding are not used by the
// axis-aligned stencils and stay unset.
template <typename T, typename Data>
void FillPadded(const std::vector<SolveBlock>& blocks, const SolveBlock& sb, const Data& data,
                T none, T* p) {
  const T* own = data(sb);
  for (int x = 0; x < kBlockDim; ++x) {
    for (int y = 0; y < kBlockDim; ++y) {
      std::copy_n(own + LocalIndex(x, y, 0), kBlockDim, p + PaddedIndex(x, y, 0));
    }
  }
  for (int side = 0; side < 2; ++side) {
    const int nx = sb.neighbour[static_cast<std::size_t>(side)];
    const int ny = sb.neighbour[static_cast<std::size_t>(2 + side)];
    const int nz = sb.neighbour[static_cast<std::size_t>(4 + side)];
    const T* sx = nx < 0 ? nullptr : data(blocks[static_cast<std::size_t>(nx)]);
    const T* sy = ny < 0 ? nullptr : data(blocks[static_cast<std::size_t>(ny)]);
    const T* sz = nz < 0 ? nullptr : data(blocks[static_cast<std::size_t>(nz)]);
    for (int k = 1; k <= kHalo; ++k) {
      const int pc = side == 0 ? -k : kBlockDim - 1 + k;  // padded coordinate along the axis
      const int lc = side == 0 ? kBlockDim - k : k - 1;   // the neighbour's local coordinate
      for (int s = 0; s < kBlockDim; ++s) {
        T* px = p + PaddedIndex(pc, s, 0);
        T* py = p + PaddedIndex(s, pc, 0);
        if (sx) {
          std::copy_n(sx + LocalIndex(lc, s, 0), kBlockDim, px);
        } else {
          std::fill_n(px, kBlockDim, none);
        }
        if (sy) {
          std::copy_n(sy + LocalIndex(s, lc, 0), kBlockDim, py);
        } else {
          std::fill_n(py, kBlockDim, none);
        }
        for (int t = 0; t < kBlockDim; ++t) {
          p[PaddedIndex(s, t, pc)] = sz ? sz[LocalIndex(s, t, lc)] : none;
        }
      }
    }
  }
}

template <typename Fn>
void ParallelOver(std::size_t n, const Fn& fn) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) fn(i);
  });
}

// 5'. Exact reference: assemble A = diag(W + w) + D^T Lambda D term by term over all of S and
// solve by sparse LDLT (double precision); the result replaces x of the frame's unknowns.
void SolveExact(Workspace& ws, std::size_t frame_blocks) {
  std::vector<SolveBlock>& blocks = ws.blocks;
  std::vector<std::vector<int>> ids(frame_blocks);
  int n = 0;
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    ids[b].assign(kVoxels, -1);
    for (int i = 0; i < kVoxels; ++i) {
      if (blocks[b].in_s[static_cast<std::size_t>(i >> 3)] & (1u << (i & 7))) {
        ids[b][static_cast<std::size_t>(i)] = n++;
      }
    }
  }
  auto id_of = [&](const Loc& c) {
    return c.block >= 0 && static_cast<std::size_t>(c.block) < frame_blocks
               ? ids[static_cast<std::size_t>(c.block)][static_cast<std::size_t>(c.index)]
               : -1;
  };
  auto term = [&](const Loc& c, int axis) {
    return c.block >= 0 && static_cast<std::size_t>(c.block) < frame_blocks &&
           (ws.frame[static_cast<std::size_t>(c.block)]
                .terms_on[static_cast<std::size_t>(axis)][static_cast<std::size_t>(c.index >> 3)] &
            (1u << (c.index & 7)));
  };
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs(n);
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    for (int i = 0; i < kVoxels; ++i) {
      const int id = ids[b][static_cast<std::size_t>(i)];
      if (id < 0) continue;
      triplets.emplace_back(id, id, ws.frame[b].row[static_cast<std::size_t>(i)].wsum);
      rhs[id] = ws.frame[b].row[static_cast<std::size_t>(i)].rhs;
    }
  }
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    for (int i = 0; i < kVoxels; ++i) {
      const Loc centre{static_cast<int>(b), i};
      const std::array<int, 3> l = LocalCoords(i);
      for (int a = 0; a < 3; ++a) {
        if (!term(centre, a)) continue;
        const double lam = ws.frame[b].row[static_cast<std::size_t>(i)].lambda;
        const std::array<Loc, 3> s = {Step(blocks, static_cast<int>(b), l, a, -1), centre,
                                      Step(blocks, static_cast<int>(b), l, a, +1)};
        const std::array<double, 3> c = {1.0, -2.0, 1.0};
        for (std::size_t p = 0; p < 3; ++p) {
          const int row = id_of(s[p]);
          if (row < 0) continue;
          for (std::size_t q = 0; q < 3; ++q) {
            const double value = lam * c[p] * c[q];
            const int col = id_of(s[q]);
            if (col >= 0) {
              triplets.emplace_back(row, col, value);
            } else {
              rhs[row] -= value * blocks[static_cast<std::size_t>(s[q].block)]
                                      .x[static_cast<std::size_t>(s[q].index)];
            }
          }
        }
      }
    }
  }
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(triplets.begin(), triplets.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(A);
  assert(ldlt.info() == Eigen::Success);  // A is symmetric positive definite (W + w > 0)
  const Eigen::VectorXd x = ldlt.solve(rhs);
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    for (int i = 0; i < kVoxels; ++i) {
      const int id = ids[b][static_cast<std::size_t>(i)];
      if (id >= 0) blocks[b].refs.tsdf->buffer().data()[i] = static_cast<float>(x[id]);
    }
  }
}

}  // namespace

RFusionIntegrator::RFusionIntegrator(const IntegratorOptions& options) : Integrator(options) {}

void RFusionIntegrator::Integrate(const cv::Mat& depth_m, const Camera& camera, const Pose& T_w_c,
                                  TsdfGrid* grid, const cv::Mat& color,
                                  const PoseUncertainty& pose_uncertainty) {
  Run(false, depth_m, camera, T_w_c, grid, color, nullptr, pose_uncertainty);
}

void RFusionIntegrator::IntegrateWithStats(const cv::Mat& depth_m, const Camera& camera,
                                           const Pose& T_w_c, TsdfGrid* grid, const cv::Mat& color,
                                           RFusionStats* stats,
                                           const PoseUncertainty& pose_uncertainty) const {
  Run(false, depth_m, camera, T_w_c, grid, color, stats, pose_uncertainty);
}

void RFusionIntegrator::IntegrateExact(const cv::Mat& depth_m, const Camera& camera,
                                       const Pose& T_w_c, TsdfGrid* grid, const cv::Mat& color,
                                       RFusionStats* stats,
                                       const PoseUncertainty& pose_uncertainty) const {
  Run(true, depth_m, camera, T_w_c, grid, color, stats, pose_uncertainty);
}

void RFusionIntegrator::Run(bool exact, const cv::Mat& depth_m, const Camera& camera,
                            const Pose& T_w_c, TsdfGrid* grid, const cv::Mat& color,
                            RFusionStats* stats, const PoseUncertainty& pose_uncertainty) const {
  assert(grid != nullptr);
#ifdef DG_RFUSION_CPU_TIMERS  // local profiling only: process CPU time per stage
  struct Clock {
    static double now() {
      timespec ts{};
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
      return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
    }
  };
  const auto ms_since = [](double t) { return Clock::now() - t; };
#else
  using Clock = std::chrono::steady_clock;
  const auto ms_since = [](Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
  };
#endif
  RFusionStats local_stats;
  auto t = Clock::now();
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> refs = internal::AllocateBlocks(frame, grid);
  const std::size_t frame_blocks = refs.size();

  // λ follows the frame's depth noise (docs/mapping.md "RFusion").
  if (options_.rfusion_noise_knee_voxels > 0.0 && options_.rfusion_lambda0 > 0.0) {
    DepthNoiseEstimateOptions noise_options;
    noise_options.min_depth_m = options_.min_depth_m;
    noise_options.max_depth_m = options_.max_depth_m;
    local_stats.noise_sigma_m = EstimateDepthNoise(depth_m, noise_options).sigma_m;
    const double ratio =
        local_stats.noise_sigma_m / (options_.rfusion_noise_knee_voxels * grid->voxel_size_m());
    local_stats.lambda_scale = std::min(options_.rfusion_max_lambda_scale, ratio * ratio);
  }
  const float lambda0 = static_cast<float>(options_.rfusion_lambda0 * local_stats.lambda_scale);
  const float w_ref = static_cast<float>(options_.rfusion_reference_weight);
  const float clamp_limit = 1.0f - static_cast<float>(options_.rfusion_clamp_epsilon);
  const float max_weight = static_cast<float>(options_.max_weight);
  // [choice] A prior below 1e-8 w moves no D by a float ulp (|dx| <~ 4 lambda / w): such frames
  // (clean depth: its noise estimate is ~1e-7 m, scale ~1e-9) skip the solve and are weighted.
  constexpr float kNegligibleLambda = 1e-8f;
  const bool regularise = lambda0 > kNegligibleLambda;
  local_stats.prepare_ms = ms_since(t);

  // A thread_local is not captured by the lambdas below (TBB workers would see their own):
  // they capture this reference to the calling thread's workspace.
  thread_local Workspace thread_workspace;
  Workspace& ws = thread_workspace;
  ws.block_count = 0;
  if (ws.blocks.capacity() < 2 * frame_blocks) ws.blocks.reserve(2 * frame_blocks);
  for (std::size_t b = 0; b < frame_blocks; ++b) ws.Add();
  if (ws.frame.size() < frame_blocks) ws.frame.resize(frame_blocks);
  std::vector<SolveBlock>& blocks = ws.blocks;

  // 1. One pass over the frame's blocks (the shared scheme, ALGORITHMS.md §2). Per block first
  // the snapshot: the grid values and, from the old value mask, unobserved / constant (clamped
  // when |D| >= 1 - eps). Then per measured voxel (y, w), now in S: the weighted result (§3,
  // the same float operations as WeightedIntegrator, so lambda0 = 0 reproduces it bit for bit)
  // goes to the leaf and is the warm start x; W + w, the right-hand side W xbar + w y and
  // lambda_v = lambda0 w_ref / (w_ref + W_v) (§5) are kept for the solve, and the voxel is
  // clamped when |y| or, with W > 0, |xbar| is. W <- min(W + w, W_max) is final here; only D of
  // the band voxels changes later. Colour follows the weighted gain.
  t = Clock::now();
  struct Fuse {
    SolveBlock* blocks;
    FrameBlockData* data;
    const internal::BlockRefs* refs;
    float lambda0, w_ref, clamp_limit, max_weight;
    bool regularise;
    void BeginBlock(std::size_t b) const {
      SolveBlock& sb = blocks[b];
      sb.refs = refs[b];
      sb.origin = refs[b].tsdf->origin();
      sb.neighbour.fill(-1);
      const float* D = refs[b].tsdf->buffer().data();
      sb.x = D;
      ObservedMasks(refs[b].tsdf->getValueMask(), D, clamp_limit, &sb);
      data[b].unknowns = 0;
      data[b].terms = 0;
      data[b].band.clear();
    }
    float operator()(std::size_t b, int n, float y, float w, float* D, float* W) const {
      const float prior = *W;
      const float xbar = *D;
      const float sum = prior + w;
      const float inv_sum = 1.0f / sum;
      const float rhs = prior * xbar + w * y;
      const float x = rhs * inv_sum;
      *D = x;
      *W = std::min(sum, max_weight);
      const auto v = static_cast<std::size_t>(n);
      SolveBlock& sb = blocks[b];
      const auto row = static_cast<std::size_t>(n >> 3);
      const auto bit = static_cast<std::uint8_t>(1u << (n & 7));
      sb.in_s[row] |= bit;
      if (regularise) {
        FrameBlockData& fb = data[b];
        const float lambda = lambda0 * w_ref / (w_ref + prior);
        fb.row[v] = VoxelRow{sum, rhs, lambda};
        const bool clamped =
            std::abs(y) >= clamp_limit || (prior > 0.0f && std::abs(xbar) >= clamp_limit);
        if (clamped) {
          sb.usable[row] &= static_cast<std::uint8_t>(~bit);
        } else {
          sb.usable[row] |= bit;
          if (lambda > 0.0f) sb.centre[row] |= bit;
        }
      }
      return w * inv_sum;  // the gain w / (W + w)
    }
  };
  internal::UpdateBlocksIndexed(frame, refs,
                                Fuse{blocks.data(), ws.frame.data(), refs.data(), lambda0, w_ref,
                                     clamp_limit, max_weight, regularise});
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    std::size_t count = 0;
    for (const std::uint8_t r : blocks[b].in_s) count += static_cast<std::size_t>(Popcount8(r));
    ws.frame[b].unknowns = count;
    local_stats.unknowns += count;
  }
  local_stats.measure_ms = ms_since(t);

  if (!regularise) {
    // No prior: the leaves hold the weighted result already.
    internal::StampMetadata(Name(), options_, grid);
    if (stats) *stats = local_stats;
    return;
  }

  // 2. Face neighbours: frame blocks, or grid blocks the frame does not touch (constants).
  t = Clock::now();
  ws.index.clear();
  ws.index.reserve(frame_blocks * 2);
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    ws.index[OriginKey(blocks[b].origin)] = static_cast<int>(b);
  }
  {
    const TsdfGrid::Impl& g = grid->impl();
    openvdb::tree::ValueAccessor<const TsdfTree> acc(g.tsdf->constTree());
    for (std::size_t b = 0; b < frame_blocks; ++b) {
      for (int n = 0; n < 6; ++n) {
        openvdb::Coord o = blocks[b].origin;
        o[n / 2] += (n % 2 == 0 ? -kBlockDim : kBlockDim);
        const std::uint64_t key = OriginKey(o);
        auto it = ws.index.find(key);
        if (it == ws.index.end()) {
          const TsdfLeaf* leaf = acc.probeConstLeaf(o);
          if (leaf == nullptr) continue;
          SolveBlock& sb = ws.Add();  // may move `blocks`' storage: index it again below
          sb.origin = o;
          sb.neighbour.fill(-1);
          sb.x = leaf->buffer().data();
          ObservedMasks(leaf->getValueMask(), sb.x, clamp_limit, &sb);
          it = ws.index.emplace(key, static_cast<int>(ws.block_count - 1)).first;
        }
        blocks[b].neighbour[static_cast<std::size_t>(n)] = it->second;
      }
    }
  }

  local_stats.neighbours_ms = ms_since(t);
  t = Clock::now();
  // 3. Kept difference terms (band restriction, ALGORITHMS.md §5 "Measured facts"): centre in S,
  // unclamped, with lambda > 0, both outer voxels observed and unclamped. 4. The band voxels
  // (those in a kept term) with their row of A = diag(W + w) + D^T Lambda D: the terms containing
  // v are centred at v (coefficients 1, -2, 1) or at v -+ e_a (v is their outer voxel). Per axis
  // lambda_own, lambda_lo, lambda_hi (0 for a dropped term) give
  // A_vv = W + w + sum_a 4 lambda_own + lambda_lo + lambda_hi and the Gauss-Seidel update below.
  // Both in one pass per block, on bit masks: the block's masks padded by two layers of its face
  // neighbours' (one 16-bit word per z-row, bit z + 2) give the terms centred in the block and in
  // the first layer around it (their lambda_lo / lambda_hi) with a few word operations per row.
  // The band is listed by colour (x + y + z) mod 3 (local coordinates), then in index order: the
  // rows couple v only with v +- e_a and v +- 2 e_a, which never share a colour, so the updates
  // of one colour are independent (no dependency chain from voxel to voxel in the sweep) and the
  // order is still a Gauss-Seidel order.
  constexpr int kCells = kPadded * kPadded * kPadded;
  constexpr int kStride[3] = {kPadded * kPadded, kPadded, 1};
  ParallelOver(frame_blocks, [&](std::size_t b) {
    SolveBlock& sb = blocks[b];
    FrameBlockData& fb = ws.frame[b];
    const SolveBlock* nb[6];
    for (int k = 0; k < 6; ++k) {
      const int n = sb.neighbour[static_cast<std::size_t>(k)];
      nb[k] = n < 0 ? nullptr : &blocks[static_cast<std::size_t>(n)];
    }
    // Padded masks P[X][Y], X = x + 2, Y = y + 2, bit z + 2.
    using Padded = std::array<std::array<std::uint16_t, kPadded>, kPadded>;
    Padded U{}, C{};
    for (int x = 0; x < kBlockDim; ++x) {
      for (int y = 0; y < kBlockDim; ++y) {
        const int r = x * kBlockDim + y;
        std::uint16_t u = static_cast<std::uint16_t>(sb.usable[static_cast<std::size_t>(r)] << 2);
        std::uint16_t c = static_cast<std::uint16_t>(sb.centre[static_cast<std::size_t>(r)] << 2);
        if (nb[4]) {  // -z: its z = 6, 7 -> bits 0, 1
          u = static_cast<std::uint16_t>(u | (nb[4]->usable[static_cast<std::size_t>(r)] >> 6));
          c = static_cast<std::uint16_t>(c | (nb[4]->centre[static_cast<std::size_t>(r)] >> 6));
        }
        if (nb[5]) {  // +z: its z = 0, 1 -> bits 10, 11
          u = static_cast<std::uint16_t>(u |
                                         ((nb[5]->usable[static_cast<std::size_t>(r)] & 3) << 10));
          c = static_cast<std::uint16_t>(c |
                                         ((nb[5]->centre[static_cast<std::size_t>(r)] & 3) << 10));
        }
        U[static_cast<std::size_t>(x + 2)][static_cast<std::size_t>(y + 2)] = u;
        C[static_cast<std::size_t>(x + 2)][static_cast<std::size_t>(y + 2)] = c;
      }
    }
    for (int k = 0; k < 2; ++k) {  // layers X = k (x = k - 2) and X = 10 + k (x = 8 + k)
      for (int s = 0; s < kBlockDim; ++s) {
        const auto lo_row = static_cast<std::size_t>((6 + k) * kBlockDim + s);  // -x: x = 6, 7
        const auto hi_row = static_cast<std::size_t>(k * kBlockDim + s);        // +x: x = 0, 1
        const auto S = static_cast<std::size_t>(s + 2);
        if (nb[0]) {
          U[static_cast<std::size_t>(k)][S] =
              static_cast<std::uint16_t>(nb[0]->usable[lo_row] << 2);
          C[static_cast<std::size_t>(k)][S] =
              static_cast<std::uint16_t>(nb[0]->centre[lo_row] << 2);
        }
        if (nb[1]) {
          U[static_cast<std::size_t>(10 + k)][S] =
              static_cast<std::uint16_t>(nb[1]->usable[hi_row] << 2);
          C[static_cast<std::size_t>(10 + k)][S] =
              static_cast<std::uint16_t>(nb[1]->centre[hi_row] << 2);
        }
        const auto lo_col = static_cast<std::size_t>(s * kBlockDim + 6 + k);  // -y: y = 6, 7
        const auto hi_col = static_cast<std::size_t>(s * kBlockDim + k);      // +y: y = 0, 1
        if (nb[2]) {
          U[S][static_cast<std::size_t>(k)] =
              static_cast<std::uint16_t>(nb[2]->usable[lo_col] << 2);
          C[S][static_cast<std::size_t>(k)] =
              static_cast<std::uint16_t>(nb[2]->centre[lo_col] << 2);
        }
        if (nb[3]) {
          U[S][static_cast<std::size_t>(10 + k)] =
              static_cast<std::uint16_t>(nb[3]->usable[hi_col] << 2);
          C[S][static_cast<std::size_t>(10 + k)] =
              static_cast<std::uint16_t>(nb[3]->centre[hi_col] << 2);
        }
      }
    }
    // Kept terms per axis, padded: T_z at X, Y in [2, 10) for z in [-1, 8] (bits 1..10); T_x at
    // X in [1, 11), T_y at Y in [1, 11), for z in [0, 8) (bits 2..9).
    constexpr std::uint16_t kInner = 0x3FC;  // bits 2..9
    Padded Tx{}, Ty{}, Tz{};
    for (int X = 1; X < kPadded - 1; ++X) {
      for (int Y = 1; Y < kPadded - 1; ++Y) {
        const auto x = static_cast<std::size_t>(X), y = static_cast<std::size_t>(Y);
        const bool inner_x = X >= 2 && X < 10, inner_y = Y >= 2 && Y < 10;
        if (!inner_x && !inner_y) continue;
        const std::uint16_t c = C[x][y];
        if (inner_y) Tx[x][y] = static_cast<std::uint16_t>(c & U[x - 1][y] & U[x + 1][y] & kInner);
        if (inner_x) Ty[x][y] = static_cast<std::uint16_t>(c & U[x][y - 1] & U[x][y + 1] & kInner);
        if (inner_x && inner_y) {
          const std::uint16_t u = U[x][y];
          Tz[x][y] = static_cast<std::uint16_t>(c & (u << 1) & (u >> 1) & 0x7FE);
        }
      }
    }
    std::size_t terms = 0;
    for (int x = 0; x < kBlockDim; ++x) {
      for (int y = 0; y < kBlockDim; ++y) {
        const auto X = static_cast<std::size_t>(x + 2), Y = static_cast<std::size_t>(y + 2);
        const auto r = static_cast<std::size_t>(x * kBlockDim + y);
        fb.terms_on[0][r] = static_cast<std::uint8_t>(Tx[X][Y] >> 2);
        fb.terms_on[1][r] = static_cast<std::uint8_t>(Ty[X][Y] >> 2);
        fb.terms_on[2][r] = static_cast<std::uint8_t>((Tz[X][Y] & kInner) >> 2);
        terms +=
            static_cast<std::size_t>(Popcount8(fb.terms_on[0][r]) + Popcount8(fb.terms_on[1][r]) +
                                     Popcount8(fb.terms_on[2][r]));
      }
    }
    fb.terms = terms;
    // lambda of a voxel in padded coordinates, at most one step outside the block along one axis
    // (only asked where a kept term is centred, so in a frame block).
    auto lambda_at = [&](int x, int y, int z) {
      const FrameBlockData* d = &fb;
      int k = -1;
      if (x < 0) {
        k = 0;
        x += kBlockDim;
      } else if (x >= kBlockDim) {
        k = 1;
        x -= kBlockDim;
      } else if (y < 0) {
        k = 2;
        y += kBlockDim;
      } else if (y >= kBlockDim) {
        k = 3;
        y -= kBlockDim;
      } else if (z < 0) {
        k = 4;
        z += kBlockDim;
      } else if (z >= kBlockDim) {
        k = 5;
        z -= kBlockDim;
      }
      if (k >= 0)
        d = &ws.frame[static_cast<std::size_t>(sb.neighbour[static_cast<std::size_t>(k)])];
      return d->row[static_cast<std::size_t>(LocalIndex(x, y, z))].lambda;
    };
    // Colour masks of a z-row: bits z with z = m (mod 3).
    constexpr std::uint8_t kColourBits[3] = {0x49, 0x92, 0x24};
    for (int colour = 0; colour < 3; ++colour) {
      for (int x = 0; x < kBlockDim; ++x) {
        for (int y = 0; y < kBlockDim; ++y) {
          const auto X = static_cast<std::size_t>(x + 2), Y = static_cast<std::size_t>(y + 2);
          const auto r = static_cast<std::size_t>(x * kBlockDim + y);
          // Band: in S, not clamped, touched by a kept term (centred at v or at v -+ e_a).
          const std::uint16_t touched = static_cast<std::uint16_t>(
              Tx[X][Y] | Tx[X - 1][Y] | Tx[X + 1][Y] | Ty[X][Y] | Ty[X][Y - 1] | Ty[X][Y + 1] |
              Tz[X][Y] | (Tz[X][Y] << 1) | (Tz[X][Y] >> 1));
          std::uint32_t bits =
              static_cast<std::uint32_t>(sb.in_s[r] & sb.usable[r] & (touched >> 2) &
                                         kColourBits[(colour + 6 - (x + y) % 3) % 3]);
          while (bits) {
            const int z = __builtin_ctz(bits);
            bits &= bits - 1;
            const int i = LocalIndex(x, y, z);
            const std::uint16_t zb = static_cast<std::uint16_t>(1u << (z + 2));
            const VoxelRow& vr = fb.row[static_cast<std::size_t>(i)];
            const float lam = vr.lambda;
            BandVoxel v;
            const float own[3] = {(Tx[X][Y] & zb) ? lam : 0.0f, (Ty[X][Y] & zb) ? lam : 0.0f,
                                  (Tz[X][Y] & zb) ? lam : 0.0f};
            const float lo[3] = {(Tx[X - 1][Y] & zb) ? lambda_at(x - 1, y, z) : 0.0f,
                                 (Ty[X][Y - 1] & zb) ? lambda_at(x, y - 1, z) : 0.0f,
                                 (Tz[X][Y] & (zb >> 1)) ? lambda_at(x, y, z - 1) : 0.0f};
            const float hi[3] = {(Tx[X + 1][Y] & zb) ? lambda_at(x + 1, y, z) : 0.0f,
                                 (Ty[X][Y + 1] & zb) ? lambda_at(x, y + 1, z) : 0.0f,
                                 (Tz[X][Y] & (zb << 1)) ? lambda_at(x, y, z + 1) : 0.0f};
            double diag = vr.wsum;
            for (int a = 0; a < 3; ++a) diag += 4.0 * own[a] + lo[a] + hi[a];
            const double inv_diag = 1.0 / diag;
            v.padded = static_cast<std::uint16_t>(PaddedIndex(x, y, z));
            v.own_axes = static_cast<std::uint8_t>(
                (own[0] > 0.0f ? 1 : 0) | (own[1] > 0.0f ? 2 : 0) | (own[2] > 0.0f ? 4 : 0));
            v.r = static_cast<float>(vr.rhs * inv_diag);
            v.own = static_cast<float>(2.0 * lam * inv_diag);
            for (int a = 0; a < 3; ++a) {
              v.lo[a] = static_cast<float>(lo[a] * inv_diag);
              v.hi[a] = static_cast<float>(hi[a] * inv_diag);
            }
            fb.band.push_back(v);
          }
        }
      }
    }
  });
  for (std::size_t b = 0; b < frame_blocks; ++b) local_stats.terms += ws.frame[b].terms;
  local_stats.rows_ms = ms_since(t);

  t = Clock::now();
  if (local_stats.terms > 0 && !exact) {
    for (std::vector<std::size_t>& set : ws.parity) set.clear();
    for (std::size_t b = 0; b < frame_blocks; ++b) {
      local_stats.band_unknowns += ws.frame[b].band.size();
      const openvdb::Coord& o = blocks[b].origin;
      const int p =
          ((o.x() >> kBlockLog2Dim) + (o.y() >> kBlockLog2Dim) + (o.z() >> kBlockLog2Dim)) & 1;
      if (!ws.frame[b].band.empty()) ws.parity[static_cast<std::size_t>(p)].push_back(b);
    }
    // 5. rfusion_iterations sweeps: even blocks in parallel, then odd ones (never face-adjacent),
    // each on a padded copy of its values and two layers of its neighbours', read from the leaves:
    // D is the iterate (every voxel of S outside the band holds the weighted result since step 1,
    // band voxels are written back after each block's turn). A turn makes rfusion_block_sweeps
    // passes over the block's band on the padded copy.
    const float omega = static_cast<float>(options_.rfusion_relaxation);
    const int block_sweeps = options_.rfusion_block_sweeps;
    const auto x_of = [](const SolveBlock& n) { return n.x; };
    // Blocks of one parity are independent, so their order within a phase does not change the
    // result; every other phase runs backwards, starting with the blocks (and neighbours) the
    // previous phase touched last, which are still in cache.
    int phase = 0;
    for (int sweep = 0; sweep < options_.rfusion_iterations; ++sweep) {
      for (const std::vector<std::size_t>& set : ws.parity) {
        const bool backwards = (phase++ & 1) != 0;
        ParallelOver(set.size(), [&](std::size_t s) {
          const std::size_t b = set[backwards ? set.size() - 1 - s : s];
          SolveBlock& sb = blocks[b];
          std::array<float, kCells> pad;
          FillPadded(blocks, sb, x_of, 0.0f, pad.data());
          const std::vector<BandVoxel>& band = ws.frame[b].band;
          float* const xp = pad.data();
          for (int pass = 0; pass < block_sweeps; ++pass) {
            for (const BandVoxel& v : band) {
              const float* c = xp + v.padded;
              float gs = v.r;
              for (int a = 0; a < 3; ++a) {
                const int st = kStride[a];
                const float lo = c[-st], hi = c[st];
                const float own = static_cast<float>((v.own_axes >> a) & 1) * v.own;
                gs += own * (lo + hi) + v.lo[a] * (2.0f * lo - c[-2 * st]) +
                      v.hi[a] * (2.0f * hi - c[2 * st]);
              }
              // Successive over-relaxation; omega = 1 is plain Gauss-Seidel.
              xp[v.padded] += omega * (gs - xp[v.padded]);
            }
          }
          float* D = sb.refs.tsdf->buffer().data();
          for (const BandVoxel& v : band) D[kPaddedToLocal[v.padded]] = xp[v.padded];
        });
      }
    }
  } else if (local_stats.terms > 0) {
    SolveExact(ws, frame_blocks);   // writes D of S to the leaves
    local_stats.band_unknowns = 0;  // not separated in the exact solve
  }
  local_stats.solve_ms = ms_since(t);
  internal::StampMetadata(Name(), options_, grid);
  if (stats) *stats = local_stats;
}

}  // namespace dg::mapping
