#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/error.h"
#include "io/atomic_file.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

namespace fs = std::filesystem;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::string> FileNames(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  return names;
}

TEST(AtomicFileTest, WritesAndReplaces) {
  test::TempDir dir;
  const std::string path = dir / "out.txt";
  WriteFileAtomically(path, [](std::ostream& out) { out << "first\n"; });
  EXPECT_EQ(ReadAll(path), "first\n");
  WriteFileAtomically(path, [](std::ostream& out) { out << "second"; });
  EXPECT_EQ(ReadAll(path), "second");
  EXPECT_EQ(FileNames(dir.path()), std::vector<std::string>{"out.txt"});
}

TEST(AtomicFileTest, BinaryKeepsBytes) {
  test::TempDir dir;
  const std::string path = dir / "out.bin";
  const std::string bytes("a\r\n\0\xff", 5);
  WriteFileAtomically(
      path, [&](std::ostream& out) { out.write(bytes.data(), 5); }, /*binary=*/true);
  EXPECT_EQ(ReadAll(path), bytes);
}

TEST(AtomicFileTest, ThrowingWriterLeavesPreviousFileAndNoTemporary) {
  test::TempDir dir;
  const std::string path = dir / "mesh.ply";
  WriteFileAtomically(path, [](std::ostream& out) { out << "good"; });
  EXPECT_THROW(WriteFileAtomically(path,
                                   [](std::ostream& out) {
                                     out << "half written";
                                     throw std::runtime_error("writer failed");
                                   }),
               std::runtime_error);
  EXPECT_EQ(ReadAll(path), "good");
  EXPECT_EQ(FileNames(dir.path()), std::vector<std::string>{"mesh.ply"});
}

TEST(AtomicFileTest, FailedStreamLeavesPreviousFileAndNoTemporary) {
  test::TempDir dir;
  const std::string path = dir / "report.json";
  WriteFileAtomically(path, [](std::ostream& out) { out << "{}"; });
  const std::string msg = InputErrorMessage([&] {
    WriteFileAtomically(path, [](std::ostream& out) {
      out << "partial";
      out.setstate(std::ios::badbit);  // what a full disk does to the stream
    });
  });
  EXPECT_EQ(msg, path + ": write failed (disk full?)");
  EXPECT_EQ(ReadAll(path), "{}");
  EXPECT_EQ(FileNames(dir.path()), std::vector<std::string>{"report.json"});
}

TEST(AtomicFileTest, NonWritableFolderGivesInputError) {
  const std::string path = "/proc/dg_atomic_file_test/out.txt";
  const std::string msg =
      InputErrorMessage([&] { WriteFileAtomically(path, [](std::ostream& out) { out << "x"; }); });
  EXPECT_EQ(msg.rfind(path + ": cannot write (folder missing or not writable)", 0), 0u) << msg;
}

TEST(AtomicFileTest, MissingFolderGivesInputErrorAndCreatesNothing) {
  test::TempDir dir;
  const std::string path = dir / "no/such/dir/out.txt";
  bool called = false;
  const std::string msg = InputErrorMessage(
      [&] { WriteFileAtomically(path, [&](std::ostream& out) { called = true; }); });
  EXPECT_EQ(msg.rfind(path + ": cannot write", 0), 0u) << msg;
  EXPECT_FALSE(called);
  EXPECT_TRUE(FileNames(dir.path()).empty());
}

TEST(AtomicFileTest, PathIsAFolder) {
  test::TempDir dir;
  fs::create_directory(dir / "sub");
  const std::string msg = InputErrorMessage(
      [&] { WriteFileAtomically(dir / "sub", [](std::ostream& out) { out << "x"; }); });
  EXPECT_EQ(msg.rfind((dir / "sub") + ": cannot rename temporary file into place", 0), 0u) << msg;
  EXPECT_EQ(FileNames(dir.path()), std::vector<std::string>{"sub"});  // temporary removed
}

TEST(AtomicFileTest, EnsureDirectory) {
  test::TempDir dir;
  const std::string nested = dir / "a/b/c";
  EnsureDirectory(nested);
  EXPECT_TRUE(fs::is_directory(nested));
  EXPECT_NO_THROW(EnsureDirectory(nested));  // existing folder is fine
  test::WriteTextFile(dir / "file", "x");
  const std::string msg = InputErrorMessage([&] { EnsureDirectory(dir / "file"); });
  EXPECT_EQ(msg.rfind((dir / "file") + ": cannot create output folder", 0), 0u) << msg;
}

}  // namespace
}  // namespace dg
