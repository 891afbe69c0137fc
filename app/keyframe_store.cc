#include "app/keyframe_store.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "core/binary_io.h"
#include "core/error.h"
#include "core/timing.h"
#include "io/atomic_file.h"

namespace dg::pipeline {

namespace fs = std::filesystem;

namespace {

// File formats (native byte order: little-endian on the supported x86-64). Both end with the
// 64-bit FNV-1a hash of every byte before it.
//   image record (spill file and checkpoint img_<sequence>.bin):
//     "DGKI" u32 version | i64 sequence | f64 depth quantum m | i32 depth rows, cols | i32 colour
//     rows, cols | u64 n + n bytes depth PNG | u64 n + n bytes colour PNG | u64 n + n bytes
//     keyframe metadata (WriteMetadata: observations and features; n = 0 for other frames) |
//     u64 hash
//   checkpoint manifest store.bin:
//     "DGKS" u32 version | u64 pose version | u64 count | count keyframe entries (WriteInfo:
//     poses, covariance, sequence) | u64 count | count fused-frame entries (WriteFusedInfo) |
//     u64 hash
// Version 3 moved the keyframes' observations and features from the manifest into their records,
// so they spill with the images and count against the memory budget.
constexpr char kRecordMagic[4] = {'D', 'G', 'K', 'I'};
constexpr char kManifestMagic[4] = {'D', 'G', 'K', 'S'};
constexpr std::uint32_t kFormatVersion = 3;
constexpr double kMaxDepthValue = 65535.0;  // uint16; 0 means invalid
constexpr const char* kManifestFile = "store.bin";

using Writer = BinaryWriter;
using Reader = BinaryReader;

std::string RecordFileName(std::size_t sequence) {
  return "img_" + std::to_string(sequence) + ".bin";
}

std::vector<uchar> EncodePng(const cv::Mat& image, int level) {
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png, {cv::IMWRITE_PNG_COMPRESSION, level})) {
    throw std::runtime_error("KeyframeStore: cv::imencode(.png) failed");
  }
  return png;
}

// Depth to uint16 multiples of the quantum (docs/architecture.md "Keyframe store"): invalid (NaN,
// non-finite, <= 0) -> 0; a valid depth below quantum / 2 -> 1 so that it stays valid.
cv::Mat QuantizeDepth(const cv::Mat& depth, double min_quantum_m, double* quantum_m) {
  double max_z = 0.0;
  for (int r = 0; r < depth.rows; ++r) {
    const float* z = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) {
      if (std::isfinite(z[c]) && z[c] > max_z) max_z = z[c];
    }
  }
  const double q = std::max(min_quantum_m, max_z / kMaxDepthValue);
  cv::Mat raw(depth.size(), CV_16UC1);
  for (int r = 0; r < depth.rows; ++r) {
    const float* z = depth.ptr<float>(r);
    std::uint16_t* v = raw.ptr<std::uint16_t>(r);
    for (int c = 0; c < depth.cols; ++c) {
      if (std::isfinite(z[c]) && z[c] > 0.0f) {
        const double value = std::round(static_cast<double>(z[c]) / q);
        v[c] = static_cast<std::uint16_t>(std::clamp(value, 1.0, kMaxDepthValue));
      } else {
        v[c] = 0;
      }
    }
  }
  *quantum_m = q;
  return raw;
}

std::string EncodeRecord(std::size_t sequence, const KeyframeImages& images,
                         const KeyframeStoreOptions& options, const std::string& metadata,
                         double* quantum_m) {
  *quantum_m = 0.0;
  std::vector<uchar> depth_png, color_png;
  if (!images.depth.empty()) {
    depth_png = EncodePng(QuantizeDepth(images.depth, options.depth_quantum_m, quantum_m),
                          options.png_compression_level);
  }
  if (!images.color.empty()) color_png = EncodePng(images.color, options.png_compression_level);
  Writer w;
  w.Magic(kRecordMagic, kFormatVersion);
  w.Pod<std::int64_t>(static_cast<std::int64_t>(sequence));
  w.Pod(*quantum_m);
  w.Pod<std::int32_t>(images.depth.rows);
  w.Pod<std::int32_t>(images.depth.cols);
  w.Pod<std::int32_t>(images.color.rows);
  w.Pod<std::int32_t>(images.color.cols);
  w.Bytes(depth_png.data(), depth_png.size());
  w.Bytes(color_png.data(), color_png.size());
  w.Bytes(metadata.data(), metadata.size());
  return w.Finish();
}

/// Reads the magic and the sequence number of an image record (the hash is already checked).
void VerifyRecordHeader(Reader* r, std::size_t sequence) {
  r->Magic(kRecordMagic, kFormatVersion, "image record");
  const auto stored = r->Pod<std::int64_t>();
  if (stored != static_cast<std::int64_t>(sequence)) {
    r->Fail("holds fused frame " + std::to_string(stored) + ", expected " +
            std::to_string(sequence));
  }
}

