// `dualgrid run` end to end through the CLI: a synthetic room with supplied poses (outputs,
// report counters, surface accuracy against the GT mesh), SIGINT / SIGTERM (outputs written,
// exit 130 / 143), checkpoints and --resume (a killed run resumed ends as an uninterrupted one),
// and one-line errors for bad configs.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "io/ply.h"
#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

nlohmann::json Json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

std::string Dualgrid() { return BinaryPath("dualgrid"); }

std::string ConfigPath(const std::string& name) { return SourcePath("configs/" + name); }

std::size_t Lines(const std::string& path) {
  std::ifstream in(path);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) n += !line.empty() && line[0] != '#';
  return n;
}

class RunCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    std::string out;
    ASSERT_EQ(
        RunCommand(Dualgrid() + " synth --scene room --frames 20 --out " + *dir_ / "room", &out), 0)
        << out;
  }
  static void TearDownTestSuite() { delete dir_; }
  static TempDir* dir_;
};
TempDir* RunCli::dir_ = nullptr;

TEST_F(RunCli, SyntheticRoomWithSuppliedPosesEndToEnd) {
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " run --config " + ConfigPath("synthetic_room.yaml") +
                           " --data " + *dir_ / "room" + " --out " + *dir_ / "run" +
                           " --set voxel_size_m=0.03 --eval --no-preview",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(*dir_ / "run/report.json");
  EXPECT_EQ(r["mode"]["pose_source"], "supplied");
  EXPECT_EQ(r["frames_read"], 20);
  EXPECT_EQ(r["frames_fused_primary"], 20);
  EXPECT_EQ(r["frames_in_final_grid"], 20);
  EXPECT_EQ(r["frames_lost"], 0);
  for (const char* key : {"frames_replayed", "keyframes", "ba_runs", "loops_accepted",
                          "loops_rejected", "refreshes", "peak_rss_mb", "voxels"}) {
    EXPECT_TRUE(r.contains(key)) << key;
  }
  for (const char* stage : {"integrate", "ba", "refresh", "swap_stall"}) {
    for (const char* k : {"mean", "p50", "p95", "p99"}) {
      EXPECT_TRUE(r["timing_ms"][stage].contains(k)) << stage << "." << k;
    }
  }
  // Memory and throughput over the run: the last sample is the end of the run; per-frame times
  // per tenth of the run (20 frames: 2 each).
  ASSERT_FALSE(r["timeline"].empty());
  const nlohmann::json& last = r["timeline"].back();
  EXPECT_EQ(last["frames_read"], 20);
  EXPECT_EQ(last["frames_fused"], 20);
  EXPECT_EQ(last["voxels"], r["voxels"]);
  EXPECT_GT(last["rss_mb"].get<double>(), 10.0);
  EXPECT_LE(last["rss_mb"].get<double>(), r["peak_rss_mb"].get<double>() + 1.0);
  // Where the memory is: the primary grid's own figure, below the resident set.
  EXPECT_GT(last["primary_mb"].get<double>(), 0.1);
  EXPECT_LT(last["primary_mb"].get<double>(), last["rss_mb"].get<double>());
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  EXPECT_GT(last["heap_in_use_mb"].get<double>(), last["primary_mb"].get<double>());
#endif
  ASSERT_EQ(r["timing_drift"]["integrate"]["tenths_mean_ms"].size(), 10u);
  double tenths_sum_ms = 0.0;
  for (const auto& m : r["timing_drift"]["integrate"]["tenths_mean_ms"]) {
    tenths_sum_ms += m.get<double>();
  }
  EXPECT_NEAR(tenths_sum_ms / 10.0, r["timing_ms"]["integrate"]["mean"].get<double>(), 1e-6);
  // Clean depth, exact poses, 3 cm voxels: the mesh lies within a few mm of the room.
  ASSERT_TRUE(r["eval"].contains("surface")) << r.dump(1);
  EXPECT_LT(r["eval"]["surface"]["accuracy_mean_m"].get<double>(), 0.006);
  EXPECT_TRUE(std::filesystem::exists(*dir_ / "run/mesh.ply"));
  EXPECT_TRUE(std::filesystem::exists(*dir_ / "run/map.vdb"));
  EXPECT_EQ(Lines(*dir_ / "run/trajectory.tum.txt"), 20u);
  EXPECT_EQ(Lines(*dir_ / "run/trajectory.kitti.txt"), 20u);
  EXPECT_THAT(out, HasSubstr("final grid holds 20 frames"));
}

