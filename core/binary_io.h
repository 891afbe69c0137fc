#pragma once
// Checksummed binary records for checkpoints and spill files (app/keyframe_store.cc,
// tracking/tracker.cc, app/checkpoint.cc): a 4-byte magic and a format version, trivially
// copyable fields in native byte order (little-endian on the supported x86-64), length-prefixed
// byte runs, and a trailing 64-bit FNV-1a hash of every byte before it. Every read failure is an
// InputError naming the file (or what the bytes came from).

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

#include "core/error.h"
#include "core/pose.h"

namespace dg {

/// 64-bit FNV-1a.
inline std::uint64_t Fnv1a(const char* data, std::size_t size) {
  std::uint64_t hash = 14695981039346656037ull;
  for (std::size_t i = 0; i < size; ++i) {
    hash ^= static_cast<unsigned char>(data[i]);
    hash *= 1099511628211ull;
  }
  return hash;
}

class BinaryWriter {
 public:
  template <typename T>
  void Pod(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void Bytes(const void* data, std::size_t size) {
    Pod<std::uint64_t>(size);
    bytes_.append(static_cast<const char*>(data), size);
  }
  void String(const std::string& s) { Bytes(s.data(), s.size()); }
  void Magic(const char (&magic)[4], std::uint32_t version) {
    bytes_.append(magic, 4);
    Pod(version);
  }
  /// The top three rows of the 4x4 matrix, row-major.
  void Pose12(const Pose& T) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) Pod(T.matrix()(r, c));
    }
  }
  /// Appends the hash; the content is complete.
  std::string Finish() {
    Pod(Fnv1a(bytes_.data(), bytes_.size()));
    return std::move(bytes_);
  }

 private:
  std::string bytes_;
};

/// Reads what BinaryWriter wrote. `bytes` must outlive the reader.
class BinaryReader {
 public:
  /// Verifies the trailing hash first.
  BinaryReader(const std::string& bytes, std::string file) : bytes_(bytes), file_(std::move(file)) {
    if (bytes_.size() < sizeof(std::uint64_t)) Fail("truncated file (" + Size() + ")");
    end_ = bytes_.size() - sizeof(std::uint64_t);
    std::uint64_t stored;
    std::memcpy(&stored, bytes_.data() + end_, sizeof(stored));
    if (stored != Fnv1a(bytes_.data(), end_)) {
      Fail("checksum mismatch: corrupt or truncated file (" + Size() + ")");
    }
  }

  template <typename T>
  T Pod() {
    static_assert(std::is_trivially_copyable_v<T>);
    Need(sizeof(T));
    T value;
    std::memcpy(&value, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }
  /// A length-prefixed byte run, as a view into the content.
  std::pair<const char*, std::size_t> Bytes() {
    const std::uint64_t size = Pod<std::uint64_t>();
    Need(size);
    const char* data = bytes_.data() + pos_;
    pos_ += size;
    return {data, static_cast<std::size_t>(size)};
  }
  std::string String() {
    const auto [data, size] = Bytes();
    return std::string(data, size);
  }
  /// An element count, checked against the bytes left (each element takes >= min_bytes_each).
  std::size_t Count(std::size_t min_bytes_each) {
    const std::uint64_t n = Pod<std::uint64_t>();
    if (min_bytes_each > 0 && n > (end_ - pos_) / min_bytes_each) {
      Fail("count " + std::to_string(n) + " at byte " + std::to_string(pos_ - 8) +
           " exceeds the file");
    }
    return static_cast<std::size_t>(n);
  }
  void Magic(const char (&magic)[4], std::uint32_t version, const char* what) {
    Need(4);
    if (std::memcmp(bytes_.data() + pos_, magic, 4) != 0) Fail(std::string("not a ") + what);
    pos_ += 4;
    const auto stored = Pod<std::uint32_t>();
    if (stored != version) {
      Fail(std::string(what) + " format version " + std::to_string(stored) + ", expected " +
           std::to_string(version));
    }
  }
  Pose Pose12() {
    Pose T = Pose::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) T.matrix()(r, c) = Pod<double>();
    }
    if (!T.matrix().allFinite()) Fail("pose is not finite");
    return T;
  }
  void ExpectEnd() const {
    if (pos_ != end_) Fail(std::to_string(end_ - pos_) + " unexpected bytes at the end");
  }
  [[noreturn]] void Fail(const std::string& reason) const { throw InputError(file_, reason); }
  const std::string& file() const { return file_; }

 private:
  void Need(std::uint64_t size) const {
    if (size > end_ - pos_) {
      Fail("truncated: " + std::to_string(size) + " bytes needed at byte " + std::to_string(pos_) +
           " of " + std::to_string(end_));
    }
  }
  std::string Size() const { return std::to_string(bytes_.size()) + " bytes"; }

  const std::string& bytes_;
  std::string file_;
  std::size_t pos_ = 0;
  std::size_t end_ = 0;
};

}  // namespace dg
