// libFuzzer target: KITTI calib.txt (ReadKittiCalibration, both camera pairs).
#include "io/kitti_reader.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = dg::fuzz::WriteInput("calib.txt", data, size);
  for (int left_index : {0, 2}) {
    dg::fuzz::ExpectOnlyInputError([&] {
      Eigen::Vector3d offset;
      dg::ReadKittiCalibration(path, left_index, &offset);
    });
  }
  return 0;
}
