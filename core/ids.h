#pragma once
// Strongly typed ids: a FrameId cannot be passed where a KeyframeId is expected.

#include <cstdint>
#include <functional>
#include <ostream>

namespace dg {

template <typename Tag>
class Id {
 public:
  constexpr Id() = default;
  constexpr explicit Id(std::int64_t value) : value_(value) {}
  constexpr std::int64_t value() const { return value_; }
  constexpr bool valid() const { return value_ >= 0; }
  constexpr bool operator==(Id other) const { return value_ == other.value_; }
  constexpr bool operator!=(Id other) const { return value_ != other.value_; }
  constexpr bool operator<(Id other) const { return value_ < other.value_; }

 private:
  std::int64_t value_ = -1;  // -1: invalid / unset
};

template <typename Tag>
std::ostream& operator<<(std::ostream& os, Id<Tag> id) {
  return os << id.value();
}

using FrameId = Id<struct FrameIdTag>;
using KeyframeId = Id<struct KeyframeIdTag>;
using LandmarkId = Id<struct LandmarkIdTag>;

}  // namespace dg

template <typename Tag>
struct std::hash<dg::Id<Tag>> {
  std::size_t operator()(dg::Id<Tag> id) const { return std::hash<std::int64_t>()(id.value()); }
};
