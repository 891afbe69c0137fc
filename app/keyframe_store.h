#pragma once
// The keyframe store (DESIGN.md "One frame's path" step 4, docs/architecture.md "Keyframe
// store"): every keyframe's depth, colour, pose, pose covariance, BA observations and features,
// and the images of every other fused frame tied to its reference keyframe (issue 6: every frame
// read is in the refreshed map). The mapping thread adds keyframes (Add) and frames (AddFrame);
// the bundle-adjustment thread reads observations and poses and writes corrected poses back
// (SetPoses, SetCovariance); the refresh thread re-fuses the stored depth with the corrected
// poses (FusedFrames, FusedImages, Poses). Fused frames are numbered in the order they were
// added (their sequence), keyframes and other frames alike.
//
// Thread safety (by design): every public method may be called from any thread at any time,
// except construction, destruction, move and Load. One mutex guards the state; it is held only for
// bookkeeping and copies, never across image compression, decompression or file I/O. Every method
// returns copies (deep copies of cv::Mat fields) or `std::shared_ptr<const ...>` to data that is
// never modified afterwards, so a caller never shares mutable state with the store or another
// thread. Add copies what it keeps, so the caller may reuse its buffers.
//
// Memory: each fused frame is one immutable record: its images compressed (depth as a 16-bit PNG
// of round(z / quantum), colour as a lossless PNG) and, for a keyframe, its observations and
// features. When the records in memory exceed `memory_budget_mb`, the oldest are written to a
// spill file and freed; Images() and Info() read them back. Only poses, covariances and
// bookkeeping (~0.5 kB per keyframe, ~0.2 kB per frame) stay in memory outside the budget, so a
// long run's store is bounded by the budget (docs/benchmarks.md "11 laps"). Spill files
// are a cache: they live in a folder of their own under spill_dir (one per store, so two stores
// on the same spill_dir never collide) that the destructor removes. Save / Load are the
// checkpoint for `--resume`.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/ids.h"
#include "core/pose.h"
#include "core/time.h"
#include "optimization/bundle_adjustment.h"
#include "tracking/keyframe_features.h"

namespace dg::pipeline {

using optimization::Matrix6d;

struct KeyframeStoreOptions {
  /// Records (compressed images; keyframes' observations and features) kept in memory, MB (2^20
  /// bytes); beyond it the oldest are spilled to spill_dir (0 = never spill).
  double memory_budget_mb = 1024;
  /// Folder for spill files; required when memory_budget_mb > 0, created if missing.
  std::string spill_dir;
  /// Depth is stored as uint16 multiples of this, metres (16-bit PNG); a keyframe whose largest
  /// depth does not fit uses max_depth / 65535 instead (stored per keyframe).
  double depth_quantum_m = 0.001;
  /// zlib level of the PNGs, 0 (fastest, largest) .. 9 (slowest, smallest); lossless at every
  /// level.
  int png_compression_level = 1;