cv::Mat DecodePng(std::pair<const char*, std::size_t> png, int type, int rows, int cols,
                  const Reader& reader, const char* what) {
  if (png.second == 0) {
    if (rows != 0 || cols != 0) reader.Fail(std::string(what) + " image missing");
    return cv::Mat();
  }
  // imdecode only reads the buffer; the header wraps the record's bytes without a copy.
  const cv::Mat buffer(1, static_cast<int>(png.second), CV_8UC1,
                       const_cast<char*>(png.first));  // NOLINT
  cv::Mat image;
  try {
    image = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    reader.Fail(std::string("cannot decode the ") + what + " PNG: " + e.what());
  }
  if (image.empty() || image.type() != type || image.rows != rows || image.cols != cols) {
    reader.Fail(std::string("corrupt ") + what + " PNG");
  }
  return image;
}

/// The sections of a record (pointers into its bytes), header checked.
struct RecordView {
  double quantum_m = 0.0;
  std::int32_t depth_rows = 0, depth_cols = 0, color_rows = 0, color_cols = 0;
  std::pair<const char*, std::size_t> depth_png, color_png, metadata;
};

RecordView ParseRecord(Reader* r, std::size_t sequence) {
  VerifyRecordHeader(r, sequence);
  RecordView v;
  v.quantum_m = r->Pod<double>();
  v.depth_rows = r->Pod<std::int32_t>();
  v.depth_cols = r->Pod<std::int32_t>();
  v.color_rows = r->Pod<std::int32_t>();
  v.color_cols = r->Pod<std::int32_t>();
  v.depth_png = r->Bytes();
  v.color_png = r->Bytes();
  v.metadata = r->Bytes();
  r->ExpectEnd();
  return v;
}

/// Parses and decodes a record's images; `file` names it in errors.
KeyframeImages DecodeRecord(const std::string& record, std::size_t sequence,
                            const std::string& file) {
  Reader r(record, file);
  const RecordView v = ParseRecord(&r, sequence);
  KeyframeImages images;
  const cv::Mat raw = DecodePng(v.depth_png, CV_16UC1, v.depth_rows, v.depth_cols, r, "depth");
  if (!raw.empty()) {
    if (!(v.quantum_m > 0.0)) r.Fail("depth quantum is not positive");
    images.depth.create(raw.size(), CV_32FC1);
    for (int row = 0; row < raw.rows; ++row) {
      const std::uint16_t* z16 = raw.ptr<std::uint16_t>(row);
      float* z = images.depth.ptr<float>(row);
      for (int c = 0; c < raw.cols; ++c) {
        z[c] = z16[c] == 0 ? std::numeric_limits<float>::quiet_NaN()
                           : static_cast<float>(z16[c] * v.quantum_m);
      }
    }
  }
  images.color = DecodePng(v.color_png, CV_8UC3, v.color_rows, v.color_cols, r, "colour");
  return images;
}

/// Checks the record's header and hash without decoding the PNGs.
void VerifyRecord(const std::string& record, std::size_t sequence, const std::string& file) {
  Reader r(record, file);
  ParseRecord(&r, sequence);
}

/// Bytes of a record's metadata section (the record is known to be valid).
std::size_t MetadataBytes(const std::string& record, std::size_t sequence) {
  Reader r(record, "record " + std::to_string(sequence));
  return ParseRecord(&r, sequence).metadata.second;
}

void WriteInfo(const KeyframeInfo& info, Writer* w) {
  w->Pod<std::int64_t>(info.id.value());
  w->Pod<std::int64_t>(info.frame.value());
  w->Pod<std::int64_t>(info.t_ns);
  w->Pose12(info.T_w_c);
  w->Pose12(info.T_w_c_initial);
  w->Pod<std::uint64_t>(info.pose_version);
  for (int i = 0; i < 36; ++i) w->Pod(info.covariance.data()[i]);
  w->Pod<std::uint8_t>(info.covariance_ok ? 1 : 0);
  w->Pod<std::uint64_t>(info.sequence);
}

