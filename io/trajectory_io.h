#pragma once
// Trajectory files: KITTI (12 numbers per line), KITTI with a leading timestamp (13), TUM
// (t tx ty tz qx qy qz qw), EuRoC ASL csv (t_ns, p, q_wxyz, ...) and a times file (KITTI
// times.txt). Readers validate every line and throw InputError naming the file and line; writers go
// through WriteFileAtomically. Formats in docs/datasets.md.

#include <string>
#include <vector>

#include "core/pose.h"
#include "core/time.h"
#include "core/trajectory.h"

namespace dg {

enum class TrajectoryFormat {
  kAuto,          ///< detect from the file (DetectTrajectoryFormat); reading only
  kKitti,         ///< 12 numbers: row-major 3x4 [R | t], no time
  kKittiStamped,  ///< 13 numbers: time in seconds, then the 12 of kKitti
  kTum,           ///< 8 fields: time in seconds, tx ty tz, qx qy qz qw
  kEuroc,         ///< csv: time in ns, p_x p_y p_z, q_w q_x q_y q_z, then any further columns
};

/// "auto", "kitti", "kitti_stamped", "tum", "euroc".
const char* TrajectoryFormatName(TrajectoryFormat format);
/// Inverse of TrajectoryFormatName; throws InputError(key "trajectory format") for an unknown name.
TrajectoryFormat ParseTrajectoryFormat(const std::string& name);

struct TrajectoryReadOptions {
  TrajectoryFormat format = TrajectoryFormat::kAuto;
  /// kKitti only: a file with one time in seconds per line (KITTI times.txt), one per pose.
  std::string times_path;
  /// kKitti without times_path: pose i gets t = i * frame_period_s.
  double frame_period_s = 0.1;
  double rotation_tolerance = kRotationTolerance;  ///< on |R^T R - I| for 3x4 matrices
  double quaternion_tolerance = 1e-3;              ///< on ||q| - 1| for TUM / EuRoC
  /// Throw when timestamps are not strictly increasing (duplicates included).
  bool require_increasing = true;
  /// Drop a pose whose timestamp equals its predecessor's (keeping the first) instead of throwing;
  /// decreasing timestamps still throw. For evaluating real files that repeat timestamps.
  bool drop_duplicate_timestamps = false;
};

/// What ReadTrajectory found besides the poses.
struct TrajectoryFileInfo {
  TrajectoryFormat format = TrajectoryFormat::kAuto;  ///< the format read (detected if kAuto)
  bool has_timestamps = false;         ///< false: plain KITTI without a times file (t = i * period)
  std::vector<int> lines;              ///< 1-based file line of each pose
  std::size_t duplicates_dropped = 0;  ///< with drop_duplicate_timestamps
};

/// Detects the format from the first data line: a comma → EuRoC; 12 numbers → KITTI; 13 → KITTI
/// stamped; 8 → TUM. Throws InputError(path, line) otherwise, or when the file has no data line.
TrajectoryFormat DetectTrajectoryFormat(const std::string& path);

/// Reads a trajectory. Throws InputError(path, line) for a malformed line (wrong field count, a
/// token that is not a number, NaN / inf, a rotation that is not orthonormal, a quaternion that is
/// not unit length), for timestamps that are not strictly increasing, and for a times file whose
/// count differs from the pose count.
Trajectory ReadTrajectory(const std::string& path, const TrajectoryReadOptions& options = {},
                          TrajectoryFileInfo* info = nullptr);

/// Reads a times file (one time in seconds per line, '#' comments allowed), strictly increasing.
/// `lines`, if given, receives the 1-based line of each entry.
std::vector<TimeNs> ReadTimesFile(const std::string& path, std::vector<int>* lines = nullptr);

/// Parses a time in seconds exactly to ns when written in plain decimal notation
/// ("1305031102.160407"), through double otherwise ("1.403715529e+09"). Throws InputError(path,
/// line) naming `what` for a token that is not a finite number or out of the int64 ns range.
TimeNs ParseSecondsToNs(const std::string& token, const std::string& path, int line,
                        const std::string& what);

/// Formats t_ns as seconds with 9 decimals, exactly ("1305031102.160407000").
std::string FormatNsAsSeconds(TimeNs t_ns);

/// Writes `trajectory` in `format` (not kAuto) through WriteFileAtomically. Poses are printed with
/// 9 significant digits (%.9g), times exactly to the ns. kKitti drops the times; write them with
/// WriteTimesFile. Throws InputError(path) when the file cannot be written.
void WriteTrajectory(const std::string& path, const Trajectory& trajectory,
                     TrajectoryFormat format);
/// One time in seconds per line (KITTI times.txt).
void WriteTimesFile(const std::string& path, const Trajectory& trajectory);

}  // namespace dg
