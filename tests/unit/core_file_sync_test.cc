#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.h"
#include "core/file_sync.h"

namespace dg {
namespace {

using ::testing::HasSubstr;

class FileSync : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("dg_file_sync_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(FileSync, SyncsAnExistingFileAndItsFolder) {
  const std::string file = (dir_ / "a.txt").string();
  std::ofstream(file) << "hello\n";
  EXPECT_NO_THROW(SyncFileToDisk(file));
  EXPECT_NO_THROW(SyncParentFolder(file));
  EXPECT_NO_THROW(SyncFolder(dir_.string()));
}

TEST_F(FileSync, AMissingFileOrAFileTakenForAFolderIsNamedInTheError) {
  const std::string missing = (dir_ / "missing.bin").string();
  try {
    SyncFileToDisk(missing);
    FAIL() << "no error for a missing file";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("missing.bin"));
    EXPECT_THAT(e.what(), HasSubstr("No such file"));
  }
  const std::string file = (dir_ / "plain.txt").string();
  std::ofstream(file) << "x";
  try {
    SyncFolder(file);  // O_DIRECTORY refuses a regular file
    FAIL() << "no error for a file passed as a folder";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("plain.txt"));
    EXPECT_THAT(e.what(), HasSubstr("Not a directory"));
  }
}

}  // namespace
}  // namespace dg
