// libFuzzer target: 7-Scenes frame-XXXXXX.pose.txt (4x4) and camera-intrinsics.txt (3x3).
#include "io/sevenscenes_reader.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = dg::fuzz::WriteInput("frame-000000.pose.txt", data, size);
  dg::fuzz::ExpectOnlyInputError(
      [&] { dg::ReadPoseMatrix4x4File(path, dg::kDatasetRotationTolerance); });
  dg::fuzz::ExpectOnlyInputError([&] { dg::ReadIntrinsicMatrix3x3File(path); });
  return 0;
}