// Starts a run in the background, sends `signal` once its first checkpoint is on disk (so the
// handlers are installed and most frames are still to come), returns the exit code.
int RunAndSignal(const std::string& args, const std::string& out_dir, const char* signal,
                 std::string* out) {
  const std::string script = Dualgrid() + " run " + args + " --out " + out_dir +
                             " & pid=$!; while [ ! -f " + out_dir +
                             "/checkpoint/CURRENT ]; do sleep 0.01; done; kill -" + signal +
                             " $pid; wait $pid; echo rc=$?";
  RunCommand("sh -c '" + script + "'", out);
  const auto pos = out->rfind("rc=");
  return pos == std::string::npos ? -1 : std::stoi(out->substr(pos + 3));
}

TEST_F(RunCli, SigintAndSigtermWriteTheOutputsAndExitWithTheDocumentedCode) {
  std::string out;
  ASSERT_EQ(
      RunCommand(Dualgrid() + " synth --scene room --frames 100 --no-mesh --out " + *dir_ / "long",
                 &out),
      0)
      << out;
  for (const auto& [signal, code] : {std::pair<const char*, int>{"INT", 130}, {"TERM", 143}}) {
    const std::string run_dir = *dir_ / (std::string("signal_") + signal);
    const int rc =
        RunAndSignal("--config " + ConfigPath("synthetic_room.yaml") + " --data " + *dir_ / "long" +
                         " --set integrator=rfusion --set checkpoint.every_frames=5 "
                         "--no-preview",
                     run_dir, signal, &out);
    const nlohmann::json r = Json(run_dir + "/report.json");
    EXPECT_TRUE(r["interrupted"].get<bool>()) << out;
    EXPECT_EQ(rc, code) << signal << ": " << out;
    EXPECT_LT(r["frames_read"].get<int>(), 100);
    EXPECT_EQ(r["frames_fused_primary"], r["frames_read"]);
    EXPECT_EQ(Lines(run_dir + "/trajectory.tum.txt"), r["frames_read"].get<std::size_t>());
    EXPECT_TRUE(std::filesystem::exists(run_dir + "/mesh.ply"));
    EXPECT_THAT(out, HasSubstr("interrupted by SIG"));
    EXPECT_THAT(out, HasSubstr("continue with --resume"));
    EXPECT_TRUE(std::filesystem::exists(run_dir + "/checkpoint/CURRENT"));  // kept
  }
}

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Supplied poses are deterministic, so a resumed run must end bit for bit as an uninterrupted
// one: the same mesh bytes, the same trajectory, the same counters.
TEST_F(RunCli, AKilledRunResumesFromItsCheckpointToTheSameResult) {
  std::string out;
  ASSERT_EQ(
      RunCommand(Dualgrid() + " synth --scene room --frames 60 --no-mesh --out " + *dir_ / "ck",
                 &out),
      0)
      << out;
  const std::string common = " run --config " + ConfigPath("synthetic_room.yaml") + " --data " +
                             *dir_ / "ck" + " --no-preview --set checkpoint.every_frames=10";
  ASSERT_EQ(RunCommand(Dualgrid() + common + " --out " + *dir_ / "ck_whole", &out), 0) << out;
  EXPECT_FALSE(std::filesystem::exists(*dir_ / "ck_whole/checkpoint"));  // removed when done
  const nlohmann::json whole = Json(*dir_ / "ck_whole/report.json");
  EXPECT_EQ(whole["checkpoints"], 5);  // after frames 10, 20, ..., 50

  // Killed (SIGKILL: nothing runs at exit) once its first checkpoint is on disk, then resumed.
  const std::string killed = *dir_ / "ck_killed";
  const std::string script = Dualgrid() + common + " --set checkpoint.keep=true --out " + killed +
                             " & pid=$!; while [ ! -f " + killed +
                             "/checkpoint/CURRENT ]; do sleep 0.01; done; kill -KILL $pid; "
                             "wait $pid; echo rc=$?";
  RunCommand("sh -c '" + script + "'", &out);
  RecordProperty("killed_rc", out.substr(out.rfind("rc=") + 3));
  EXPECT_FALSE(std::filesystem::exists(killed + "/mesh.ply")) << "finished before the kill";
  ASSERT_EQ(RunCommand(Dualgrid() + common + " --resume --set checkpoint.keep=true --out " + killed,
                       &out),
            0)
      << out;
  const nlohmann::json resumed = Json(killed + "/report.json");
  EXPECT_GE(resumed["resumed_at_frame"].get<int>(), 10);
  for (const char* key : {"frames_read", "frames_fused_primary", "frames_in_final_grid",
                          "keyframes", "frames_lost", "frames_skipped", "voxels"}) {
    EXPECT_EQ(resumed[key], whole[key]) << key;
  }
  EXPECT_EQ(FileBytes(killed + "/trajectory.tum.txt"),
            FileBytes(*dir_ / "ck_whole/trajectory.tum.txt"));
  EXPECT_TRUE(FileBytes(killed + "/mesh.ply") == FileBytes(*dir_ / "ck_whole/mesh.ply"))
      << "the resumed mesh differs from the uninterrupted one";

  // A resume with other settings is refused naming the key; without a checkpoint, naming CURRENT.
  EXPECT_EQ(
      RunCommand(Dualgrid() + common + " --resume --set voxel_size_m=0.05 --out " + killed, &out),
      2);
  EXPECT_THAT(out, HasSubstr("voxel_size_m"));
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  EXPECT_EQ(RunCommand(Dualgrid() + common + " --resume --out " + *dir_ / "ck_none", &out), 2);
  EXPECT_THAT(out, HasSubstr("CURRENT"));
}

