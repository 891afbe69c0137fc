#pragma once
// Durability of outputs (docs/reliability.md "Atomic outputs"): a temporary file is flushed to
// the disk before it is renamed into place, and the folder after the rename, so that a power
// loss leaves either the old or the new file, never an empty one (ext4 and xfs may otherwise
// commit the rename before the data).

#include <string>

namespace dg {

/// fsync of the file at `path` (its data and size). Throws InputError(path) when it cannot be
/// opened or the disk reports an error.
void SyncFileToDisk(const std::string& path);

/// fsync of the folder `dir` (its entries: a rename, a new file or hard link in it). Throws
/// InputError(dir) on an error.
void SyncFolder(const std::string& dir);

/// SyncFolder of the folder that holds `path`.
void SyncParentFolder(const std::string& path);

}  // namespace dg
