// `dualgrid vocabulary` (app/vocabulary_command.cc): trains a vocabulary file from a dataset's
// frames, deterministically; bad input is one line and exit code 2.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <string>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

int RunDualgrid(const std::string& args, std::string* out) {
  return RunCommand(BinaryPath("dualgrid") + " " + args, out);
}

std::string ReadBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

TEST(VocabularyCli, TrainsTheSameFileTwiceFromKittiFrames) {
  DG_REQUIRE_DATA(path, "kitti-06-stereo-51");
  TempDir dir;
  std::string out;
  const std::string common = "vocabulary --data " + path + " --max-frames 3 --levels 3 --out ";
  ASSERT_EQ(RunDualgrid(common + (dir / "a.bin"), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("3 frames"));
  EXPECT_THAT(out, HasSubstr("words"));
  ASSERT_EQ(RunDualgrid(common + (dir / "b.bin"), &out), 0) << out;
  const std::string a = ReadBytes(dir / "a.bin");
  EXPECT_EQ(a.substr(0, 7), "DGVOCAB");
  EXPECT_EQ(a, ReadBytes(dir / "b.bin"));
}

TEST(VocabularyCli, BadInputIsOneLineAndExitCode2) {
  TempDir dir;
  std::string out;
  EXPECT_EQ(RunDualgrid("vocabulary --out " + (dir / "v.bin"), &out), 2);
  EXPECT_THAT(out, HasSubstr("--data"));
  EXPECT_EQ(RunDualgrid("vocabulary --data /nonexistent/voc_data --out " + (dir / "v.bin"), &out),
            2);
  EXPECT_THAT(out, HasSubstr("/nonexistent/voc_data"));
  EXPECT_EQ(
      RunDualgrid("vocabulary --data /nonexistent/voc_data --levels 0 --out " + (dir / "v.bin"),
                  &out),
      2);
  EXPECT_THAT(out, HasSubstr("vocabulary.levels"));
}

}  // namespace
}  // namespace dg::test