// A keyframe's observations and features, the metadata section of its record.
std::string EncodeMetadata(const std::vector<optimization::BaObservation>& observations,
                           const tracking::KeyframeFeatures& f) {
  Writer writer;
  Writer* w = &writer;
  w->Pod<std::uint64_t>(observations.size());
  for (const auto& o : observations) {
    w->Pod<std::int64_t>(o.keyframe.value());
    w->Pod<std::int64_t>(o.landmark.value());
    w->Pod(o.u);
    w->Pod(o.v);
    w->Pod(o.u_right);
    w->Pod(o.sigma_px);
  }
  w->Pod<std::uint64_t>(f.keypoints.size());
  for (const auto& k : f.keypoints) {
    w->Pod(k.pt.x);
    w->Pod(k.pt.y);
    w->Pod(k.size);
    w->Pod(k.angle);
    w->Pod(k.response);
    w->Pod<std::int32_t>(k.octave);
    w->Pod<std::int32_t>(k.class_id);
  }
  const cv::Mat d = f.descriptors.isContinuous() ? f.descriptors : f.descriptors.clone();
  w->Pod<std::int32_t>(d.rows);
  w->Pod<std::int32_t>(d.cols);
  w->Pod<std::int32_t>(d.type());
  w->Bytes(d.data, d.total() * d.elemSize());
  w->Pod<std::uint64_t>(f.points_c.size());
  for (const auto& p : f.points_c) {
    for (int i = 0; i < 3; ++i) w->Pod(p[i]);
  }
  w->Pod<std::uint64_t>(f.landmarks.size());
  for (const auto& l : f.landmarks) w->Pod<std::int64_t>(l.value());
  return writer.Finish();
}

KeyframeInfo ReadInfo(Reader* r) {
  KeyframeInfo info;
  info.id = KeyframeId(r->Pod<std::int64_t>());
  info.frame = FrameId(r->Pod<std::int64_t>());
  info.t_ns = r->Pod<std::int64_t>();
  info.T_w_c = r->Pose12();
  info.T_w_c_initial = r->Pose12();
  info.pose_version = r->Pod<std::uint64_t>();
  for (int i = 0; i < 36; ++i) info.covariance.data()[i] = r->Pod<double>();
  info.covariance_ok = r->Pod<std::uint8_t>() != 0;
  info.sequence = r->Pod<std::uint64_t>();
  return info;
}

// Fills info's observations and features from a record's metadata section; `file` names it.
void DecodeMetadata(const std::string& record, const std::string& file, KeyframeInfo* out) {
  Reader outer(record, file);
  const RecordView v = ParseRecord(&outer, out->sequence);
  if (v.metadata.second == 0) outer.Fail("keyframe record without observations and features");
  const std::string bytes(v.metadata.first, v.metadata.second);
  Reader reader(bytes, file);
  Reader* r = &reader;
  KeyframeInfo& info = *out;
  info.observations.resize(r->Count(48));
  for (auto& o : info.observations) {
    o.keyframe = KeyframeId(r->Pod<std::int64_t>());
    o.landmark = LandmarkId(r->Pod<std::int64_t>());
    o.u = r->Pod<double>();
    o.v = r->Pod<double>();
    o.u_right = r->Pod<double>();
    o.sigma_px = r->Pod<double>();
  }
  auto& f = info.features;
  f.keypoints.resize(r->Count(28));
  for (auto& k : f.keypoints) {
    k.pt.x = r->Pod<float>();
    k.pt.y = r->Pod<float>();
    k.size = r->Pod<float>();
    k.angle = r->Pod<float>();
    k.response = r->Pod<float>();
    k.octave = r->Pod<std::int32_t>();
    k.class_id = r->Pod<std::int32_t>();
  }
  const auto rows = r->Pod<std::int32_t>(), cols = r->Pod<std::int32_t>();
  const auto type = r->Pod<std::int32_t>();
  const auto data = r->Bytes();
  if (rows < 0 || cols < 0 || type < 0 || type >= CV_MAKETYPE(CV_DEPTH_MAX, CV_CN_MAX)) {
    r->Fail("bad descriptor matrix header");
  }
  if (rows > 0 && cols > 0) {
    f.descriptors.create(rows, cols, type);
    if (data.second != f.descriptors.total() * f.descriptors.elemSize()) {
      r->Fail("descriptor bytes do not match their matrix size");
    }
    std::memcpy(f.descriptors.data, data.first, data.second);
  } else if (data.second != 0) {
    r->Fail("descriptor bytes without a matrix");
  }
  f.points_c.resize(r->Count(24));
  for (auto& p : f.points_c) {
    for (int i = 0; i < 3; ++i) p[i] = r->Pod<double>();
  }
  f.landmarks.resize(r->Count(8));
  for (auto& l : f.landmarks) l = LandmarkId(r->Pod<std::int64_t>());
  r->ExpectEnd();
}

void WriteFusedInfo(const FusedFrameInfo& info, Writer* w) {
  w->Pod<std::uint64_t>(info.sequence);
  w->Pod<std::int64_t>(info.frame.value());
  w->Pod<std::int64_t>(info.t_ns);
  w->Pod<std::int64_t>(info.reference.value());
  w->Pod<std::uint8_t>(info.is_keyframe ? 1 : 0);
  w->Pose12(info.T_ref_c);
  w->Pod(info.depth_quantum_m);
  w->Pod<std::uint64_t>(info.image_bytes);
}