  /// Throws InputError naming the key (keyframes.<field>) when a value is out of range.
  void Check() const;
};

/// A keyframe's images, decompressed.
struct KeyframeImages {
  cv::Mat depth;  ///< CV_32FC1, metres, NaN = invalid; may be empty
  cv::Mat color;  ///< CV_8UC3 (BGR) or empty
};

/// What the mapping thread hands to Add.
struct Keyframe {
  KeyframeId id;                           ///< strictly increasing from one Add to the next
  FrameId frame;                           ///< the frame this keyframe was made from
  TimeNs t_ns = 0;                         ///< timestamp, ns
  Pose T_w_c = Pose::Identity();           ///< camera-to-world at insertion (VO or supplied)
  Matrix6d covariance = Matrix6d::Zero();  ///< tracker's pose covariance (rad, m; pose_manifold.h)
  bool covariance_ok = false;              ///< covariance is meaningful
  KeyframeImages images;                   ///< depth (+ colour) to re-fuse
  std::vector<optimization::BaObservation> observations;  ///< keyframe field = id (or unset)
  tracking::KeyframeFeatures features;                    ///< for place recognition (issue 6)
};

/// A fused frame's place in the store: a keyframe's own images, or a frame tied to a keyframe.
struct FusedFrameInfo {
  std::size_t sequence = 0;         ///< 0, 1, ... in the order the frames were added
  FrameId frame;                    ///< the dataset frame
  TimeNs t_ns = 0;                  ///< timestamp, ns
  KeyframeId reference;             ///< the keyframe itself, or the frame's reference keyframe
  bool is_keyframe = false;         ///< the images of keyframe `reference`
  Pose T_ref_c = Pose::Identity();  ///< camera-to-reference (odometry); identity for a keyframe
  double depth_quantum_m = 0.0;     ///< quantum of the stored depth, metres (0: no depth)
  std::size_t image_bytes = 0;      ///< size of its record (images, a keyframe's metadata), bytes
  bool spilled = false;             ///< the record is in a spill file, not in memory
};

/// Everything the store knows about a keyframe except its images.
struct KeyframeInfo {
  KeyframeId id;                           ///< keyframe id
  FrameId frame;                           ///< the frame it was made from
  TimeNs t_ns = 0;                         ///< timestamp, ns
  Pose T_w_c = Pose::Identity();           ///< current camera-to-world (after the last SetPoses)
  Pose T_w_c_initial = Pose::Identity();   ///< camera-to-world as added
  std::uint64_t pose_version = 0;          ///< store version that last set T_w_c; 0 = as added
  Matrix6d covariance = Matrix6d::Zero();  ///< pose covariance (rad, m)
  bool covariance_ok = false;              ///< covariance is meaningful
  std::vector<optimization::BaObservation> observations;  ///< BA observations of this keyframe
  tracking::KeyframeFeatures features;                    ///< deep copy (descriptors cloned)
  std::size_t sequence = 0;                               ///< its images' fused-frame sequence
  double depth_quantum_m = 0.0;  ///< quantum of the stored depth, metres (0: no depth)
  std::size_t image_bytes = 0;   ///< size of its record (images and metadata), bytes
  bool spilled = false;          ///< the record is in a spill file, not in memory
};

class KeyframeStore {
 public:
  /// Calls options.Check() and creates the spill folder when spilling is possible.
  explicit KeyframeStore(const KeyframeStoreOptions& options);
  ~KeyframeStore();  ///< removes this store's spill files
  /// Moves are single-threaded; a moved-from store may only be destroyed or assigned to.
  KeyframeStore(KeyframeStore&&) noexcept;
  KeyframeStore& operator=(KeyframeStore&&) noexcept;  ///< frees this store's spill files first
  KeyframeStore(const KeyframeStore&) = delete;
  KeyframeStore& operator=(const KeyframeStore&) = delete;

  /// Compresses and stores a keyframe, then spills the oldest images while over budget. Throws
  /// std::invalid_argument when the id is invalid or not greater than every stored id, when an
  /// image has the wrong type, or when an observation names another keyframe (observations with an
  /// unset keyframe get `id`); InputError(file) when a spill file cannot be written (the keyframe
  /// is stored, its images stay in memory).
  void Add(Keyframe kf);
  /// Compresses and stores the images of a fused frame that is not a keyframe, tied to the stored
  /// keyframe `reference` by the odometry pose T_ref_c (its map pose is T_w_ref T_ref_c), and
  /// returns its sequence. Spills as Add does. Throws std::out_of_range for an unknown reference,
  /// std::invalid_argument for a wrong image type, InputError as Add.
  std::size_t AddFrame(FrameId frame, TimeNs t_ns, KeyframeId reference, const Pose& T_ref_c,
                       const KeyframeImages& images);

  /// Stored keyframes.
  std::size_t size() const;
  /// Stored fused frames (keyframes included): the next sequence number.
  std::size_t fused_frames() const;
  /// Fused frames with sequence >= from, by sequence (one consistent snapshot).
  std::vector<FusedFrameInfo> FusedFrames(std::size_t from = 0) const;
  /// A fused frame's images, as Images() for a keyframe. Throws std::out_of_range for an unknown
  /// sequence, InputError naming the spill file.
  std::shared_ptr<const KeyframeImages> FusedImages(std::size_t sequence) const;
  /// Stored ids, increasing.
  std::vector<KeyframeId> Ids() const;
  /// Observations and features are decoded from the keyframe's record (read from its spill file
  /// when spilled). Throws std::out_of_range for an unknown id, InputError naming the spill file.
  KeyframeInfo Info(KeyframeId id) const;
  /// Every keyframe by increasing id (poses: one consistent snapshot); reads every spilled
  /// record: for a resume, not per frame.
  std::vector<KeyframeInfo> AllInfo() const;
  /// Decompressed images, decoded afresh on each call (a few ms for a VGA depth + colour pair);
  /// reads the spill file when spilled. Throws std::out_of_range for an unknown id, InputError
  /// naming the spill file when it is missing or corrupt.
  std::shared_ptr<const KeyframeImages> Images(KeyframeId id) const;
  /// Current pose. Throws std::out_of_range for an unknown id.
  Pose T_w_c(KeyframeId id) const;
  /// Pose as added. Throws std::out_of_range for an unknown id.
  Pose T_w_c_initial(KeyframeId id) const;

