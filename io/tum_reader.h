#pragma once
// TUM RGB-D / ICL-NUIM folder (docs/datasets.md "TUM"): rgb.txt and depth.txt ("timestamp path"
// lines) or associations.txt ("t_rgb rgb t_depth depth"), optional groundtruth.txt (TUM format)
// and camera.txt. Depth is a 16-bit PNG with z = v / 5000 (ALGORITHMS.md §1).

#include <optional>
#include <string>
#include <vector>

#include "io/dataset_reader.h"

namespace dg {

/// Intrinsics of a named preset (tum_fr1, tum_fr2, tum_fr3, icl_nuim; all 640x480), or nullopt.
std::optional<Camera> TumCameraPreset(const std::string& name);

/// One entry of a TUM list file ("timestamp path").
struct TumListEntry {
  TimeNs t_ns = 0;
  std::string path;  ///< as written in the file (relative to the dataset folder)
  int line = 0;
};

/// Reads rgb.txt / depth.txt: two fields per line, '#' comments, strictly increasing times.
std::vector<TumListEntry> ReadTumList(const std::string& path);

/// Pairs `a` and `b` (both sorted by time) as TUM's associate.py does: candidate pairs with
/// |t_a - t_b| <= tolerance_ns, taken greedily by increasing |dt|, each entry used at most once.
/// Returns (index in a, index in b) sorted by index in b.
std::vector<std::pair<std::size_t, std::size_t>> AssociateByTime(const std::vector<TumListEntry>& a,
                                                                 const std::vector<TumListEntry>& b,
                                                                 TimeNs tolerance_ns);

class TumReader final : public DatasetReader {
 public:
  /// Validates the lists, associations, ground truth and intrinsics, and decodes the first frame.
  explicit TumReader(const std::string& folder, const DatasetOptions& options = {});

  const DatasetInfo& Info() const override { return info_; }
  Frame Read(std::size_t index) const override;
  std::optional<Trajectory> Poses() const override { return poses_; }

 private:
  struct Item {
    TimeNs t_ns = 0;  // depth time: the frame's time
    std::string rgb_path;
    std::string depth_path;
  };
  Frame Decode(std::size_t index) const;

  DatasetOptions options_;
  DatasetInfo info_;
  std::vector<Item> items_;
  std::optional<Trajectory> poses_;  // one per frame when groundtruth exists
  Frame first_frame_;
};

}  // namespace dg