FusedFrameInfo ReadFusedInfo(Reader* r) {
  FusedFrameInfo info;
  info.sequence = r->Pod<std::uint64_t>();
  info.frame = FrameId(r->Pod<std::int64_t>());
  info.t_ns = r->Pod<std::int64_t>();
  info.reference = KeyframeId(r->Pod<std::int64_t>());
  info.is_keyframe = r->Pod<std::uint8_t>() != 0;
  info.T_ref_c = r->Pose12();
  info.depth_quantum_m = r->Pod<double>();
  info.image_bytes = r->Pod<std::uint64_t>();
  return info;
}
constexpr std::size_t kFusedInfoBytes = 8 * 4 + 1 + 8 * 12 + 8 * 2;

/// The folder of this store's spill files: unique per process and store.
std::string MakeSpillFolder(const std::string& spill_dir) {
  static std::atomic<unsigned long> counter{0};
  return spill_dir + "/store_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
}

}  // namespace

void KeyframeStoreOptions::Check() const {
  auto fail = [](const char* key, const char* what) {
    throw InputError(ErrorContext{"", 0, key}, what);
  };
  if (!(memory_budget_mb >= 0.0) || !std::isfinite(memory_budget_mb)) {
    fail("keyframes.memory_budget_mb", "must be finite and >= 0 (0 = never spill)");
  }
  if (memory_budget_mb > 0.0 && spill_dir.empty()) {
    fail("keyframes.spill_dir", "required when keyframes.memory_budget_mb > 0");
  }
  if (!(depth_quantum_m > 0.0) || !std::isfinite(depth_quantum_m)) {
    fail("keyframes.depth_quantum_m", "must be finite and > 0");
  }
  if (png_compression_level < 0 || png_compression_level > 9) {
    fail("keyframes.png_compression_level", "must be in 0..9");
  }
}

namespace {

struct Entry {
  // images, observations and features: the record of items[info.sequence]; info's observations
  // and features stay empty, the image fields are filled on copy.
  KeyframeInfo info;
};

struct ImageItem {
  FusedFrameInfo info;                        // info.spilled: images only in the spill file
  std::shared_ptr<const std::string> record;  // the image record; null when spilled
  bool spill_pending = false;                 // chosen for spilling, file being written
  std::size_t metadata_bytes = 0;             // of the record: a keyframe's metadata section
};

struct SpillJob {
  std::size_t sequence = 0;
  std::shared_ptr<const std::string> record;
};

void CheckImages(const KeyframeImages& images, const char* method) {
  if (!images.depth.empty() && images.depth.type() != CV_32FC1) {
    throw std::invalid_argument(std::string("KeyframeStore::") + method +
                                ": depth must be CV_32FC1 metres");
  }
  if (!images.color.empty() && images.color.type() != CV_8UC3) {
    throw std::invalid_argument(std::string("KeyframeStore::") + method +
                                ": colour must be CV_8UC3 or empty");
  }
}

}  // namespace

struct KeyframeStore::State {
  KeyframeStoreOptions options;
  std::string spill_folder;  // "" when never spilling

  mutable std::mutex mutex;      // guards everything below
  std::vector<Entry> entries;    // increasing id
  std::vector<ImageItem> items;  // fusion order; items[i].info.sequence == i
  std::uint64_t pose_version = 0;
  std::size_t memory_bytes = 0;   // records in memory, spill-pending ones included
  std::size_t pending_bytes = 0;  // part of memory_bytes being spilled
  std::size_t spilled_bytes = 0;
  std::size_t spill_writes = 0;
  mutable std::size_t spill_reads = 0;

  mutable std::mutex save_mutex;  // one Save at a time

  // Under `mutex`. Throws std::out_of_range.
  const Entry& Find(KeyframeId id) const {
    const auto it =
        std::lower_bound(entries.begin(), entries.end(), id,
                         [](const Entry& e, KeyframeId key) { return e.info.id < key; });
    if (it == entries.end() || it->info.id != id) {
      throw std::out_of_range("KeyframeStore: unknown keyframe " + std::to_string(id.value()));
    }
    return *it;
  }
  Entry& Find(KeyframeId id) { return const_cast<Entry&>(std::as_const(*this).Find(id)); }
  const ImageItem& Item(std::size_t sequence) const {
    if (sequence >= items.size()) {
      throw std::out_of_range("KeyframeStore: unknown fused frame " + std::to_string(sequence));
    }
    return items[sequence];
  }

  // Under `mutex`: a copy with the image fields of its item, without observations and features
  // (WithMetadata adds them).
  KeyframeInfo Describe(const Entry& e) const {
    KeyframeInfo copy = e.info;
    const FusedFrameInfo& image = items[e.info.sequence].info;
    copy.depth_quantum_m = image.depth_quantum_m;
    copy.image_bytes = image.image_bytes;
    copy.spilled = image.spilled;
    return copy;
  }

  std::string SpillPath(std::size_t sequence) const {
    return spill_folder + "/" + RecordFileName(sequence);
  }