// A write that fails for want of space (a per-file size limit, RLIMIT_FSIZE, between the size of
// the last checkpoint's grid and the final map.vdb): one clear line naming the file, exit 2, the
// checkpoint kept, and a resume that completes with the same mesh.
TEST_F(RunCli, AFullDiskEndsWithOneLineAndTheCheckpointIntact) {
  std::string out;
  const std::string common = " run --config " + ConfigPath("synthetic_room.yaml") + " --data " +
                             *dir_ / "room" +
                             " --no-preview --set checkpoint.every_frames=5 "
                             "--set checkpoint.keep=true --out ";
  const std::string whole = *dir_ / "full_whole";
  ASSERT_EQ(RunCommand(Dualgrid() + common + whole, &out), 0) << out;
  const auto last_checkpoint = std::filesystem::file_size(
      whole + "/checkpoint/" + FileBytes(whole + "/checkpoint/CURRENT").substr(0, 6) +
      "/primary.vdb");
  const auto final_map = std::filesystem::file_size(whole + "/map.vdb");
  ASSERT_GT(final_map, last_checkpoint + 100000) << "the map should grow after the checkpoint";
  const std::uintmax_t limit = (last_checkpoint + final_map) / 2;

  const std::string full = *dir_ / "full_disk";
  // SIGXFSZ ignored: the write fails with EFBIG, as it would with ENOSPC on a full disk.
  const int rc = RunCommand("sh -c \"trap '' XFSZ; exec prlimit --fsize=" + std::to_string(limit) +
                                " " + Dualgrid() + common + full + "\"",
                            &out);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_THAT(out, HasSubstr(full + "/map.vdb"));
  // One error line (a slow machine may also print the periodic progress log line).
  std::size_t error_lines = 0;
  std::istringstream lines(out);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("error:", 0) == 0) ++error_lines;
  }
  EXPECT_EQ(error_lines, 1u) << out;
  EXPECT_FALSE(std::filesystem::exists(full + "/map.vdb"));  // no truncated file in place
  EXPECT_TRUE(std::filesystem::exists(full + "/checkpoint/CURRENT"));
  ASSERT_EQ(RunCommand(Dualgrid() + common + full + " --resume", &out), 0) << out;
  EXPECT_TRUE(FileBytes(full + "/mesh.ply") == FileBytes(whole + "/mesh.ply"));
}

