// libFuzzer target: the readers of a `dualgrid run` checkpoint (app/checkpoint.h: the pipeline
// state, the tracking-thread state, the BA state; Tracker::LoadState). The fuzzer's bytes get a
// valid trailing checksum appended, so the parsers behind the hash check are what is fuzzed; the
// first byte picks the reader.
#include <optional>

#include "app/checkpoint.h"
#include "core/binary_io.h"
#include "tests/fuzz/fuzz_util.h"
#include "tracking/tracker.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::uint64_t hash = dg::Fnv1a(bytes.data(), bytes.size());
  bytes.append(reinterpret_cast<const char*>(&hash), sizeof(hash));
  dg::fuzz::ExpectOnlyInputError([&] {
    switch (data[0] % 4) {
      case 0:
        dg::pipeline::PipelineCheckpoint::Decode(bytes, "pipeline.bin");
        break;
      case 1:
        dg::pipeline::TrackingThreadState::Decode(bytes, "tracking state");
        break;
      case 2:
        dg::pipeline::BaThreadState::Decode(bytes, "BA state");
        break;
      default: {
        static std::optional<dg::tracking::Tracker> tracker;
        if (!tracker) {
          dg::Camera camera;
          camera.fx = camera.fy = 500.0;
          camera.cx = 320.0;
          camera.cy = 240.0;
          camera.width = 640;
          camera.height = 480;
          tracker.emplace(dg::tracking::TrackerOptions{}, camera, std::nullopt);
        }
        tracker->LoadState(bytes, "tracker state");
      }
    }
  });
  return 0;
}
