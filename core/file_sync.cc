#include "core/file_sync.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "core/error.h"

namespace dg {
namespace {

void SyncPath(const std::string& path, int flags, const char* what) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) {
    throw InputError(path,
                     std::string("cannot open to sync ") + what + ": " + std::strerror(errno));
  }
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) {
    throw InputError(path, std::string("cannot sync ") + what + " to disk: " + std::strerror(err));
  }
}

}  // namespace

void SyncFileToDisk(const std::string& path) { SyncPath(path, O_RDONLY, "the file"); }

void SyncFolder(const std::string& dir) { SyncPath(dir, O_RDONLY | O_DIRECTORY, "the folder"); }

void SyncParentFolder(const std::string& path) {
  const std::string folder = std::filesystem::path(path).parent_path().string();
  SyncFolder(folder.empty() ? "." : folder);
}

}  // namespace dg
