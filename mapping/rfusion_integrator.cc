#include "mapping/rfusion_integrator.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "mapping/depth_noise.h"
#include "mapping/projective_integration.h"

namespace dg::mapping {

namespace {

constexpr int kVoxels = kBlockDim * kBlockDim * kBlockDim;  // 512
// Voxel flags: bits 0-1 state, bit 2 clamped, bits 3-5 the kept difference term centred here
// on axis x, y, z.
constexpr std::uint8_t kUnobserved = 0;
constexpr std::uint8_t kConstant = 1;  ///< observed, not updated by the frame (grid value)
constexpr std::uint8_t kUnknown = 2;   ///< in S
constexpr std::uint8_t kStateMask = 3;
constexpr std::uint8_t kClamped = 4;
constexpr std::uint8_t kTermBit0 = 8;

inline int LocalIndex(int x, int y, int z) {
  return (x << (2 * kBlockLog2Dim)) | (y << kBlockLog2Dim) | z;
}

// A band voxel (in a kept difference term) and its Gauss-Seidel row, see step 6.
struct BandVoxel {
  std::uint16_t padded;  ///< index in the block's padded 12^3 copy
  std::uint16_t local;   ///< index in the block
  float rhs;             ///< W xbar + w y
  float inv_diag;        ///< 1 / A_vv
  float lambda_own[3];   ///< 2 lambda_v of the term centred at v, per axis (or 0)
  float lambda_lo[3];    ///< lambda of the term centred at v - e_a (or 0)
  float lambda_hi[3];    ///< lambda of the term centred at v + e_a (or 0)
};

// One block of the solve: a block the frame updates (index < frame_blocks, with rhs, lambda and
// wsum) or an observed grid block beside one (constants).
struct SolveBlock {
  openvdb::Coord origin;
  std::array<int, 6> neighbour;  ///< -x, +x, -y, +y, -z, +z (or -1)
  internal::BlockRefs refs;      ///< the frame's leaves (frame blocks)
  // rhs and lambda live in the block's leaf buffers (tsdf and weight) between the measurement
  // pass and the write-back, which saves 4 KB of scratch memory per block and frame.
  float* rhs = nullptr;     ///< W xbar + w y (the tsdf leaf buffer; frame blocks)
  float* lambda = nullptr;  ///< lambda_v = lambda0 w_ref / (w_ref + W_v) (the weight leaf buffer)
  std::array<float, kVoxels> x;  ///< iterate (unknowns) or constant grid value
  std::array<std::uint8_t, kVoxels> flags;
};

// Per frame block: the weighted update's denominator and the band rows.
struct FrameBlockData {
  std::array<float, kVoxels> wsum;  ///< W + w
  std::vector<BandVoxel> band;      ///< the block's band voxels in index order
  std::size_t unknowns = 0;         ///< voxels of S in the block
  std::size_t terms = 0;            ///< kept difference terms centred in the block
};

// Scratch memory of one frame's solve, kept per calling thread so that a live map does not
// allocate (and page-fault in) a few megabytes per frame. Integrate never runs twice at once on
// one thread, so one workspace per thread serves any number of integrators and grids.
struct Workspace {
  std::vector<SolveBlock> blocks;  ///< [0, block_count): frame blocks, then constant neighbours
  std::size_t block_count = 0;
  std::vector<FrameBlockData> frame;  ///< [0, frame_blocks)
  std::vector<TsdfLeaf::NodeMaskType> old_masks;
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

// Copies the block's values and two layers of each face neighbour (values of 0 where there is
// none; never read, the terms need observed voxels) into the padded 12^3 array. Edges and
// corners of the padding are not used by the axis-aligned stencils and stay unset.
void FillPadded(const std::vector<SolveBlock>& blocks, const SolveBlock& sb,
                std::array<float, kPadded * kPadded * kPadded>* pad) {
  float* p = pad->data();
  for (int x = 0; x < kBlockDim; ++x) {
    for (int y = 0; y < kBlockDim; ++y) {
      std::copy_n(sb.x.data() + LocalIndex(x, y, 0), kBlockDim, p + PaddedIndex(x, y, 0));
    }
  }
  for (int side = 0; side < 2; ++side) {
    for (int k = 1; k <= kHalo; ++k) {
      const int pc = side == 0 ? -k : kBlockDim - 1 + k;  // padded coordinate along the axis
      const int lc = side == 0 ? kBlockDim - k : k - 1;   // the neighbour's local coordinate
      const int nx = sb.neighbour[static_cast<std::size_t>(side)];
      const int ny = sb.neighbour[static_cast<std::size_t>(2 + side)];
      const int nz = sb.neighbour[static_cast<std::size_t>(4 + side)];
      const float* sx = nx < 0 ? nullptr : blocks[static_cast<std::size_t>(nx)].x.data();
      const float* sy = ny < 0 ? nullptr : blocks[static_cast<std::size_t>(ny)].x.data();
      const float* sz = nz < 0 ? nullptr : blocks[static_cast<std::size_t>(nz)].x.data();
      for (int s = 0; s < kBlockDim; ++s) {
        float* px = p + PaddedIndex(pc, s, 0);
        float* py = p + PaddedIndex(s, pc, 0);
        if (sx) {
          std::copy_n(sx + LocalIndex(lc, s, 0), kBlockDim, px);
        } else {
          std::fill_n(px, kBlockDim, 0.0f);
        }
        if (sy) {
          std::copy_n(sy + LocalIndex(s, lc, 0), kBlockDim, py);
        } else {
          std::fill_n(py, kBlockDim, 0.0f);
        }
        for (int t = 0; t < kBlockDim; ++t) {
          p[PaddedIndex(s, t, pc)] = sz ? sz[LocalIndex(s, t, lc)] : 0.0f;
        }
      }
    }
  }
}

// As FillPadded for any per-voxel quantity get(block, local index), one layer of padding,
// `none` where there is no neighbour block.
template <typename T, typename Get>
void FillPaddedOneLayer(const std::vector<SolveBlock>& blocks, const SolveBlock& sb, const Get& get,
                        T none, T* p) {
  for (int x = 0; x < kBlockDim; ++x) {
    for (int y = 0; y < kBlockDim; ++y) {
      for (int z = 0; z < kBlockDim; ++z) p[PaddedIndex(x, y, z)] = get(sb, LocalIndex(x, y, z));
    }
  }
  for (int side = 0; side < 2; ++side) {
    const int pc = side == 0 ? -1 : kBlockDim;
    const int lc = side == 0 ? kBlockDim - 1 : 0;
    const int n[3] = {sb.neighbour[static_cast<std::size_t>(side)],
                      sb.neighbour[static_cast<std::size_t>(2 + side)],
                      sb.neighbour[static_cast<std::size_t>(4 + side)]};
    for (int s = 0; s < kBlockDim; ++s) {
      for (int t = 0; t < kBlockDim; ++t) {
        p[PaddedIndex(pc, s, t)] =
            n[0] < 0 ? none : get(blocks[static_cast<std::size_t>(n[0])], LocalIndex(lc, s, t));
        p[PaddedIndex(s, pc, t)] =
            n[1] < 0 ? none : get(blocks[static_cast<std::size_t>(n[1])], LocalIndex(s, lc, t));
        p[PaddedIndex(s, t, pc)] =
            n[2] < 0 ? none : get(blocks[static_cast<std::size_t>(n[2])], LocalIndex(s, t, lc));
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

// 6'. Exact reference: assemble A = diag(W + w) + D^T Lambda D term by term over all of S and
// solve by sparse LDLT (double precision); the result replaces x of the frame's unknowns.
void SolveExact(Workspace& ws, std::size_t frame_blocks) {
  std::vector<SolveBlock>& blocks = ws.blocks;
  std::vector<std::vector<int>> ids(frame_blocks);
  int n = 0;
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    ids[b].assign(kVoxels, -1);
    for (int i = 0; i < kVoxels; ++i) {
      if ((blocks[b].flags[static_cast<std::size_t>(i)] & kStateMask) == kUnknown) {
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
    return c.block >= 0 &&
           (blocks[static_cast<std::size_t>(c.block)].flags[static_cast<std::size_t>(c.index)] &
            (kTermBit0 << axis));
  };
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs(n);
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    for (int i = 0; i < kVoxels; ++i) {
      const int id = ids[b][static_cast<std::size_t>(i)];
      if (id < 0) continue;
      triplets.emplace_back(id, id, ws.frame[b].wsum[static_cast<std::size_t>(i)]);
      rhs[id] = blocks[b].rhs[static_cast<std::size_t>(i)];
    }
  }
  for (std::size_t b = 0; b < frame_blocks; ++b) {
    for (int i = 0; i < kVoxels; ++i) {
      const Loc centre{static_cast<int>(b), i};
      const std::array<int, 3> l = LocalCoords(i);
      for (int a = 0; a < 3; ++a) {
        if (!term(centre, a)) continue;
        const double lam = blocks[b].lambda[static_cast<std::size_t>(i)];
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
      if (id >= 0) blocks[b].x[static_cast<std::size_t>(i)] = static_cast<float>(x[id]);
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
  const internal::PreparedFrame frame =
      internal::PrepareFrame(options_, depth_m, camera, T_w_c, color, *grid, pose_uncertainty);
  const std::vector<internal::BlockRefs> refs = internal::AllocateBlocks(frame, grid);
  const std::size_t frame_blocks = refs.size();

  // A thread_local is not captured by the lambdas below (TBB workers would see their own):
  // they capture this reference to the calling thread's workspace.
  thread_local Workspace thread_workspace;
  Workspace& ws = thread_workspace;
  ws.block_count = 0;
  for (std::size_t b = 0; b < frame_blocks; ++b) ws.Add();
  if (ws.frame.size() < frame_blocks) ws.frame.resize(frame_blocks);
  ws.old_masks.resize(frame_blocks);
  std::vector<SolveBlock>& blocks = ws.blocks;

  // 1. Snapshot the prior (D, W) of the frame's blocks into x / wsum and their old observed masks.
  ParallelOver(frame_blocks, [&](std::size_t b) {
    SolveBlock& sb = blocks[b];
    sb.refs = refs[b];
    sb.origin = refs[b].tsdf->origin();
    sb.neighbour.fill(-1);
    std::copy_n(refs[b].tsdf->buffer().data(), kVoxels, sb.x.data());
    std::copy_n(refs[b].weight->buffer().data(), kVoxels, ws.frame[b].wsum.data());
    ws.old_masks[b] = refs[b].tsdf->getValueMask();
  });

  // 2. The measurements (ALGORITHMS.md §2) through the shared scheme: store D = y and W = -w
  // (w > 0, W >= 0, so W < 0 marks the voxels of S). Colour follows the weighted gain.
  internal::UpdateBlocks(frame, refs, [](float y, float w, float* D, float* W) {
    const float gain = w / (*W + w);
    *D = y;
    *W = -w;
    return gain;
  });

  // 3. Classify every voxel of the frame's blocks; warm start from the weighted result (§3,
  // computed exactly as WeightedIntegrator does, so lambda0 = 0 reproduces it).
  RFusionStats local_stats;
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
  ParallelOver(frame_blocks, [&](std::size_t b) {
    SolveBlock& sb = blocks[b];
    FrameBlockData& fb = ws.frame[b];
    float* const D = sb.refs.tsdf->buffer().data();
    float* const W = sb.refs.weight->buffer().data();
    sb.rhs = D;  // D[i] = y and W[i] = -w are read before rhs and lambda overwrite them
    sb.lambda = W;
    std::size_t unknowns = 0;
    for (int i = 0; i < kVoxels; ++i) {
      const auto v = static_cast<std::size_t>(i);
      if (W[i] < 0.0f) {
        const float y = D[i], w = -W[i];
        const float xbar = sb.x[v];
        const float prior = fb.wsum[v];
        const float sum = prior + w;
        const float rhs = prior * xbar + w * y;
        sb.x[v] = rhs * (1.0f / sum);
        sb.rhs[v] = rhs;
        fb.wsum[v] = sum;
        sb.lambda[v] = lambda0 * w_ref / (w_ref + prior);  // §5
        const bool clamped =
            std::abs(y) >= clamp_limit || (prior > 0.0f && std::abs(xbar) >= clamp_limit);
        sb.flags[v] = kUnknown | (clamped ? kClamped : 0);
        ++unknowns;
      } else if (ws.old_masks[b].isOn(static_cast<openvdb::Index>(i))) {
        const bool clamped = std::abs(sb.x[v]) >= clamp_limit;
        sb.flags[v] = kConstant | (clamped ? kClamped : 0);
      } else {
        sb.flags[v] = kUnobserved;
      }
    }
    fb.unknowns = unknowns;
    fb.terms = 0;
    fb.band.clear();
  });

  // 4. Face neighbours: frame blocks, or grid blocks the frame does not touch (constants).
  if (lambda0 > 0.0f) {
    ws.index.clear();
    ws.index.reserve(frame_blocks * 2);
    for (std::size_t b = 0; b < frame_blocks; ++b) {
      ws.index[OriginKey(blocks[b].origin)] = static_cast<int>(b);
    }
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
          sb.rhs = nullptr;
          sb.lambda = nullptr;
          std::copy_n(leaf->buffer().data(), kVoxels, sb.x.data());
          const TsdfLeaf::NodeMaskType& mask = leaf->getValueMask();
          for (int i = 0; i < kVoxels; ++i) {
            const auto v = static_cast<std::size_t>(i);
            if (!mask.isOn(static_cast<openvdb::Index>(i))) {
              sb.flags[v] = kUnobserved;
            } else {
              sb.flags[v] = kConstant | (std::abs(sb.x[v]) >= clamp_limit ? kClamped : 0);
            }
          }
          it = ws.index.emplace(key, static_cast<int>(ws.block_count - 1)).first;
        }
        blocks[b].neighbour[static_cast<std::size_t>(n)] = it->second;
      }
    }
  }

  // 5. Kept difference terms (band restriction, ALGORITHMS.md §5 "Measured facts"): centre in S
  // with lambda > 0, all three stencil voxels observed and none clamped. The stencil's outer
  // voxels are read from a padded copy of the block's flags (one layer of each face neighbour).
  constexpr int kCells = kPadded * kPadded * kPadded;
  constexpr int kStride[3] = {kPadded * kPadded, kPadded, 1};
  auto flags_of = [](const SolveBlock& n, int i) { return n.flags[static_cast<std::size_t>(i)]; };
  if (lambda0 > 0.0f) {
    ParallelOver(frame_blocks, [&](std::size_t b) {
      SolveBlock& sb = blocks[b];
      std::array<std::uint8_t, kCells> pad;
      FillPaddedOneLayer(blocks, sb, flags_of, kUnobserved, pad.data());
      std::size_t terms = 0;
      for (int i = 0; i < kVoxels; ++i) {
        std::uint8_t& f = sb.flags[static_cast<std::size_t>(i)];
        if ((f & (kStateMask | kClamped)) != kUnknown ||
            !(sb.lambda[static_cast<std::size_t>(i)] > 0.0f)) {
          continue;
        }
        const std::array<int, 3> l = LocalCoords(i);
        const int q = PaddedIndex(l[0], l[1], l[2]);
        for (int a = 0; a < 3; ++a) {
          const std::uint8_t lo = pad[static_cast<std::size_t>(q - kStride[a])];
          const std::uint8_t hi = pad[static_cast<std::size_t>(q + kStride[a])];
          const bool keep = (lo & kStateMask) != kUnobserved && (hi & kStateMask) != kUnobserved &&
                            !(lo & kClamped) && !(hi & kClamped);
          if (keep) {
            f = static_cast<std::uint8_t>(f | (kTermBit0 << a));
            ++terms;
          }
        }
      }
      ws.frame[b].terms = terms;
    });
  }

  for (std::size_t b = 0; b < frame_blocks; ++b) {
    local_stats.unknowns += ws.frame[b].unknowns;
    local_stats.terms += ws.frame[b].terms;
  }

  if (local_stats.terms > 0 && !exact) {
    // 6. The band voxels (those in a kept difference term) with their row of
    // A = diag(W + w) + D^T Lambda D: terms containing v are centred at v (coefficients 1, -2, 1)
    // or at v -+ e_a (v is their outer voxel). Per axis lambda_own, lambda_lo, lambda_hi (0 when
    // the term is dropped) give A_vv = W + w + sum_a 4 lambda_own + lambda_lo + lambda_hi and the
    // Gauss-Seidel update below.
    ParallelOver(frame_blocks, [&](std::size_t b) {
      SolveBlock& sb = blocks[b];
      FrameBlockData& fb = ws.frame[b];
      std::array<std::uint8_t, kCells> flags;
      std::array<float, kCells> lambda;
      FillPaddedOneLayer(blocks, sb, flags_of, kUnobserved, flags.data());
      FillPaddedOneLayer(
          blocks, sb,
          [](const SolveBlock& n, int i) {
            return n.lambda ? n.lambda[static_cast<std::size_t>(i)] : 0.0f;
          },
          0.0f, lambda.data());
      for (int i = 0; i < kVoxels; ++i) {
        // Clamped voxels are in no kept term (band restriction).
        if ((sb.flags[static_cast<std::size_t>(i)] & (kStateMask | kClamped)) != kUnknown) continue;
        const std::array<int, 3> l = LocalCoords(i);
        const int q = PaddedIndex(l[0], l[1], l[2]);
        BandVoxel v;
        double diag = fb.wsum[static_cast<std::size_t>(i)];
        bool any = false;
        for (int a = 0; a < 3; ++a) {
          const std::uint8_t bit = static_cast<std::uint8_t>(kTermBit0 << a);
          const int st = kStride[a];
          auto at = [&](int cell) {
            return (flags[static_cast<std::size_t>(cell)] & bit)
                       ? lambda[static_cast<std::size_t>(cell)]
                       : 0.0f;
          };
          const float own = at(q), lo = at(q - st), hi = at(q + st);
          v.lambda_own[a] = 2.0f * own;
          v.lambda_lo[a] = lo;
          v.lambda_hi[a] = hi;
          diag += 4.0 * own + lo + hi;
          any = any || own > 0.0f || lo > 0.0f || hi > 0.0f;
        }
        if (!any) continue;
        v.padded = static_cast<std::uint16_t>(q);
        v.local = static_cast<std::uint16_t>(i);
        v.rhs = sb.rhs[static_cast<std::size_t>(i)];
        v.inv_diag = static_cast<float>(1.0 / diag);
        fb.band.push_back(v);
      }
    });
    for (std::vector<std::size_t>& set : ws.parity) set.clear();
    for (std::size_t b = 0; b < frame_blocks; ++b) {
      local_stats.band_unknowns += ws.frame[b].band.size();
      const openvdb::Coord& o = blocks[b].origin;
      const int p =
          ((o.x() >> kBlockLog2Dim) + (o.y() >> kBlockLog2Dim) + (o.z() >> kBlockLog2Dim)) & 1;
      if (!ws.frame[b].band.empty()) ws.parity[static_cast<std::size_t>(p)].push_back(b);
    }
    const float omega = static_cast<float>(options_.rfusion_relaxation);
    for (int sweep = 0; sweep < options_.rfusion_iterations; ++sweep) {
      for (const std::vector<std::size_t>& set : ws.parity) {
        ParallelOver(set.size(), [&](std::size_t s) {
          const std::size_t b = set[s];
          SolveBlock& sb = blocks[b];
          std::array<float, kCells> pad;
          FillPadded(blocks, sb, &pad);
          for (const BandVoxel& v : ws.frame[b].band) {
            const float* c = pad.data() + v.padded;
            float acc = v.rhs;
            for (int a = 0; a < 3; ++a) {
              const int st = kStride[a];
              const float lo = c[-st], hi = c[st];
              acc += v.lambda_own[a] * (lo + hi) + v.lambda_lo[a] * (2.0f * lo - c[-2 * st]) +
                     v.lambda_hi[a] * (2.0f * hi - c[2 * st]);
            }
            // Successive over-relaxation; omega = 1 is plain Gauss-Seidel.
            pad[v.padded] += omega * (acc * v.inv_diag - pad[v.padded]);
          }
          for (const BandVoxel& v : ws.frame[b].band) sb.x[v.local] = pad[v.padded];
        });
      }
    }
  } else if (local_stats.terms > 0) {
    SolveExact(ws, frame_blocks);
    local_stats.band_unknowns = 0;  // not separated in the exact solve
  }

  // 8. Write back: D = x, W <- min(W + w, W_max) for the voxels of S.
  const float max_weight = static_cast<float>(options_.max_weight);
  ParallelOver(frame_blocks, [&](std::size_t b) {
    const SolveBlock& sb = blocks[b];
    float* D = sb.refs.tsdf->buffer().data();
    float* W = sb.refs.weight->buffer().data();
    for (int i = 0; i < kVoxels; ++i) {
      if ((sb.flags[static_cast<std::size_t>(i)] & kStateMask) != kUnknown) continue;
      D[i] = sb.x[static_cast<std::size_t>(i)];
      W[i] = std::min(ws.frame[b].wsum[static_cast<std::size_t>(i)], max_weight);
    }
  });
  internal::StampMetadata(Name(), options_, grid);
  if (stats) *stats = local_stats;
}

}  // namespace dg::mapping
