// The `dualgrid` CLI as a user meets it: exit codes, one-line errors, honest stubs, and the facts
// `info` prints for the real datasets.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

std::string Dualgrid() { return BinaryPath("dualgrid"); }

int RunDualgrid(const std::string& args, std::string* out) {
  return RunCommand(Dualgrid() + " " + args, out);
}

int CountLines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

TEST(Cli, HelpListsEverySubcommand) {
  std::string out;
  EXPECT_EQ(RunDualgrid("--help", &out), 0);
  for (const char* sub : {"info", "synth", "eval", "fuse", "track", "run", "experiment", "bench"}) {
    EXPECT_THAT(out, HasSubstr(sub)) << sub;
  }
}

TEST(Cli, UnknownFlagOfASubcommandIsBadInput) {
  std::string out;
  EXPECT_EQ(RunDualgrid("run --whatever 1", &out), 2);
  EXPECT_THAT(out, HasSubstr("--whatever"));
}

TEST(Cli, MissingRequiredFlagIsBadInput) {
  std::string out;
  EXPECT_EQ(RunDualgrid("info", &out), 2);
  EXPECT_THAT(out, HasSubstr("--data"));
}

TEST(Cli, UnknownSubcommandIsBadInput) {
  std::string out;
  EXPECT_EQ(RunDualgrid("frobnicate", &out), 2);
}

TEST(Cli, MissingFolderGivesOneLineNamingIt) {
  std::string out;
  EXPECT_EQ(RunDualgrid("info --data /nonexistent/dualgrid_dataset", &out), 2);
  EXPECT_THAT(out, HasSubstr("/nonexistent/dualgrid_dataset"));
  EXPECT_EQ(CountLines(out), 1) << out;
}

TEST(Cli, UnknownFormatIsBadInput) {
  TempDir dir;
  std::string out;
  EXPECT_EQ(RunDualgrid("info --format nosuchformat --data " + dir.path(), &out), 2);
  EXPECT_THAT(out, HasSubstr("nosuchformat"));
  EXPECT_EQ(CountLines(out), 1) << out;
}

TEST(Cli, FolderWithoutDatasetIsBadInput) {
  TempDir dir;
  WriteTextFile(dir / "readme.txt", "nothing here\n");
  std::string out;
  EXPECT_EQ(RunDualgrid("info --data " + dir.path(), &out), 2);
  EXPECT_THAT(out, HasSubstr(dir.path()));
  EXPECT_EQ(CountLines(out), 1) << out;
}

TEST(CliRealData, InfoKitti) {
  DG_REQUIRE_DATA(kitti, "kitti-06-stereo-51");
  std::string out;
  ASSERT_EQ(RunDualgrid("info --data " + kitti, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("kitti"));
  EXPECT_THAT(out, HasSubstr("frames       51"));
  EXPECT_THAT(out, HasSubstr("1226x370"));
  EXPECT_THAT(out, HasSubstr("fx=707.0912"));
  EXPECT_THAT(out, HasSubstr("baseline 0.537"));
  EXPECT_THAT(out, HasSubstr("poses        yes"));
}

TEST(CliRealData, InfoSevenScenesJson) {
  DG_REQUIRE_DATA(scenes, "7scenes-redkitchen-500");
  std::string out;
  ASSERT_EQ(RunDualgrid("info --json --data " + scenes, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("\"type\": \"7scenes\""));
  EXPECT_THAT(out, HasSubstr("\"frames\": 500"));
  EXPECT_THAT(out, HasSubstr("\"fx\": 585.0"));
  EXPECT_THAT(out, HasSubstr("\"poses\": true"));
  EXPECT_THAT(out, HasSubstr("\"depth\": true"));
}

}  // namespace
}  // namespace dg::test
