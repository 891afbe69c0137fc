#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <type_traits>
#include <unordered_set>

#include "core/ids.h"
#include "core/time.h"

namespace dg {
namespace {

static_assert(!std::is_convertible_v<FrameId, KeyframeId>, "ids of different kinds must not mix");
static_assert(!std::is_convertible_v<KeyframeId, FrameId>, "ids of different kinds must not mix");
static_assert(!std::is_convertible_v<std::int64_t, FrameId>, "the constructor must be explicit");
static_assert(std::is_trivially_copyable_v<LandmarkId>);

TEST(IdTest, DefaultIsInvalid) {
  constexpr FrameId kDefault;
  static_assert(kDefault.value() == -1);
  EXPECT_EQ(FrameId().value(), -1);
  EXPECT_FALSE(FrameId().valid());
  EXPECT_TRUE(FrameId(0).valid());
  EXPECT_FALSE(FrameId(-7).valid());
}

TEST(IdTest, ComparisonsHashAndPrinting) {
  EXPECT_EQ(FrameId(3), FrameId(3));
  EXPECT_NE(FrameId(3), FrameId(4));
  EXPECT_TRUE(FrameId(3) < FrameId(4));
  EXPECT_FALSE(FrameId(4) < FrameId(3));
  std::unordered_set<KeyframeId> set{KeyframeId(1), KeyframeId(2), KeyframeId(1)};
  EXPECT_EQ(set.size(), 2u);
  EXPECT_EQ(set.count(KeyframeId(2)), 1u);
  EXPECT_EQ(set.count(KeyframeId(3)), 0u);
  std::ostringstream os;
  os << LandmarkId(42) << " " << FrameId();
  EXPECT_EQ(os.str(), "42 -1");
}

TEST(TimeTest, SecondsToNsRoundsToNearest) {
  EXPECT_EQ(SecondsToNs(0.0), 0);
  EXPECT_EQ(SecondsToNs(1.5), 1'500'000'000);
  EXPECT_EQ(SecondsToNs(-1.5), -1'500'000'000);
  EXPECT_EQ(SecondsToNs(1.4e-9), 1);  // truncation would give 1 too ...
  EXPECT_EQ(SecondsToNs(1.6e-9), 2);  // ... but not 2
  EXPECT_EQ(SecondsToNs(-1.6e-9), -2);
  EXPECT_EQ(SecondsToNs(0.1), 100'000'000);  // 0.1 is 0.1000000000000000055 as a double
  EXPECT_EQ(SecondsToNs(0.999999999), 999'999'999);
  EXPECT_EQ(SecondsToNs(123.456789012), 123'456'789'012);
}

TEST(TimeTest, SecondsToNsForUnixTimestamps) {
  // A TUM timestamp. The double nearest to 1305031102.175304 is 1305031102.175303936004...
  // (doubles near 1.3e9 are 238 ns apart), so the ns value is that of the double, 64 ns below
  // the decimal; the decimal cannot be recovered exactly through a double.
  const TimeNs t = SecondsToNs(1305031102.175304);
  EXPECT_EQ(t, 1'305'031'102'175'303'936);
  EXPECT_LE(std::llabs(t - 1'305'031'102'175'304'000), 128);
  // Printing with the 6 decimals of the file gives the original text back.
  char text[64];
  std::snprintf(text, sizeof(text), "%.6f", NsToSeconds(t));
  EXPECT_STREQ(text, "1305031102.175304");
  // Two equal timestamps in different files map to the same ns value.
  EXPECT_EQ(SecondsToNs(1305031102.175304), SecondsToNs(1305031102.1753040));
}

TEST(TimeTest, NsToSeconds) {
  EXPECT_DOUBLE_EQ(NsToSeconds(1'500'000'000), 1.5);
  EXPECT_DOUBLE_EQ(NsToSeconds(-250'000'000), -0.25);
  EXPECT_EQ(kNsPerSecond, 1'000'000'000);
  EXPECT_EQ(SecondsToNs(NsToSeconds(86'400 * kNsPerSecond + 123)), 86'400 * kNsPerSecond + 123);
}

}  // namespace
}  // namespace dg
