// Tracker::SaveState / LoadState (the checkpoint of `dualgrid run --resume`): a tracker that
// loads another's state mid-sequence tracks the rest exactly as the original does.

#include <gtest/gtest.h>

#include <string>

#include "core/error.h"
#include "io/dataset_reader.h"
#include "io/synth/generator.h"
#include "tests/support/synthetic_street.h"
#include "tests/support/test_support.h"
#include "tracking/tracker.h"

namespace dg::tracking {
namespace {

TEST(TrackerState, ALoadedTrackerContinuesBitForBit) {
  test::TempDir dir;
  test::WriteSyntheticStreet(dir.path(), 24, /*write_mesh=*/false);
  const auto reader = OpenDataset(dir.path());
  const TrackerOptions options;
  Tracker original(options, reader->Info().camera, reader->Info().stereo);
  std::string state;
  constexpr std::size_t kSplit = 7;
  for (std::size_t i = 0; i < kSplit; ++i) original.Track(reader->Read(i));
  state = original.SaveState();
  Tracker resumed(options, reader->Info().camera, reader->Info().stereo);
  resumed.LoadState(state, "state");
  EXPECT_EQ(resumed.keyframes(), original.keyframes());
  EXPECT_EQ(resumed.landmarks_created(), original.landmarks_created());
  EXPECT_EQ(resumed.SaveState(), state);
  int keyframes = 0;
  for (std::size_t i = kSplit; i < 20; ++i) {
    const Frame f = reader->Read(i);
    const TrackingResult a = original.Track(f);
    const TrackingResult b = resumed.Track(f);
    EXPECT_EQ(a.status, b.status) << i;
    EXPECT_EQ(a.T_w_c.matrix(), b.T_w_c.matrix()) << i;  // bit-exact
    EXPECT_EQ(a.is_keyframe, b.is_keyframe) << i;
    EXPECT_EQ(a.keyframe, b.keyframe) << i;
    ASSERT_EQ(a.new_landmarks.size(), b.new_landmarks.size()) << i;
    for (std::size_t j = 0; j < a.new_landmarks.size(); ++j) {
      EXPECT_EQ(a.new_landmarks[j].id, b.new_landmarks[j].id);
    }
    EXPECT_EQ(a.observations.size(), b.observations.size()) << i;
    keyframes += a.is_keyframe;
  }
  EXPECT_GE(keyframes, 2);  // the continuation made keyframes and landmarks of its own

  // Bytes that are not a state: one clear InputError naming the source.
  std::string corrupt = state;
  corrupt[corrupt.size() / 2] ^= 0x20;
  try {
    resumed.LoadState(corrupt, "ckpt/tracker.bin");
    ADD_FAILURE() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.context().file, "ckpt/tracker.bin");
  }
  EXPECT_THROW(resumed.LoadState(state.substr(0, 10), "x"), InputError);
}

}  // namespace
}  // namespace dg::tracking
