#include "app/checkpoint.h"

#include <map>
#include <sstream>
#include <type_traits>

#include "core/binary_io.h"
#include "core/error.h"

namespace dg::pipeline {

namespace {

constexpr char kPipelineMagic[4] = {'D', 'G', 'P', 'C'};
constexpr char kTrackingMagic[4] = {'D', 'G', 'T', 'T'};
constexpr char kBaMagic[4] = {'D', 'G', 'B', 'A'};
// 2: PipelineCounters gained ba_covariances; 3: the incremental refresh's three counters (the
// counters are stored as one POD block, so every new counter is a new version; then
// scripts/upgrade_checkpoint_seeds.py rewrites the fuzz seeds).
constexpr std::uint32_t kVersion = 3;
static_assert(std::is_trivially_copyable_v<PipelineCounters>);

std::map<std::string, std::string> ParseLines(const std::string& text) {
  std::map<std::string, std::string> values;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    values[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return values;
}

}  // namespace

std::string PipelineCheckpoint::Encode() const {
  BinaryWriter w;
  w.Magic(kPipelineMagic, kVersion);
  w.String(fingerprint);
  w.Pod<std::uint64_t>(next_index);
  w.Pod(counters);
  w.Pod<std::uint64_t>(records.size());
  for (const FrameRecord& r : records) {
    w.Pod<std::int64_t>(r.frame.value());
    w.Pod<std::int64_t>(r.t_ns);
    w.Pod<std::int64_t>(r.reference.value());
    w.Pose12(r.T_ref_c);
    w.Pose12(r.T_o_c);
  }
  w.Pod<std::int64_t>(reference.value());
  w.Pose12(T_o_reference);
  w.Pod<std::uint64_t>(frames_in_grid);
  w.Pod<std::uint64_t>(keyframes_in_grid);
  w.String(tracking_state);
  w.String(ba_state);
  return w.Finish();
}

PipelineCheckpoint PipelineCheckpoint::Decode(const std::string& bytes, const std::string& file) {
  BinaryReader r(bytes, file);
  r.Magic(kPipelineMagic, kVersion, "dualgrid run checkpoint");
  PipelineCheckpoint c;
  c.fingerprint = r.String();
  c.next_index = r.Pod<std::uint64_t>();
  c.counters = r.Pod<PipelineCounters>();
  c.records.resize(r.Count(3 * 8 + 2 * 96));
  for (FrameRecord& f : c.records) {
    f.frame = FrameId(r.Pod<std::int64_t>());
    f.t_ns = r.Pod<std::int64_t>();
    f.reference = KeyframeId(r.Pod<std::int64_t>());
    f.T_ref_c = r.Pose12();
    f.T_o_c = r.Pose12();
  }
  c.reference = KeyframeId(r.Pod<std::int64_t>());
  c.T_o_reference = r.Pose12();
  c.frames_in_grid = r.Pod<std::uint64_t>();
  c.keyframes_in_grid = r.Pod<std::uint64_t>();
  c.tracking_state = r.String();
  c.ba_state = r.String();
  r.ExpectEnd();
  if (c.records.size() > c.next_index) r.Fail("more frame records than frames read");
  return c;
}

std::string TrackingThreadState::Encode() const {
  BinaryWriter w;
  w.Magic(kTrackingMagic, kVersion);
  w.String(tracker);
  w.Pod(next_keyframe);
  w.Pod<std::uint8_t>(has_last_keyframe ? 1 : 0);
  w.Pose12(last_keyframe_pose);
  w.Pod<std::uint64_t>(last_keyframe_index);
  return w.Finish();
}

TrackingThreadState TrackingThreadState::Decode(const std::string& bytes, const std::string& file) {
  BinaryReader r(bytes, file);
  r.Magic(kTrackingMagic, kVersion, "tracking state");
  TrackingThreadState t;
  t.tracker = r.String();
  t.next_keyframe = r.Pod<std::int64_t>();
  t.has_last_keyframe = r.Pod<std::uint8_t>() != 0;
  t.last_keyframe_pose = r.Pose12();
  t.last_keyframe_index = r.Pod<std::uint64_t>();
  r.ExpectEnd();
  return t;
}

std::string BaThreadState::Encode() const {
  BinaryWriter w;
  w.Magic(kBaMagic, kVersion);
  w.Pod<std::uint64_t>(landmarks.size());
  for (const auto& [id, p] : landmarks) {
    w.Pod<std::int64_t>(id.value());
    for (int i = 0; i < 3; ++i) w.Pod(p[i]);
  }
  w.Pod<std::uint64_t>(since_global);
  w.Pod(counters);
  return w.Finish();
}

BaThreadState BaThreadState::Decode(const std::string& bytes, const std::string& file) {
  BinaryReader r(bytes, file);
  r.Magic(kBaMagic, kVersion, "BA state");
  BaThreadState b;
  b.landmarks.resize(r.Count(32));
  for (auto& [id, p] : b.landmarks) {
    id = LandmarkId(r.Pod<std::int64_t>());
    for (int i = 0; i < 3; ++i) p[i] = r.Pod<double>();
    if (!p.allFinite()) r.Fail("landmark " + std::to_string(id.value()) + " is not finite");
  }
  b.since_global = r.Pod<std::uint64_t>();
  b.counters = r.Pod<PipelineCounters>();
  r.ExpectEnd();
  return b;
}

void CheckFingerprint(const std::string& stored, const std::string& current,
                      const std::string& dir) {
  const auto a = ParseLines(stored), b = ParseLines(current);
  auto fail = [&](const std::string& key, const std::string& was, const std::string& now) {
    throw InputError(ErrorContext{dir, 0, key}, "the checkpoint was written with " + key + "=" +
                                                    was + ", this run has " + key + "=" + now +
                                                    " (resume with the same settings and data)");
  };
  for (const auto& [key, value] : b) {
    const auto it = a.find(key);
    if (it == a.end()) fail(key, "(unset)", value);
    if (it->second != value) fail(key, it->second, value);
  }
  for (const auto& [key, value] : a) {
    if (!b.count(key)) fail(key, value, "(unset)");
  }
}

}  // namespace dg::pipeline
