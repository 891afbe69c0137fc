#include "io/synth/bvh.h"

#include <algorithm>

namespace dg::synth {

namespace {
constexpr int kLeafSize = 2;
constexpr int kMaxDepth = 64;
}  // namespace

Bvh::Bvh(const std::vector<Primitive>& primitives) {
  order_.resize(primitives.size());
  for (std::size_t i = 0; i < primitives.size(); ++i) order_[i] = static_cast<std::int32_t>(i);
  nodes_.reserve(2 * primitives.size() + 1);
  if (!primitives.empty()) Build(primitives, 0, static_cast<int>(primitives.size()));
}

std::int32_t Bvh::Build(const std::vector<Primitive>& primitives, int begin, int end) {
  const std::int32_t index = static_cast<std::int32_t>(nodes_.size());
  nodes_.emplace_back();
  Aabb bounds;
  Aabb centroids;
  for (int i = begin; i < end; ++i) {
    bounds.Extend(primitives[order_[i]].bounds);
    centroids.Extend(primitives[order_[i]].bounds.Center());
  }
  nodes_[index].bounds = bounds;
  if (end - begin <= kLeafSize) {
    nodes_[index].first = begin;
    nodes_[index].count = end - begin;
    return index;
  }
  int axis = 0;
  const Eigen::Vector3d size = centroids.max - centroids.min;
  if (size.y() > size[axis]) axis = 1;
  if (size.z() > size[axis]) axis = 2;
  const int mid = (begin + end) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](std::int32_t a, std::int32_t b) {
                     return primitives[a].bounds.Center()[axis] <
                            primitives[b].bounds.Center()[axis];
                   });
  const std::int32_t left = Build(primitives, begin, mid);
  const std::int32_t right = Build(primitives, mid, end);
  nodes_[index].left = left;
  nodes_[index].right = right;
  return index;
}

Hit Bvh::Cast(const std::vector<Primitive>& primitives, const Ray& ray, double t_min,
              double t_max) const {
  Hit hit;
  hit.t = t_max;
  if (nodes_.empty()) return hit;
  std::int32_t stack[2 * kMaxDepth];
  int top = 0;
  if (nodes_[0].bounds.Entry(ray, t_max) < t_max) stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (node.left < 0) {
      for (int i = node.first; i < node.first + node.count; ++i) {
        if (Intersect(primitives[order_[i]], ray, t_min, &hit)) hit.primitive = order_[i];
      }
      continue;
    }
    const double tl = nodes_[node.left].bounds.Entry(ray, hit.t);
    const double tr = nodes_[node.right].bounds.Entry(ray, hit.t);
    // Push the farther child first so the nearer is visited first.
    if (tl <= tr) {
      if (tr < hit.t) stack[top++] = node.right;
      if (tl < hit.t) stack[top++] = node.left;
    } else {
      if (tl < hit.t) stack[top++] = node.left;
      if (tr < hit.t) stack[top++] = node.right;
    }
  }
  return hit;
}

}  // namespace dg::synth