TEST_F(RunCli, BadConfigIsOneLineNamingTheKey) {
  std::string out;
  WriteTextFile(*dir_ / "bad.yaml", "pose_source: supplied\nrefresh:\n  enabeld: true\n");
  EXPECT_EQ(RunCommand(Dualgrid() + " run --config " + *dir_ / "bad.yaml" + " --data " +
                           *dir_ / "room" + " --out " + *dir_ / "bad",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("refresh.enabeld"));
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  EXPECT_EQ(RunCommand(Dualgrid() + " run --data " + *dir_ / "room" + " --out " + *dir_ / "bad" +
                           " --set pose_source=gps",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("pose_source"));
  for (const char* set : {"ba.global_chunk_passes=0", "ba.global_linear_solver=cholesky"}) {
    EXPECT_EQ(RunCommand(Dualgrid() + " run --data " + *dir_ / "room" + " --out " + *dir_ / "bad" +
                             " --set " + set,
                         &out),
              2)
        << set;
    EXPECT_THAT(out, HasSubstr(std::string(set).substr(0, std::string(set).find('='))));
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  }
}

TEST(RunCliRealData, KittiStereoWithBundleAdjustment) {
  DG_REQUIRE_DATA(path, "kitti-06-stereo-51");
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " run --config " + ConfigPath("kitti_stereo.yaml") +
                           " --data " + path + " --out " + dir / "run" + " --eval --no-preview",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(dir / "run/report.json");
  EXPECT_EQ(r["frames_read"], 51);
  EXPECT_EQ(r["frames_lost"], 0);
  EXPECT_GE(r["ba_runs"].get<int>(), 10);
  EXPECT_GT(r["mesh"]["triangles"].get<int>(), 10000);
  const Mesh mesh = ReadPly(dir / "run/mesh.ply");
  EXPECT_EQ(mesh.colors.size(), mesh.vertices.size()) << "grey images give grey vertex colours";
  // Bound: the VO alone reaches 0.124 m on these 60 m (docs/tracking.md); BA must not make it
  // worse, and 0.2 m is 0.33 % of the distance.
  EXPECT_LT(r["eval"]["ate_rmse_m"].get<double>(), 0.2);
  EXPECT_LE(r["eval"]["ate_rmse_m"].get<double>(), r["eval"]["ate_rmse_m_vo"].get<double>() + 0.01);
  RecordProperty("ate_rmse_m", std::to_string(r["eval"]["ate_rmse_m"].get<double>()));
}

TEST(RunCliRealData, SevenScenesWithSuppliedPoses) {
  DG_REQUIRE_DATA(path, "7scenes-redkitchen-500");
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " run --config " + ConfigPath("sevenscenes_posed.yaml") +
                           " --data " + path + " --out " + dir / "run" +
                           " --set max_frames=60 --set voxel_size_m=0.04 --no-preview",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(dir / "run/report.json");
  EXPECT_EQ(r["frames_read"], 60);
  EXPECT_EQ(r["frames_fused_primary"], 60);
  EXPECT_GT(r["mesh"]["triangles"].get<int>(), 5000);  // measured 9314
  const Mesh mesh = ReadPly(dir / "run/mesh.ply");
  EXPECT_EQ(mesh.colors.size(), mesh.vertices.size()) << "a coloured mesh";
}

}  // namespace
}  // namespace dg::test