  // Under `mutex`: marks the oldest in-memory records for spilling until the memory left after the
  // pending spills is within the budget.
  std::vector<SpillJob> PickSpills() {
    std::vector<SpillJob> jobs;
    if (spill_folder.empty()) return jobs;
    const double budget_bytes = MbToBytes(options.memory_budget_mb);
    std::size_t remaining = memory_bytes - pending_bytes;
    for (auto& item : items) {
      if (static_cast<double>(remaining) <= budget_bytes) break;
      if (!item.record || item.spill_pending) continue;
      item.spill_pending = true;
      pending_bytes += item.record->size();
      remaining -= item.record->size();
      jobs.push_back({item.info.sequence, item.record});
    }
    return jobs;
  }

  // Without `mutex`: writes the files, then frees the records. Rethrows the first write error
  // after un-marking the jobs that were not written (their records stay in memory).
  void WriteSpills(const std::vector<SpillJob>& jobs) {
    std::exception_ptr error;
    for (const auto& job : jobs) {
      bool written = false;
      if (!error) {
        try {
          WriteBytesAtomically(SpillPath(job.sequence), *job.record, Sync::kNone);  // a cache
          written = true;
        } catch (...) {
          error = std::current_exception();
        }
      }
      std::lock_guard<std::mutex> lock(mutex);
      ImageItem& item = items[job.sequence];
      item.spill_pending = false;
      pending_bytes -= job.record->size();
      if (written) {
        item.record.reset();
        item.info.spilled = true;
        memory_bytes -= job.record->size();
        spilled_bytes += job.record->size();
        ++spill_writes;
      }
    }
    if (error) std::rethrow_exception(error);
  }

  // Under `mutex`: the next sequence number's item (the record is counted in memory).
  void AppendItem(ImageItem item) {
    item.info.sequence = items.size();
    memory_bytes += item.record->size();
    items.push_back(std::move(item));
  }

  // Under `mutex`. Throws std::invalid_argument when `id` would not be the newest keyframe.
  void CheckNewId(KeyframeId id) const {
    if (!entries.empty() && !(entries.back().info.id < id)) {
      throw std::invalid_argument("KeyframeStore::Add: keyframe id " + std::to_string(id.value()) +
                                  " is not greater than the last stored id " +
                                  std::to_string(entries.back().info.id.value()));
    }
  }

  // The record of one fused frame, read from the spill file when spilled; `file` names it.
  std::shared_ptr<const std::string> Record(std::size_t sequence, std::string* file) const {
    std::shared_ptr<const std::string> record;
    {
      std::lock_guard<std::mutex> lock(mutex);
      record = Item(sequence).record;
      // A spilled record's file is complete before the record is freed and stays until the
      // store is destroyed, so it can be read without the lock.
      if (!record) *file = SpillPath(sequence);
    }
    if (!record) {
      record = std::make_shared<const std::string>(ReadFileBytes(*file));
      std::lock_guard<std::mutex> lock(mutex);
      ++spill_reads;
    } else {
      *file = "fused frame " + std::to_string(sequence) + " (in memory)";
    }
    return record;
  }

  // Without `mutex`: `info` with the observations and features of its record (read from the
  // spill file when spilled).
  KeyframeInfo WithMetadata(KeyframeInfo info) const {
    std::string file;
    const std::shared_ptr<const std::string> record = Record(info.sequence, &file);
    DecodeMetadata(*record, file, &info);
    return info;
  }

  // Compresses `images` (outside the lock), appends the item under the next sequence number with
  // the keyframe `entry` (null for a frame that is not a keyframe) and its `metadata` section,
  // then spills while over budget. The record holds its sequence number: when a concurrent Append
  // took the number during the compression, it is compressed again under the new one. Throws as Add
  // / AddFrame document.
  std::size_t Append(ImageItem item, const KeyframeImages& images, Entry* entry,
                     const std::string& metadata = std::string()) {
    std::size_t sequence = 0;
    std::vector<SpillJob> jobs;
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        // Checked first, before the costly compression, and again at the insertion.
        if (entry != nullptr) {
          CheckNewId(entry->info.id);
        } else {
          Find(item.info.reference);  // throws std::out_of_range for an unknown keyframe
        }
        if (item.record && items.size() == sequence) {
          item.info.image_bytes = item.record->size();
          AppendItem(std::move(item));
          if (entry != nullptr) {
            entry->info.sequence = sequence;
            entries.push_back(std::move(*entry));
          }
          jobs = PickSpills();
          break;
        }
        sequence = items.size();
      }
      item.record = std::make_shared<const std::string>(
          EncodeRecord(sequence, images, options, metadata, &item.info.depth_quantum_m));
      item.metadata_bytes = metadata.size();
    }
    WriteSpills(jobs);
    return sequence;
  }
};

