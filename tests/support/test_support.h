#pragma once
// Shared helpers for tests: the real-data folder, temporary folders, small file writers.

#include <gtest/gtest.h>

#include <string>

#include "core/error.h"

namespace dg::test {

/// The what() of the InputError that `f` throws; a test failure (and "") when it throws none.
template <typename F>
std::string InputErrorMessage(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an InputError";
  return "";
}

/// The folder with the real datasets (CMake cache variable DG_SHARED_DATA_DIR, overridable by the
/// environment variable of the same name).
std::string SharedDataDir();

/// Path of `name` inside SharedDataDir(), or "" when it does not exist.
std::string SharedDataPath(const std::string& name);

/// Skips the current test with a visible message when the real dataset `name` is absent.
#define DG_REQUIRE_DATA(var, name)                                                                 \
  const std::string var = ::dg::test::SharedDataPath(name);                                        \
  if (var.empty()) {                                                                               \
    GTEST_SKIP() << "real data '" << (name) << "' not found under " << ::dg::test::SharedDataDir() \
                 << " (set DG_SHARED_DATA_DIR); skipped";                                          \
  }

/// A fresh temporary folder, removed with its contents on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  /// path() + "/" + relative
  std::string operator/(const std::string& relative) const { return path_ + "/" + relative; }

 private:
  std::string path_;
};

/// Writes `content` to `path` (creating parent folders).
void WriteTextFile(const std::string& path, const std::string& content);

/// Runs a shell command, returns its exit code; stdout+stderr are captured into `output`.
int RunCommand(const std::string& command, std::string* output);

/// Path of an executable built by the project (build/bin/<name>), from DG_BIN_DIR.
std::string BinaryPath(const std::string& name);

/// Path of `relative` in the source tree (scripts/..., configs/...).
std::string SourcePath(const std::string& relative);

}  // namespace dg::test
