// The checkpoint fuzz seeds (tests/fuzz/corpus/checkpoint) are valid checkpoints of the current
// format: a format change that forgets them would leave the fuzzer stopping at the version check
// (scripts/upgrade_checkpoint_seeds.py rewrites them).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "app/checkpoint.h"
#include "core/binary_io.h"
#include "io/atomic_file.h"
#include "tests/support/test_support.h"

namespace dg::pipeline {
namespace {

std::string Seed(const std::string& name) {
  const std::string path = test::SourcePath("tests/fuzz/corpus/checkpoint/" + name);
  std::string bytes = ReadFileBytes(path).substr(1);  // the first byte picks the reader
  const std::uint64_t hash = Fnv1a(bytes.data(), bytes.size());
  bytes.append(reinterpret_cast<const char*>(&hash), sizeof(hash));
  return bytes;
}

TEST(CheckpointSeeds, DecodeWithTheCurrentFormat) {
  const PipelineCheckpoint pipeline = PipelineCheckpoint::Decode(Seed("pipeline_room"), "room");
  EXPECT_GT(pipeline.next_index, 0u);
  EXPECT_LE(pipeline.records.size(), pipeline.next_index);
  EXPECT_EQ(pipeline.counters.frames_read, pipeline.next_index);
  const BaThreadState ba = BaThreadState::Decode(Seed("ba_min"), "ba_min");
  EXPECT_FALSE(ba.landmarks.empty());
  EXPECT_NO_THROW(TrackingThreadState::Decode(Seed("tracking_min"), "tracking_min"));
}

}  // namespace
}  // namespace dg::pipeline
