#pragma once
// Shared by the libFuzzer targets (docs/reliability.md): the fuzzer's bytes are written to a file
// in a per-process temporary folder and handed to a reader by path. A dg::InputError is the
// expected answer to malformed bytes; any other exception escapes and aborts the run, and every
// sanitizer report is a crash.

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.h"

namespace dg::fuzz {

/// A folder private to this process ($TMPDIR or /tmp), created once and removed at exit.
inline const std::string& ScratchDir() {
  struct Dir {
    Dir() {
      const char* tmp = std::getenv("TMPDIR");
      path = std::string(tmp && *tmp ? tmp : "/tmp") + "/dg_fuzz." + std::to_string(::getpid());
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
    std::string path;
  };
  static const Dir dir;
  return dir.path;
}

/// Writes the bytes to ScratchDir()/name and returns the path.
inline std::string WriteInput(const std::string& name, const std::uint8_t* data, std::size_t size) {
  const std::string path = ScratchDir() + "/" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  out.close();
  if (!out) std::abort();  // the harness itself failed: not a finding about the reader
  return path;
}

/// Runs `parse`; InputError (bad input, reported cleanly) is the expected outcome.
template <typename F>
void ExpectOnlyInputError(F&& parse) {
  try {
    parse();
  } catch (const InputError&) {
  }
}

}  // namespace dg::fuzz
