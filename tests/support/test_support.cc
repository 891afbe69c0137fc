#include "tests/support/test_support.h"

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>

namespace fs = std::filesystem;

namespace dg::test {

std::string SharedDataDir() {
  if (const char* env = std::getenv("DG_SHARED_DATA_DIR"); env && *env) return env;
  return DG_SHARED_DATA_DIR;
}

std::string SharedDataPath(const std::string& name) {
  const fs::path p = fs::path(SharedDataDir()) / name;
  return fs::exists(p) ? p.string() : std::string();
}

TempDir::TempDir() {
  std::random_device rd;
  const fs::path base = fs::temp_directory_path();
  for (int attempt = 0; attempt < 100; ++attempt) {
    const fs::path p =
        base / ("dg_test_" + std::to_string(::getpid()) + "_" + std::to_string(rd()));
    if (fs::create_directory(p)) {
      path_ = p.string();
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary folder");
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

void WriteTextFile(const std::string& path, const std::string& content) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << content;
}

int RunCommand(const std::string& command, std::string* output) {
  const std::string full = command + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buffer{};
  std::string text;
  while (std::fgets(buffer.data(), buffer.size(), pipe)) text += buffer.data();
  const int status = ::pclose(pipe);
  if (output) *output = text;
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return -1;
}

std::string BinaryPath(const std::string& name) {
  const char* dir = std::getenv("DG_BIN_DIR");
  return std::string(dir ? dir : "build/bin") + "/" + name;
}

std::string SourcePath(const std::string& relative) {
  return std::string(DG_SOURCE_DIR) + "/" + relative;
}

}  // namespace dg::test