KeyframeStore::KeyframeStore(const KeyframeStoreOptions& options)
    : state_(std::make_unique<State>()) {
  options.Check();
  state_->options = options;
  if (options.memory_budget_mb > 0.0) {
    state_->spill_folder = MakeSpillFolder(options.spill_dir);
    std::error_code ec;
    fs::remove_all(state_->spill_folder, ec);  // a stale folder of a dead process with our pid
    EnsureDirectory(state_->spill_folder);
  }
}

KeyframeStore::~KeyframeStore() {
  if (state_ && !state_->spill_folder.empty()) {
    std::error_code ec;
    fs::remove_all(state_->spill_folder, ec);  // best effort: spill files are a cache
  }
}

KeyframeStore::KeyframeStore(KeyframeStore&&) noexcept = default;

KeyframeStore& KeyframeStore::operator=(KeyframeStore&& other) noexcept {
  if (this != &other) {
    KeyframeStore old(std::move(*this));  // removes our spill folder
    state_ = std::move(other.state_);
  }
  return *this;
}

const KeyframeStoreOptions& KeyframeStore::options() const { return state_->options; }

void KeyframeStore::Add(Keyframe kf) {
  if (!kf.id.valid()) throw std::invalid_argument("KeyframeStore::Add: invalid keyframe id");
  CheckImages(kf.images, "Add");
  if (kf.features.descriptors.rows != 0 &&
      static_cast<std::size_t>(kf.features.descriptors.rows) != kf.features.keypoints.size()) {
    throw std::invalid_argument("KeyframeStore::Add: one descriptor row per keypoint expected");
  }
  for (auto& o : kf.observations) {
    if (!o.keyframe.valid()) {
      o.keyframe = kf.id;
    } else if (o.keyframe != kf.id) {
      throw std::invalid_argument("KeyframeStore::Add: observation of keyframe " +
                                  std::to_string(o.keyframe.value()) + " in keyframe " +
                                  std::to_string(kf.id.value()));
    }
  }
  Entry entry;
  KeyframeInfo& info = entry.info;
  info.id = kf.id;
  info.frame = kf.frame;
  info.t_ns = kf.t_ns;
  info.T_w_c = kf.T_w_c;
  info.T_w_c_initial = kf.T_w_c;
  info.covariance = kf.covariance;
  info.covariance_ok = kf.covariance_ok;
  const std::string metadata = EncodeMetadata(kf.observations, kf.features);
  ImageItem item;
  item.info.frame = kf.frame;
  item.info.t_ns = kf.t_ns;
  item.info.reference = kf.id;
  item.info.is_keyframe = true;
  state_->Append(std::move(item), kf.images, &entry, metadata);
}

std::size_t KeyframeStore::AddFrame(FrameId frame, TimeNs t_ns, KeyframeId reference,
                                    const Pose& T_ref_c, const KeyframeImages& images) {
  CheckImages(images, "AddFrame");
  ImageItem item;
  item.info.frame = frame;
  item.info.t_ns = t_ns;
  item.info.reference = reference;
  item.info.T_ref_c = T_ref_c;
  return state_->Append(std::move(item), images, nullptr);
}

std::size_t KeyframeStore::size() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->entries.size();
}

std::size_t KeyframeStore::fused_frames() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->items.size();
}

std::vector<KeyframeId> KeyframeStore::Ids() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  std::vector<KeyframeId> ids;
  ids.reserve(state_->entries.size());
  for (const auto& e : state_->entries) ids.push_back(e.info.id);
  return ids;
}

KeyframeInfo KeyframeStore::Info(KeyframeId id) const {
  KeyframeInfo info;
  {
    std::lock_guard<std::mutex> lock(state_->mutex);
    info = state_->Describe(state_->Find(id));
  }
  return state_->WithMetadata(std::move(info));
}

std::vector<KeyframeInfo> KeyframeStore::AllInfo() const {
  std::vector<KeyframeInfo> infos;
  {
    std::lock_guard<std::mutex> lock(state_->mutex);
    infos.reserve(state_->entries.size());
    for (const auto& e : state_->entries) infos.push_back(state_->Describe(e));
  }
  for (auto& info : infos) info = state_->WithMetadata(std::move(info));
  return infos;
}

std::vector<FusedFrameInfo> KeyframeStore::FusedFrames(std::size_t from) const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  std::vector<FusedFrameInfo> infos;
  for (std::size_t i = from; i < state_->items.size(); ++i) infos.push_back(state_->items[i].info);
  return infos;
}

std::shared_ptr<const KeyframeImages> KeyframeStore::Images(KeyframeId id) const {
  std::size_t sequence = 0;
  {
    std::lock_guard<std::mutex> lock(state_->mutex);
    sequence = state_->Find(id).info.sequence;
  }
  return FusedImages(sequence);
}

