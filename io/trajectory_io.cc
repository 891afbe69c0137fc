#include "io/trajectory_io.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <ostream>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_file.h"
#include "io/text_file.h"

namespace dg {

const char* TrajectoryFormatName(TrajectoryFormat format) {
  switch (format) {
    case TrajectoryFormat::kAuto:
      return "auto";
    case TrajectoryFormat::kKitti:
      return "kitti";
    case TrajectoryFormat::kKittiStamped:
      return "kitti_stamped";
    case TrajectoryFormat::kTum:
      return "tum";
    case TrajectoryFormat::kEuroc:
      return "euroc";
  }
  return "?";
}

TrajectoryFormat ParseTrajectoryFormat(const std::string& name) {
  for (TrajectoryFormat f :
       {TrajectoryFormat::kAuto, TrajectoryFormat::kKitti, TrajectoryFormat::kKittiStamped,
        TrajectoryFormat::kTum, TrajectoryFormat::kEuroc}) {
    if (name == TrajectoryFormatName(f)) return f;
  }
  throw InputError(
      ErrorContext{"", 0, "trajectory format"},
      "unknown format '" + name + "'; expected auto, kitti, kitti_stamped, tum or euroc");
}

TimeNs ParseSecondsToNs(const std::string& token, const std::string& path, int line,
                        const std::string& what) {
  // Plain decimal notation: parse digits exactly (a double has only ~240 ns resolution at 1.3e9 s).
  std::size_t i = 0;
  bool negative = false;
  if (i < token.size() && (token[i] == '+' || token[i] == '-')) negative = token[i++] == '-';
  std::string int_digits, frac_digits;
  while (i < token.size() && std::isdigit(static_cast<unsigned char>(token[i])))
    int_digits += token[i++];
  bool plain = true;
  if (i < token.size() && token[i] == '.') {
    ++i;
    while (i < token.size() && std::isdigit(static_cast<unsigned char>(token[i])))
      frac_digits += token[i++];
  }
  if (i != token.size() || (int_digits.empty() && frac_digits.empty())) plain = false;
  const std::size_t first_nonzero = int_digits.find_first_not_of('0');
  const std::string significant =
      first_nonzero == std::string::npos ? "" : int_digits.substr(first_nonzero);
  if (plain && significant.size() <= 10) {
    const long long seconds = significant.empty() ? 0 : std::stoll(significant);
    if (seconds > std::numeric_limits<TimeNs>::max() / kNsPerSecond - 1) {
      throw InputError(path, line, what + " '" + token + "' is out of range");
    }
    long long fraction = 0;
    for (std::size_t k = 0; k < 9; ++k) {
      fraction = fraction * 10 + (k < frac_digits.size() ? frac_digits[k] - '0' : 0);
    }
    if (frac_digits.size() > 9 && frac_digits[9] >= '5') ++fraction;  // round to the nearest ns
    const TimeNs ns = seconds * kNsPerSecond + fraction;
    return negative ? -ns : ns;
  }
  const double seconds = ParseDoubleToken(token, path, line, what);
  if (std::abs(seconds) > 9.2e9)
    throw InputError(path, line, what + " '" + token + "' is out of range");
  return SecondsToNs(seconds);
}

std::string FormatNsAsSeconds(TimeNs t_ns) {
  const bool negative = t_ns < 0;
  const unsigned long long magnitude = negative ? 0ULL - static_cast<unsigned long long>(t_ns)
                                                : static_cast<unsigned long long>(t_ns);
  char buffer[48];
  std::snprintf(buffer, sizeof(buffer), "%s%llu.%09llu", negative ? "-" : "",
                magnitude / static_cast<unsigned long long>(kNsPerSecond),
                magnitude % static_cast<unsigned long long>(kNsPerSecond));
  return buffer;
}

TrajectoryFormat DetectTrajectoryFormat(const std::string& path) {
  const std::vector<TextLine> lines = ReadTextLines(path);
  if (lines.empty()) throw InputError(path, "no trajectory lines (empty file or only comments)");
  const TextLine& first = lines.front();
  for (const std::string& token : first.tokens) {
    if (token.find(',') != std::string::npos) return TrajectoryFormat::kEuroc;
  }
  switch (first.tokens.size()) {
    case 12:
      return TrajectoryFormat::kKitti;
    case 13:
      return TrajectoryFormat::kKittiStamped;
    case 8:
      return TrajectoryFormat::kTum;
    default:
      throw InputError(
          path, first.number,
          "cannot detect the trajectory format: " + std::to_string(first.tokens.size()) +
              " fields (expected 12 KITTI, 13 timestamp + KITTI, 8 TUM, or "
              "comma-separated EuRoC)");
  }
}

std::vector<TimeNs> ReadTimesFile(const std::string& path, std::vector<int>* line_numbers) {
  const std::vector<TextLine> lines = ReadTextLines(path);
  std::vector<TimeNs> times;
  times.reserve(lines.size());
  if (line_numbers) line_numbers->clear();
  for (const TextLine& line : lines) {
    RequireFieldCount(path, line, 1);
    const TimeNs t = ParseSecondsToNs(line.tokens[0], path, line.number, "time");
    if (!times.empty() && t <= times.back()) {
      throw InputError(path, line.number,
                       t == times.back()
                           ? "duplicate timestamp"
                           : "timestamps are not increasing (earlier than the previous line)");
    }
    times.push_back(t);
    if (line_numbers) line_numbers->push_back(line.number);
  }
  return times;
}

Trajectory ReadTrajectory(const std::string& path, const TrajectoryReadOptions& options,
                          TrajectoryFileInfo* info) {
  const TrajectoryFormat format =
      options.format == TrajectoryFormat::kAuto ? DetectTrajectoryFormat(path) : options.format;
  TextFileOptions text_options;
  text_options.comma_separated = format == TrajectoryFormat::kEuroc;
  const std::vector<TextLine> lines = ReadTextLines(path, text_options);
  if (lines.empty()) throw InputError(path, "no poses in the file (empty or only comments)");

  Trajectory trajectory;
  std::vector<int> line_numbers;
  line_numbers.reserve(lines.size());
  for (const TextLine& line : lines) {
    TimeNs t_ns = 0;
    Pose T_w_c = Pose::Identity();
    switch (format) {
      case TrajectoryFormat::kKitti:
      case TrajectoryFormat::kKittiStamped: {
        const std::size_t offset = format == TrajectoryFormat::kKittiStamped ? 1 : 0;
        RequireFieldCount(path, line, 12 + offset);
        if (offset == 1)
          t_ns = ParseSecondsToNs(line.tokens[0], path, line.number, "field 1 (time)");
        double m[12];
        for (std::size_t k = 0; k < 12; ++k) m[k] = ParseDouble(path, line, k + offset);
        T_w_c = PoseFrom3x4(m, path, line.number, options.rotation_tolerance);
        break;
      }
      case TrajectoryFormat::kTum: {
        RequireFieldCount(path, line, 8);
        t_ns = ParseSecondsToNs(line.tokens[0], path, line.number, "field 1 (time)");
        double v[7];
        for (std::size_t k = 0; k < 7; ++k) v[k] = ParseDouble(path, line, k + 1);
        T_w_c = PoseFromTranslationQuaternion({v[0], v[1], v[2]}, v[3], v[4], v[5], v[6], path,
                                              line.number, options.quaternion_tolerance);
        break;
      }
      case TrajectoryFormat::kEuroc: {
        RequireFieldCount(path, line, 8, /*at_least=*/true);
        t_ns = ParseInt(path, line, 0);
        double v[7];
        for (std::size_t k = 0; k < 7; ++k) v[k] = ParseDouble(path, line, k + 1);
        // EuRoC order: p_x p_y p_z q_w q_x q_y q_z.
        T_w_c = PoseFromTranslationQuaternion({v[0], v[1], v[2]}, v[4], v[5], v[6], v[3], path,
                                              line.number, options.quaternion_tolerance);
        break;
      }
      case TrajectoryFormat::kAuto:
        throw std::logic_error("ReadTrajectory: format not resolved");
    }
    trajectory.Add(t_ns, T_w_c);
    line_numbers.push_back(line.number);
  }

  bool has_timestamps = format != TrajectoryFormat::kKitti;
  std::size_t duplicates = 0;
  if (format == TrajectoryFormat::kKitti) {
    if (!options.times_path.empty()) {
      const std::vector<TimeNs> times = ReadTimesFile(options.times_path);
      if (times.size() != trajectory.size()) {
        throw InputError(options.times_path, "has " + std::to_string(times.size()) + " times but " +
                                                 path + " has " +
                                                 std::to_string(trajectory.size()) + " poses");
      }
      for (std::size_t i = 0; i < times.size(); ++i) trajectory[i].t_ns = times[i];
      has_timestamps = true;
    } else {
      if (!(std::isfinite(options.frame_period_s) && options.frame_period_s > 0.0)) {
        throw InputError(ErrorContext{path, 0, "frame_period_s"}, "must be finite and positive");
      }
      for (std::size_t i = 0; i < trajectory.size(); ++i) {
        trajectory[i].t_ns = SecondsToNs(static_cast<double>(i) * options.frame_period_s);
      }
    }
  } else {
    if (options.drop_duplicate_timestamps) {
      // Real ground-truth files (TUM fr2/desk, EuRoC estimates) repeat timestamps: keep the first.
      Trajectory unique;
      std::vector<int> unique_lines;
      for (std::size_t i = 0; i < trajectory.size(); ++i) {
        if (i > 0 && trajectory[i].t_ns == trajectory[i - 1].t_ns) {
          ++duplicates;
          continue;
        }
        unique.Add(trajectory[i].t_ns, trajectory[i].T_w_c);
        unique_lines.push_back(line_numbers[i]);
      }
      trajectory = std::move(unique);
      line_numbers = std::move(unique_lines);
    }
    if (options.require_increasing) trajectory.CheckStrictlyIncreasing(path, line_numbers);
  }

  if (info) {
    info->duplicates_dropped = duplicates;
    info->format = format;
    info->has_timestamps = has_timestamps;
    info->lines = std::move(line_numbers);
  }
  return trajectory;
}

namespace {

void PrintNumber(std::ostream& out, double value) {
  char buffer[40];
  std::snprintf(buffer, sizeof(buffer), "%.9g", value);
  out << buffer;
}

void WriteKittiRow(std::ostream& out, const Pose& T) {
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      if (r + c > 0) out << ' ';
      PrintNumber(out, c < 3 ? T.linear()(r, c) : T.translation()(r));
    }
  }
}

