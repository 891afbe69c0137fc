#include "io/atomic_file.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.h"
#include "core/file_sync.h"

namespace dg {

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write,
                         bool binary, Sync sync) {
  // Unique per process and per call, so threads writing the same path never share a temporary.
  static std::atomic<unsigned long> counter{0};
  const std::string tmp =
      path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  {
    std::ofstream out(tmp, binary ? std::ios::binary | std::ios::trunc : std::ios::trunc);
    if (!out) {
      throw InputError(path, std::string("cannot write (folder missing or not writable): ") +
                                 std::strerror(errno));
    }
    try {
      write(out);
    } catch (...) {
      out.close();
      std::remove(tmp.c_str());
      throw;
    }
    out.flush();
    if (out) out.close();
    if (!out) {
      std::remove(tmp.c_str());
      throw InputError(path, "write failed (disk full?)");
    }
  }
  if (sync == Sync::kToDisk) {
    try {
      SyncFileToDisk(tmp);
    } catch (const InputError& e) {
      std::remove(tmp.c_str());
      throw InputError(path, e.what());
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(tmp.c_str());
    throw InputError(path, "cannot rename temporary file into place: " + reason);
  }
  if (sync == Sync::kToDisk) SyncParentFolder(path);
}

void EnsureDirectory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw InputError(dir, "cannot create output folder: " + (ec ? ec.message() : "not a folder"));
  }
}

void WriteBytesAtomically(const std::string& path, const std::string& bytes, Sync sync) {
  WriteFileAtomically(
      path,
      [&bytes](std::ostream& out) {
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
      },
      /*binary=*/true, sync);
}

std::string ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, std::string("cannot open: ") + std::strerror(errno));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path, "read error");
  return bytes;
}

namespace {

constexpr const char* kCurrentFile = "CURRENT";
constexpr const char* kCheckpointPrefix = "ckpt_";

bool ParseCheckpointName(const std::string& name, unsigned long* seq) {
  const std::string prefix = kCheckpointPrefix;
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return false;
  const std::string digits = name.substr(prefix.size());
  if (digits.size() > 18 ||
      !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return false;
  }
  *seq = std::stoul(digits);
  return true;
}

}  // namespace

std::string CommitCheckpointFolder(const std::string& dir, const std::string& tmp) {
  namespace fs = std::filesystem;
  std::error_code ec;
  // The next checkpoint number: one past every existing checkpoint folder.
  unsigned long seq = 0;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    unsigned long n = 0;
    if (ParseCheckpointName(entry.path().filename().string(), &n)) seq = std::max(seq, n + 1);
  }
  const std::string name = kCheckpointPrefix + std::to_string(seq);
  const std::string folder = dir + "/" + name;
  SyncFolder(tmp);  // its entries (hard links to the previous checkpoint's records included)
  fs::rename(tmp, folder, ec);
  if (ec) throw InputError(folder, "cannot rename the checkpoint into place: " + ec.message());
  SyncParentFolder(folder);  // the rename is on disk before CURRENT names the folder
  WriteFileAtomically(dir + "/" + kCurrentFile,
                      [&name](std::ostream& out) { out << name << "\n"; });
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    unsigned long n = 0;
    const std::string other = entry.path().filename().string();
    if (other != name && ParseCheckpointName(other, &n)) {
      std::error_code ignored;
      fs::remove_all(entry.path(), ignored);  // best effort: CURRENT no longer names it
    }
  }
  return folder;
}

std::string CurrentCheckpointFolder(const std::string& dir) {
  const std::string current = dir + "/" + kCurrentFile;
  std::string name = ReadFileBytes(current);
  while (!name.empty() && (name.back() == '\n' || name.back() == '\r')) name.pop_back();
  unsigned long seq = 0;
  if (!ParseCheckpointName(name, &seq)) {
    throw InputError(current, "expected the name of a checkpoint folder (ckpt_<n>)");
  }
  return dir + "/" + name;
}

}  // namespace dg