std::shared_ptr<const KeyframeImages> KeyframeStore::FusedImages(std::size_t sequence) const {
  std::string file;
  const std::shared_ptr<const std::string> record = state_->Record(sequence, &file);
  return std::make_shared<const KeyframeImages>(DecodeRecord(*record, sequence, file));
}

Pose KeyframeStore::T_w_c(KeyframeId id) const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->Find(id).info.T_w_c;
}

Pose KeyframeStore::T_w_c_initial(KeyframeId id) const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->Find(id).info.T_w_c_initial;
}

std::uint64_t KeyframeStore::pose_version() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->pose_version;
}

std::uint64_t KeyframeStore::SetPoses(const std::vector<std::pair<KeyframeId, Pose>>& poses) {
  std::lock_guard<std::mutex> lock(state_->mutex);
  std::vector<Entry*> targets;
  targets.reserve(poses.size());
  for (const auto& [id, T_w_c] : poses) targets.push_back(&state_->Find(id));  // throws first
  if (targets.empty()) return state_->pose_version;
  const std::uint64_t version = ++state_->pose_version;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    targets[i]->info.T_w_c = poses[i].second;
    targets[i]->info.pose_version = version;
  }
  return version;
}

std::vector<std::pair<KeyframeId, Pose>> KeyframeStore::Poses(std::uint64_t* version) const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  std::vector<std::pair<KeyframeId, Pose>> poses;
  poses.reserve(state_->entries.size());
  for (const auto& e : state_->entries) poses.emplace_back(e.info.id, e.info.T_w_c);
  if (version != nullptr) *version = state_->pose_version;
  return poses;
}

std::vector<std::pair<KeyframeId, std::pair<Matrix6d, bool>>> KeyframeStore::Covariances() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  std::vector<std::pair<KeyframeId, std::pair<Matrix6d, bool>>> out;
  out.reserve(state_->entries.size());
  for (const auto& e : state_->entries) {
    out.emplace_back(e.info.id, std::make_pair(e.info.covariance, e.info.covariance_ok));
  }
  return out;
}

void KeyframeStore::SetCovariance(KeyframeId id, const Matrix6d& covariance) {
  std::lock_guard<std::mutex> lock(state_->mutex);
  Entry& e = state_->Find(id);
  e.info.covariance = covariance;
  e.info.covariance_ok = true;
}

KeyframeStore::Stats KeyframeStore::stats() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  Stats s;
  s.keyframes = state_->entries.size();
  s.fused_frames = state_->items.size();
  std::size_t metadata_bytes = 0;
  for (const auto& item : state_->items) {
    if (item.record) metadata_bytes += item.metadata_bytes;
  }
  s.metadata_mb = BytesToMb(static_cast<double>(metadata_bytes));
  for (const auto& item : state_->items) {
    if (item.record) {
      ++s.in_memory;
    } else {
      ++s.spilled;
    }
  }
  s.memory_mb = BytesToMb(static_cast<double>(state_->memory_bytes));
  s.spilled_mb = BytesToMb(static_cast<double>(state_->spilled_bytes));
  s.spill_reads = state_->spill_reads;
  s.spill_writes = state_->spill_writes;
  return s;
}

void KeyframeStore::Save(const std::string& dir, const std::string& previous_dir) const {
  std::lock_guard<std::mutex> save_lock(state_->save_mutex);
  WriteSnapshot(TakeSnapshot(), dir, previous_dir);
}

KeyframeStore::Snapshot KeyframeStore::TakeSnapshot() const {
  Snapshot snapshot;
  std::lock_guard<std::mutex> lock(state_->mutex);
  snapshot.pose_version = state_->pose_version;
  snapshot.keyframes.reserve(state_->entries.size());
  for (const auto& e : state_->entries) snapshot.keyframes.push_back(e.info);
  snapshot.fused.reserve(state_->items.size());
  snapshot.records.reserve(state_->items.size());
  snapshot.spill_files.reserve(state_->items.size());
  for (const auto& item : state_->items) {
    snapshot.fused.push_back(item.info);
    snapshot.records.push_back(item.record);
    snapshot.spill_files.push_back(item.record ? std::string()
                                               : state_->SpillPath(item.info.sequence));
  }
  return snapshot;
}

