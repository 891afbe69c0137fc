// libFuzzer target: trajectory files (KITTI, KITTI stamped, TUM, EuRoC; detected and forced),
// KITTI times.txt and TUM rgb.txt / depth.txt lists.
#include "io/trajectory_io.h"
#include "io/tum_reader.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using dg::fuzz::ExpectOnlyInputError;
  const std::string path = dg::fuzz::WriteInput("poses.txt", data, size);
  ExpectOnlyInputError([&] { dg::DetectTrajectoryFormat(path); });
  for (dg::TrajectoryFormat format : {dg::TrajectoryFormat::kAuto, dg::TrajectoryFormat::kKitti,
                                      dg::TrajectoryFormat::kKittiStamped,
                                      dg::TrajectoryFormat::kTum, dg::TrajectoryFormat::kEuroc}) {
    dg::TrajectoryReadOptions options;
    options.format = format;
    options.drop_duplicate_timestamps = format == dg::TrajectoryFormat::kTum;
    dg::TrajectoryFileInfo info;
    ExpectOnlyInputError([&] { dg::ReadTrajectory(path, options, &info); });
  }
  ExpectOnlyInputError([&] {
    std::vector<int> lines;
    dg::ReadTimesFile(path, &lines);
  });
  ExpectOnlyInputError([&] { dg::ReadTumList(path); });
  return 0;
}