Eigen::Quaterniond CanonicalQuaternion(const Pose& T) {
  Eigen::Quaterniond q(T.linear());
  q.normalize();
  if (q.w() < 0.0) q.coeffs() *= -1.0;  // q and -q are the same rotation; print w >= 0
  return q;
}

}  // namespace

void WriteTrajectory(const std::string& path, const Trajectory& trajectory,
                     TrajectoryFormat format) {
  if (format == TrajectoryFormat::kAuto) {
    throw std::invalid_argument("WriteTrajectory: choose a concrete format, not auto");
  }
  WriteFileAtomically(path, [&](std::ostream& out) {
    if (format == TrajectoryFormat::kTum) out << "# timestamp tx ty tz qx qy qz qw\n";
    if (format == TrajectoryFormat::kEuroc) {
      out << "#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z []\n";
    }
    for (const StampedPose& p : trajectory.poses()) {
      const Eigen::Vector3d t = p.T_w_c.translation();
      switch (format) {
        case TrajectoryFormat::kKitti:
          WriteKittiRow(out, p.T_w_c);
          break;
        case TrajectoryFormat::kKittiStamped:
          out << FormatNsAsSeconds(p.t_ns) << ' ';
          WriteKittiRow(out, p.T_w_c);
          break;
        case TrajectoryFormat::kTum: {
          const Eigen::Quaterniond q = CanonicalQuaternion(p.T_w_c);
          out << FormatNsAsSeconds(p.t_ns);
          for (double v : {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}) {
            out << ' ';
            PrintNumber(out, v);
          }
          break;
        }
        case TrajectoryFormat::kEuroc: {
          const Eigen::Quaterniond q = CanonicalQuaternion(p.T_w_c);
          out << p.t_ns;
          for (double v : {t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z()}) {
            out << ',';
            PrintNumber(out, v);
          }
          break;
        }
        case TrajectoryFormat::kAuto:
          break;
      }
      out << '\n';
    }
  });
}

void WriteTimesFile(const std::string& path, const Trajectory& trajectory) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    for (const StampedPose& p : trajectory.poses()) out << FormatNsAsSeconds(p.t_ns) << '\n';
  });
}

}  // namespace dg
