// libFuzzer target: the posed-depth YAML manifest (ReadPosedDepthManifest).
#include "io/posed_depth_reader.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = dg::fuzz::WriteInput("posed_depth.yaml", data, size);
  dg::fuzz::ExpectOnlyInputError([&] { dg::ReadPosedDepthManifest(path); });
  return 0;
}
