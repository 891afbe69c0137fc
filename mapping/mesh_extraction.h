#pragma once
// Mesh extraction from a TsdfGrid (ALGORITHMS.md §10; docs/mapping.md "Mesh extraction").
// OpenVDB's tools::VolumeToMesh at isovalue 0 without adaptivity (a dual method: one vertex per
// cell that the surface crosses, one quad per crossed voxel edge; no hand-written tables), then:
//  - min-weight masking: a cell (the cube between 8 voxel centres) is surface only when all its
//    8 corners are observed with W >= min_weight; vertices in other cells and the faces that use
//    them are dropped (marching cubes' "skip cubes with an unobserved corner", exactly);
//  - quads split into two triangles along the shorter diagonal;
//  - normals: the TSDF gradient at the vertex, normalised: central differences at the cell's 8
//    corners blended trilinearly (a 4^3 stencil) where those voxels are observed, else the
//    gradient of the cell's trilinear interpolant; they point towards free space (D > 0, towards
//    the cameras), and so do the face windings;
//  - colours: trilinear blend of the colour grid over the same 8 corners.
// The result is in metres, world frame.

#include "core/mesh.h"
#include "mapping/tsdf_grid.h"

namespace dg::mapping {

struct MeshOptions {
  /// W_min: voxels with W < min_weight are not surface (>= 0; 0 = every observed voxel).
  double min_weight = 0.0;
  bool compute_normals = true;  ///< per-vertex unit normals from the TSDF gradient
  bool compute_colors = true;   ///< per-vertex colours, when the grid has a colour grid

  /// Throws InputError naming the key ("min_weight").
  void Check() const;
};

/// Extracts the zero level set of `grid`. Calls options.Check(). Parallel (TBB).
Mesh ExtractMesh(const TsdfGrid& grid, const MeshOptions& options = {});

}  // namespace dg::mapping
