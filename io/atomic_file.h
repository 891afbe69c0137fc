#pragma once
// Atomic output: write to "<path>.tmp.<pid>.<n>" in the same folder, flush, fsync, then rename
// over `path` and fsync the folder. A crash, a power loss or a full disk never leaves a
// half-written output; the previous file stays intact.

#include <functional>
#include <ostream>
#include <string>

namespace dg {

/// kToDisk: the temporary is fsynced before the rename and the folder after it
/// (core/file_sync.h), so a power loss leaves the old or the new file. kNone: for caches whose
/// loss is harmless (the keyframe store's spill files).
enum class Sync { kToDisk, kNone };

/// Calls `write(stream)` on a temporary file next to `path`, then renames it to `path`.
/// Throws InputError(path) when the folder is not writable, the write fails (disk full), the sync
/// or the rename fails; the temporary is removed in every failure case.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write,
                         bool binary = false, Sync sync = Sync::kToDisk);

/// WriteFileAtomically of a byte string (binary).
void WriteBytesAtomically(const std::string& path, const std::string& bytes,
                          Sync sync = Sync::kToDisk);

/// The whole content of a file; throws InputError(path) when it cannot be opened or read.
std::string ReadFileBytes(const std::string& path);

/// Checkpoint folders (app/keyframe_store.cc, app/checkpoint.cc): `dir` holds ckpt_<n> folders
/// and a file CURRENT naming the valid one. CommitCheckpointFolder renames the complete folder
/// `tmp` to the next ckpt_<n>, atomically replaces CURRENT, then removes the older ckpt_<n>
/// folders (best effort); a crash at any point leaves a readable CURRENT. Returns the new
/// folder's path. Throws InputError naming what cannot be renamed or written.
std::string CommitCheckpointFolder(const std::string& dir, const std::string& tmp);
/// The folder CURRENT names; throws InputError(dir/CURRENT) when it is missing or names no
/// ckpt_<n>.
std::string CurrentCheckpointFolder(const std::string& dir);

/// Creates `dir` and its parents if needed; throws InputError(dir) if that fails.
void EnsureDirectory(const std::string& dir);

}  // namespace dg
