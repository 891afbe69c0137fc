#pragma once
// PLY meshes and point clouds (Greg Turk's format, http://paulbourke.net/dataformats/ply/).
//
// Writing: `element vertex` with float x y z, optional uchar red green blue and float nx ny nz,
// then `element face` with `property list uchar int vertex_indices` when the mesh has faces.
//
// Reading accepts binary little- and big-endian and ASCII files with:
//  - vertex x y z of any numeric type (float and double in practice); non-finite values rejected;
//  - optional red green blue (or diffuse_red ...): uchar, or float/double in [0, 1];
//  - optional nx ny nz of any numeric type;
//  - faces as a list property `vertex_indices` or `vertex_index` with integer count and index
//    types; polygons are triangulated as fans (v0, vi, vi+1); faces with fewer than 3 vertices
//    and indices outside [0, vertex count) are rejected;
//  - any other element (edge, material, ...) and any other property (alpha, quality, ...) is
//    skipped.
// Every problem throws InputError naming the file (and the line for headers and ASCII bodies).
// Binary files are memory-mapped and parsed without per-byte stream calls.

#include <string>

#include "core/mesh.h"

namespace dg {

enum class PlyFormat {
  kBinary,  ///< binary_little_endian 1.0: compact and fast (the default)
  kAscii,   ///< ascii 1.0: human readable; floats in the shortest form that reads back exactly
};

/// Writes `mesh` to `path` atomically (WriteFileAtomically). Throws std::invalid_argument when the
/// mesh is inconsistent (colour / normal count differs from the vertex count, a face index out of
/// range) and InputError when the file cannot be written.
void WritePly(const std::string& path, const Mesh& mesh, PlyFormat format = PlyFormat::kBinary);

/// Reads a PLY mesh or point cloud. Throws InputError(path[, line]) for a missing file, a bad
/// header, unsupported types, a truncated body, non-finite coordinates or bad faces.
Mesh ReadPly(const std::string& path);

}  // namespace dg
