#pragma once
// Bounding volume hierarchy over primitives: median split on the longest axis of the centroid
// bounds, near-child-first traversal with early exit. Build O(n log^2 n), query O(log n) typical.

#include <cstdint>
#include <vector>

#include "io/synth/geometry.h"

namespace dg::synth {

class Bvh {
 public:
  Bvh() = default;
  explicit Bvh(const std::vector<Primitive>& primitives);

  /// Nearest hit of `ray` with t in (t_min, t_max); hit.primitive = -1 on a miss.
  Hit Cast(const std::vector<Primitive>& primitives, const Ray& ray, double t_min,
           double t_max) const;

  std::size_t NodeCount() const { return nodes_.size(); }

  /// Calls `visit(index)` for every primitive whose bounds contain `p`.
  template <typename Visit>
  void ForEachContaining(const Eigen::Vector3d& p, Visit&& visit) const {
    if (nodes_.empty()) return;
    std::int32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& node = nodes_[stack[--top]];
      if ((p - node.bounds.min).minCoeff() < 0.0 || (node.bounds.max - p).minCoeff() < 0.0) {
        continue;
      }
      if (node.left < 0) {
        for (int i = node.first; i < node.first + node.count; ++i) visit(order_[i]);
        continue;
      }
      stack[top++] = node.left;
      stack[top++] = node.right;
    }
  }

 private:
  struct Node {
    Aabb bounds;
    std::int32_t left = -1;  ///< child index, or -1 for a leaf
    std::int32_t right = -1;
    std::int32_t first = 0;  ///< leaf: first index into order_
    std::int32_t count = 0;  ///< leaf: number of primitives
  };
  std::int32_t Build(const std::vector<Primitive>& primitives, int begin, int end);

  std::vector<Node> nodes_;
  std::vector<std::int32_t> order_;  ///< primitive indices, leaves reference ranges
};

}  // namespace dg::synth