  /// Number of SetPoses calls that changed poses; 0 until the first one.
  std::uint64_t pose_version() const;
  /// Replaces the poses of the listed keyframes all at once and returns the new version. An unknown
  /// id throws std::out_of_range and changes nothing; an empty list changes nothing and returns the
  /// current version.
  std::uint64_t SetPoses(const std::vector<std::pair<KeyframeId, Pose>>& poses);
  /// Current poses by increasing id, and (when non-null) the version they belong to.
  std::vector<std::pair<KeyframeId, Pose>> Poses(std::uint64_t* version = nullptr) const;
  /// Every keyframe's pose covariance by increasing id (zero and false when not meaningful).
  std::vector<std::pair<KeyframeId, std::pair<Matrix6d, bool>>> Covariances() const;
  /// Sets a keyframe's pose covariance (covariance_ok = true). Throws std::out_of_range.
  void SetCovariance(KeyframeId id, const Matrix6d& covariance);

  struct Stats {
    std::size_t keyframes = 0;     ///< stored keyframes
    std::size_t fused_frames = 0;  ///< stored fused frames, keyframes included
    std::size_t in_memory = 0;     ///< fused frames whose compressed images are in memory
    std::size_t spilled = 0;       ///< fused frames whose images are in spill files
    double memory_mb = 0.0;        ///< record bytes in memory, MB (2^20 bytes)
    double spilled_mb = 0.0;       ///< record bytes in spill files, MB
    double metadata_mb = 0.0;      ///< of memory_mb: keyframes' observations and features, MB
    std::size_t spill_reads = 0;   ///< Images() calls served from a spill file
    std::size_t spill_writes = 0;  ///< spill files written
  };
  Stats stats() const;

  /// Checkpoint for `--resume`: writes every keyframe (images, poses, versions, covariances,
  /// observations, features) and fused frame into dir/tmp, renames it to dir/ckpt_<n>, then
  /// atomically replaces dir/CURRENT (which names the checkpoint folder) and removes older
  /// checkpoint folders. A crash at any point leaves the previous checkpoint readable. No fsync: a
  /// power loss may lose it. Adds and pose updates racing with Save are either in the checkpoint or
  /// not, never half. Throws InputError naming the file that cannot be written.
  /// Image records never change once stored, so a record is hard-linked instead of written when
  /// the checkpoint named by `previous_dir`/CURRENT (an earlier Save of this store, "" = none;
  /// `dir` itself by default) or the spill folder holds it already: a checkpoint writes only the
  /// frames added since the last one.
  void Save(const std::string& dir, const std::string& previous_dir = "") const;

  /// What Save writes, in two steps so that the write can happen on another thread: TakeSnapshot
  /// copies the state under the store's lock (keyframe infos without observations and features,
  /// which are in the records; records shared, never modified), WriteSnapshot writes it as Save
  /// does. Adds and pose updates after TakeSnapshot are not in it. Save(dir, previous) ==
  /// WriteSnapshot(TakeSnapshot(), dir, previous). The spill files a snapshot names live as long as
  /// the store: write it before the store is destroyed.
  struct Snapshot {
    std::uint64_t pose_version = 0;
    std::vector<KeyframeInfo> keyframes;
    std::vector<FusedFrameInfo> fused;
    /// Per fused frame: its compressed images, or null when they are in spill_files[i].
    std::vector<std::shared_ptr<const std::string>> records;
    std::vector<std::string> spill_files;
  };
  Snapshot TakeSnapshot() const;
  static void WriteSnapshot(const Snapshot& snapshot, const std::string& dir,
                            const std::string& previous_dir = "");
  /// A new store with the content of the checkpoint in `dir` (see Save) and the given options
  /// (spilling follows the new budget). Throws InputError naming the file when dir/CURRENT or a
  /// checkpoint file is missing, truncated or corrupt (checksums are verified).
  static KeyframeStore Load(const std::string& dir, const KeyframeStoreOptions& options);

  const KeyframeStoreOptions& options() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace dg::pipeline
