// libFuzzer target: the PLY reader (ASCII, binary little / big endian).
#include "io/ply.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = dg::fuzz::WriteInput("mesh.ply", data, size);
  dg::fuzz::ExpectOnlyInputError([&] { dg::ReadPly(path); });
  return 0;
}