void KeyframeStore::WriteSnapshot(const Snapshot& snapshot, const std::string& dir,
                                  const std::string& previous_dir) {
  const std::vector<KeyframeInfo>& keyframes = snapshot.keyframes;
  const std::vector<FusedFrameInfo>& fused = snapshot.fused;
  EnsureDirectory(dir);
  const std::string tmp = dir + "/tmp";
  std::error_code ec;
  fs::remove_all(tmp, ec);  // left by a crashed Save
  if (ec) throw InputError(tmp, "cannot remove the stale temporary checkpoint: " + ec.message());
  EnsureDirectory(tmp);

  Writer manifest;
  manifest.Magic(kManifestMagic, kFormatVersion);
  manifest.Pod<std::uint64_t>(snapshot.pose_version);
  manifest.Pod<std::uint64_t>(keyframes.size());
  for (const auto& info : keyframes) WriteInfo(info, &manifest);
  manifest.Pod<std::uint64_t>(fused.size());
  std::string previous;  // the folder of the earlier checkpoint, if any
  try {
    previous = CurrentCheckpointFolder(previous_dir.empty() ? dir : previous_dir);
  } catch (const InputError&) {
    // none yet: every record is written
  }
  auto link = [](const std::string& from, const std::string& to, std::size_t size) {
    std::error_code e;
    if (fs::file_size(from, e) != size || e) return false;
    fs::create_hard_link(from, to, e);
    return !e;
  };
  for (std::size_t i = 0; i < fused.size(); ++i) {
    const std::string file = tmp + "/" + RecordFileName(i);
    const std::size_t size = fused[i].image_bytes;
    // Load verifies the hash and the sequence of every record, linked or written.
    if (!previous.empty() && link(previous + "/" + RecordFileName(i), file, size)) {
    } else if (snapshot.records[i]) {
      WriteBytesAtomically(file, *snapshot.records[i]);
    } else if (!link(snapshot.spill_files[i], file, size)) {
      const std::string bytes = ReadFileBytes(snapshot.spill_files[i]);
      VerifyRecord(bytes, i, snapshot.spill_files[i]);
      WriteBytesAtomically(file, bytes);
    }
    WriteFusedInfo(fused[i], &manifest);
  }
  WriteBytesAtomically(tmp + "/" + kManifestFile, manifest.Finish());

  CommitCheckpointFolder(dir, tmp);
}

KeyframeStore KeyframeStore::Load(const std::string& dir, const KeyframeStoreOptions& options) {
  KeyframeStore store(options);
  const std::string folder = CurrentCheckpointFolder(dir);
  const std::string manifest_file = folder + "/" + kManifestFile;
  const std::string manifest = ReadFileBytes(manifest_file);
  Reader r(manifest, manifest_file);
  r.Magic(kManifestMagic, kFormatVersion, "keyframe store checkpoint");
  const auto pose_version = r.Pod<std::uint64_t>();
  State& state = *store.state_;
  const std::size_t count = r.Count(8 * 3 + 8 * 24);
  for (std::size_t i = 0; i < count; ++i) {
    Entry entry;
    entry.info = ReadInfo(&r);
    if (!entry.info.id.valid() ||
        (!state.entries.empty() && !(state.entries.back().info.id < entry.info.id))) {
      r.Fail("keyframe ids are not strictly increasing at keyframe " +
             std::to_string(entry.info.id.value()));
    }
    if (entry.info.pose_version > pose_version) r.Fail("keyframe pose version above the store's");
    state.entries.push_back(std::move(entry));
  }
  const std::size_t fused_count = r.Count(kFusedInfoBytes);
  for (std::size_t i = 0; i < fused_count; ++i) {
    ImageItem item;
    item.info = ReadFusedInfo(&r);
    if (item.info.sequence != i) r.Fail("fused frame " + std::to_string(i) + " out of order");
    try {
      std::lock_guard<std::mutex> lock(state.mutex);
      const Entry& reference = state.Find(item.info.reference);
      if (item.info.is_keyframe && reference.info.sequence != i) {
        r.Fail("keyframe " + std::to_string(item.info.reference.value()) +
               " does not name fused frame " + std::to_string(i));
      }
    } catch (const std::out_of_range&) {
      r.Fail("fused frame " + std::to_string(i) + " refers to an unknown keyframe");
    }
    const std::string record_file = folder + "/" + RecordFileName(i);
    auto record = std::make_shared<const std::string>(ReadFileBytes(record_file));
    if (record->size() != item.info.image_bytes) {
      throw InputError(record_file, std::to_string(record->size()) +
                                        " bytes, the checkpoint says " +
                                        std::to_string(item.info.image_bytes));
    }
    VerifyRecord(*record, i, record_file);
    item.metadata_bytes = MetadataBytes(*record, i);
    if (item.info.is_keyframe && item.metadata_bytes == 0) {
      throw InputError(record_file, "keyframe record without observations and features");
    }
    item.record = std::move(record);
    std::vector<SpillJob> jobs;
    {
      std::lock_guard<std::mutex> lock(state.mutex);
      state.AppendItem(std::move(item));
      jobs = state.PickSpills();  // the budget holds while loading
    }
    state.WriteSpills(jobs);
  }
  for (const Entry& e : state.entries) {
    if (e.info.sequence >= state.items.size() || !state.items[e.info.sequence].info.is_keyframe) {
      r.Fail("keyframe " + std::to_string(e.info.id.value()) + " has no images");
    }
  }
  r.ExpectEnd();
  state.pose_version = pose_version;
  return store;
}

}  // namespace dg::pipeline
