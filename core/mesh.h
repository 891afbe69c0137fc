#pragma once
// A triangle mesh or point cloud (no faces) with optional per-vertex colours and normals.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace dg {

using Color8 = Eigen::Matrix<std::uint8_t, 3, 1>;  ///< RGB, 0..255

struct Mesh {
  std::vector<Eigen::Vector3f> vertices;  ///< metres, world frame
  std::vector<Color8> colors;             ///< empty, or one per vertex (RGB)
  std::vector<Eigen::Vector3f> normals;   ///< empty, or one unit normal per vertex
  std::vector<Eigen::Vector3i> faces;     ///< triangles, indices into vertices; empty for clouds

  bool HasColors() const { return !colors.empty(); }
  bool HasNormals() const { return !normals.empty(); }
};

}  // namespace dg
