// The bad-input matrix of issue 8 (docs/reliability.md): malformed inputs fed through the
// `dualgrid` CLI — every dataset reader, the config loader, the PLY and trajectory readers and
// unwritable outputs. Each must end with exactly one line on stderr naming the file (and the line
// or key), and exit code 2 (bad input) — never a crash (a signal, exit code >= 128), never a
// silent success.
//
// Set DG_RELIABILITY_TABLE=<file> to write the markdown table of docs/reliability.md from the
// messages actually printed.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <ostream>
#include <set>
#include <string>
#include <vector>

#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;

struct Case {
  std::string name;         ///< test name suffix (alphanumeric + '_')
  std::string description;  ///< the malformed input, for docs/reliability.md
  /// Builds the inputs in `dir` and returns the dualgrid arguments.
  std::function<std::string(const std::string& dir)> setup;
  int exit_code = 2;
  /// Substrings the one stderr line must contain ("{dir}" is replaced by the temp folder).
  std::vector<std::string> expect;
};

// Case names instead of byte dumps in gtest output.
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

struct Outcome {
  int exit_code = -1;
  std::string stderr_text;
};

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  for (std::size_t pos = text.find(from); pos != std::string::npos;
       pos = text.find(from, pos + to.size())) {
    text.replace(pos, from.size(), to);
  }
  return text;
}

Outcome RunCase(const Case& c, const TempDir& dir) {
  const std::string args = c.setup(dir.path());
  const std::string err_path = dir / "stderr.txt";
  // Inner redirections win over the 2>&1 RunCommand appends: stderr alone lands in err_path.
  std::string ignored;
  Outcome outcome;
  outcome.exit_code = RunCommand(
      "( " + BinaryPath("dualgrid") + " " + args + " >/dev/null 2>" + err_path + " )", &ignored);
  outcome.stderr_text = ReadAll(err_path);
  return outcome;
}

// ---- small valid inputs ----

const char* kPlyAscii =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";

std::string TumTrajectory(int poses) {
  std::string text = "# t tx ty tz qx qy qz qw\n";
  for (int i = 0; i < poses; ++i) text += Fmt("%d.0 ", i + 1) + Fmt("%d 0 0 0 0 0 1\n", i);
  return text;
}

std::string KittiPoses(int poses) {
  std::string text;
  for (int i = 0; i < poses; ++i) text += KittiPoseLine(i * 0.5) + "\n";
  return text;
}

std::string Kitti(const std::string& dir) {
  MakeKitti(dir + "/kitti");
  return dir + "/kitti";
}
std::string Tum(const std::string& dir) {
  MakeTum(dir + "/tum");
  return dir + "/tum";
}
std::string Scenes(const std::string& dir) {
  MakeSevenScenes(dir + "/7s");
  return dir + "/7s";
}
std::string Posed(const std::string& dir, const std::string& manifest = kPosedManifest) {
  MakePosedDepth(dir + "/pd", 3, manifest);
  return dir + "/pd";
}
std::string Info(const std::string& data) { return "info --data " + data; }

std::string ManifestWith(const std::string& from, const std::string& to) {
  const std::string text = Replace(kPosedManifest, from, to);
  EXPECT_NE(text, kPosedManifest) << "no '" << from << "' in the manifest";
  return text;
}

std::vector<Case> Cases() {
  std::vector<Case> cases;
  auto add = [&](std::string name, std::string description,
                 std::function<std::string(const std::string&)> setup,
                 std::vector<std::string> expect, int exit_code = 2) {
    cases.push_back(
        {std::move(name), std::move(description), std::move(setup), exit_code, std::move(expect)});
  };

  // ---- KITTI: calib.txt, times.txt, poses.txt, images (dualgrid info) ----
  add("KittiCalibMissingP1", "KITTI calib.txt without the P1 line",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt", "P0: 500 0 20 0 0 500 15 0 0 0 1 0\n");
        return Info(k);
      },
      {"{dir}/kitti/calib.txt", "P1"});
  add("KittiCalibNotANumber", "KITTI calib.txt with a token that is not a number",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt",
                      "P0: 500 0 20 0 0 5x0 15 0 0 0 1 0\nP1: 500 0 20 -250 0 500 15 0 0 0 1 0\n");
        return Info(k);
      },
      {"{dir}/kitti/calib.txt:1", "5x0"});
  add("KittiCalibNaN", "KITTI calib.txt with nan in P1",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt",
                      "P0: 500 0 20 0 0 500 15 0 0 0 1 0\nP1: 500 0 20 nan 0 500 15 0 0 0 1 0\n");
        return Info(k);
      },
      {"{dir}/kitti/calib.txt:2"});
  add("KittiCalibElevenNumbers", "KITTI calib.txt P0 with 11 numbers instead of 12",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt",
                      "P0: 500 0 20 0 0 500 15 0 0 0 1\nP1: 500 0 20 -250 0 500 15 0 0 0 1 0\n");
        return Info(k);
      },
      {"{dir}/kitti/calib.txt:1"});
  add("KittiCalibNegativeBaseline", "KITTI calib.txt whose P1 gives a baseline <= 0",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt",
                      "P0: 500 0 20 0 0 500 15 0 0 0 1 0\nP1: 500 0 20 250 0 500 15 0 0 0 1 0\n");
        return Info(k);
      },
      {"{dir}/kitti/calib.txt", "baseline"});
  add("KittiPosesElevenColumns", "KITTI poses.txt line with 11 columns",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/poses.txt",
                      KittiPoseLine(0) + "\n1 0 0 0 0 1 0 0 0 0 1\n" + KittiPoseLine(1) + "\n");
        return Info(k);
      },
      {"{dir}/kitti/poses.txt:2"});
  add("KittiPosesNaN", "KITTI poses.txt with nan in a translation",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/poses.txt",
                      KittiPoseLine(0) + "\n1 0 0 nan 0 1 0 0 0 0 1 0\n" + KittiPoseLine(1) + "\n");
        return Info(k);
      },
      {"{dir}/kitti/poses.txt:2"});
  add("KittiPosesNotOrthonormal", "KITTI poses.txt with a rotation scaled by 2",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/poses.txt",
                      KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n2 0 0 0 0 2 0 0 0 0 2 1\n");
        return Info(k);
      },
      {"{dir}/kitti/poses.txt:3", "orthonormal"});
  add("KittiPosesCountMismatch", "KITTI poses.txt with 2 poses for 3 frames",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/poses.txt", KittiPoses(2));
        return Info(k);
      },
      {"{dir}/kitti/poses.txt", "2"});
  add("KittiTimesNotIncreasing", "KITTI times.txt going backwards on line 3",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/times.txt", "0.0\n0.2\n0.1\n");
        return Info(k);
      },
      {"{dir}/kitti/times.txt:3"});
  add("KittiTimesGarbage", "KITTI times.txt with a word instead of a time",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/times.txt", "0.0\nsoon\n0.2\n");
        return Info(k);
      },
      {"{dir}/kitti/times.txt:2", "soon"});
  add("KittiTimesCountMismatch", "KITTI times.txt with 4 times for 3 frames",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/times.txt", "0.0\n0.1\n0.2\n0.3\n");
        return Info(k);
      },
      {"{dir}/kitti/times.txt"});
  add("KittiMissingRightImage", "KITTI image_1/000001.png missing",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        fs::remove(k + "/image_1/000001.png");
        return Info(k);
      },
      {"{dir}/kitti/image_1"});
  add("KittiTruncatedLeftImage", "KITTI image_0/000000.png cut to half its size",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        TruncateFile(k + "/image_0/000000.png");
        return Info(k);
      },
      {"{dir}/kitti/image_0/000000.png"});

  // ---- TUM / ICL-NUIM ----
  add("TumRgbListThreeFields", "TUM rgb.txt line with 3 fields",
      [](const std::string& d) {
        const std::string t = Tum(d);
        std::ofstream(t + "/rgb.txt", std::ios::app) << "2.0 rgb/x.png extra\n";
        return Info(t);
      },
      {"{dir}/tum/rgb.txt:8"});
  add("TumDepthListNotIncreasing", "TUM depth.txt with a timestamp earlier than its predecessor",
      [](const std::string& d) {
        const std::string t = Tum(d);
        std::ofstream(t + "/depth.txt", std::ios::app) << "0.5 depth/x.png\n";
        return Info(t);
      },
      {"{dir}/tum/depth.txt:8"});
  add("TumAssociationsThreeFields", "TUM associations.txt line with 3 fields instead of 4",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteTextFile(t + "/associations.txt",
                      "1.000000 rgb/1.000000.png 1.005000 depth/1.005000.png\n"
                      "1.033333 rgb/1.033333.png 1.038333\n");
        return Info(t);
      },
      {"{dir}/tum/associations.txt:2"});
  add("TumAssociationsBadTime", "TUM associations.txt with a depth time that is not a number",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteTextFile(t + "/associations.txt",
                      "1.000000 rgb/1.000000.png 1.0O5000 depth/1.005000.png\n");
        return Info(t);
      },
      {"{dir}/tum/associations.txt:1", "1.0O5000"});
  add("TumListedImageMissing", "TUM depth.txt naming a depth image that does not exist",
      [](const std::string& d) {
        const std::string t = Tum(d);
        fs::remove(t + "/depth/" + TumTimeName(TumDepthTime(1)) + ".png");
        return Info(t);
      },
      {"{dir}/tum/depth.txt:5", "depth/1.038333.png"});
  add("TumDepth8Bit", "TUM depth image that is 8-bit instead of 16-bit",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteImage(t + "/depth/" + TumTimeName(TumDepthTime(0)) + ".png",
                   GrayPattern(kTumWidth, kTumHeight, 0));
        return Info(t);
      },
      {"{dir}/tum/depth/1.005000.png", "16-bit"});
  add("TumDepthWrongSize", "TUM depth image of 16x12 where camera.txt says 32x24",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteImage(t + "/depth/" + TumTimeName(TumDepthTime(0)) + ".png", Depth16(16, 12, 5000));
        return Info(t);
      },
      {"{dir}/tum/depth/1.005000.png", "16x12"});
  add("TumGroundTruthSevenColumns", "TUM groundtruth.txt line with 7 columns",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteTextFile(t + "/groundtruth.txt", "0.99 0 0 0 0 0 1\n");
        return Info(t);
      },
      {"{dir}/tum/groundtruth.txt:1"});
  add("TumGroundTruthQuaternionNotUnit", "TUM groundtruth.txt with quaternion (0 0 0 2)",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteTextFile(t + "/groundtruth.txt",
                      "0.99 0 0 0 0 0 0 1\n1.00 0 0 0 0 0 0 2\n1.01 0 0 0 0 0 0 1\n");
        return Info(t);
      },
      {"{dir}/tum/groundtruth.txt:2"});
  add("TumCameraTxtMalformed", "TUM camera.txt with 5 numbers instead of 6",
      [](const std::string& d) {
        const std::string t = Tum(d);
        WriteTextFile(t + "/camera.txt", "30 31 15.5 11.5 32\n");
        return Info(t);
      },
      {"{dir}/tum/camera.txt:1"});

  // ---- 7-Scenes ----
  add("SevenScenesPoseThreeRows", "7-Scenes pose file with 3 rows",
      [](const std::string& d) {
        const std::string s = Scenes(d);
        WriteTextFile(s + "/frame-000001.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
        return Info(s);
      },
      {"{dir}/7s/frame-000001.pose.txt"});
  add("SevenScenesPoseNotOrthonormal", "7-Scenes pose with a sheared rotation",
      [](const std::string& d) {
        const std::string s = Scenes(d);
        WriteTextFile(s + "/frame-000002.pose.txt", "1 0.5 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
        return Info(s);
      },
      {"{dir}/7s/frame-000002.pose.txt"});
  add("SevenScenesPoseBadLastRow", "7-Scenes pose whose last row is 0 0 1 1",
      [](const std::string& d) {
        const std::string s = Scenes(d);
        WriteTextFile(s + "/frame-000000.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n");
        return Info(s);
      },
      {"{dir}/7s/frame-000000.pose.txt:4"});
  add("SevenScenesIntrinsicsSkew", "7-Scenes camera-intrinsics.txt with skew",
      [](const std::string& d) {
        const std::string s = Scenes(d);
        WriteTextFile(s + "/camera-intrinsics.txt", "30 2 16\n0 30 12\n0 0 1\n");
        return Info(s);
      },
      {"{dir}/7s/camera-intrinsics.txt"});
  add("SevenScenesMissingDepth", "7-Scenes frame with a pose but no depth image",
      [](const std::string& d) {
        const std::string s = Scenes(d);
        fs::remove(s + "/frame-000001.depth.png");
        return Info(s);
      },
      {"{dir}/7s", "frame-000001"});

  // ---- posed-depth manifest ----
  add("ManifestUnknownKey", "posed-depth manifest with an unknown key 'depth_scael'",
      [](const std::string& d) {
        return Info(Posed(d, ManifestWith("depth_scale:", "depth_scael:")));
      },
      {"{dir}/pd/posed_depth.yaml:8", "depth_scael"});
  add("ManifestWrongType", "posed-depth manifest with depth_scale: abc",
      [](const std::string& d) {
        return Info(Posed(d, ManifestWith("depth_scale: 0.001", "depth_scale: abc")));
      },
      {"{dir}/pd/posed_depth.yaml:8", "depth_scale"});
  add("ManifestMissingKey", "posed-depth manifest without depth_dir",
      [](const std::string& d) { return Info(Posed(d, ManifestWith("depth_dir: depth\n", ""))); },
      {"{dir}/pd/posed_depth.yaml", "depth_dir"});
  add("ManifestYamlSyntax", "posed-depth manifest with an unclosed flow mapping",
      [](const std::string& d) {
        return Info(Posed(d, ManifestWith("height: 24}", "height: 24")));
      },
      {"{dir}/pd/posed_depth.yaml"});
  add("ManifestIntrinsicsNotMapping", "posed-depth manifest with intrinsics given as a list",
      [](const std::string& d) {
        return Info(
            Posed(d, ManifestWith("{fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}",
                                  "[30, 30, 15.5, 11.5, 32, 24]")));
      },
      {"{dir}/pd/posed_depth.yaml:4", "intrinsics"});
  add("ManifestPosesMissing", "posed-depth manifest naming a poses file that does not exist",
      [](const std::string& d) {
        return Info(Posed(d, ManifestWith("poses: poses.txt", "poses: nope.txt")));
      },
      {"{dir}/pd/nope.txt"});
  add("PosedDepthWrongSize", "posed-depth first depth image of 16x12, intrinsics 32x24",
      [](const std::string& d) {
        const std::string p = Posed(d);
        WriteImage(p + "/depth/0000.png", Depth16(16, 12, 1500));
        return Info(p);
      },
      {"{dir}/pd/depth/0000.png", "16x12"});
  add("PosedDepthPoseCount", "posed-depth poses file with 2 poses for 3 depth images",
      [](const std::string& d) {
        const std::string p = Posed(d);
        WriteTextFile(p + "/poses.txt", "10.5 0 0 0 0 0 0 1\n11.5 1 0 0 0 0 0 1\n");
        return Info(p);
      },
      {"{dir}/pd/poses.txt"});

  // ---- dualgrid fuse: config YAML, --set, a bad frame mid-sequence ----
  auto fuse = [](const std::string& d) {
    return "fuse --data " + Posed(d) + " --out " + d + "/out";
  };
  add("ConfigUnknownKey", "fuse --config with an unknown key 'voxel_sise_m'",
      [fuse](const std::string& d) {
        WriteTextFile(d + "/c.yaml", "voxel_sise_m: 0.02\n");
        return fuse(d) + " --config " + d + "/c.yaml";
      },
      {"{dir}/c.yaml:1", "voxel_sise_m"});
  add("ConfigWrongType", "fuse --config with voxel_size_m: big",
      [fuse](const std::string& d) {
        WriteTextFile(d + "/c.yaml", "# config\nvoxel_size_m: big\n");
        return fuse(d) + " --config " + d + "/c.yaml";
      },
      {"{dir}/c.yaml:2", "voxel_size_m", "big"});
  add("ConfigYamlSyntax", "fuse --config that is not valid YAML",
      [fuse](const std::string& d) {
        WriteTextFile(d + "/c.yaml", "voxel_size_m: [0.02\n");
        return fuse(d) + " --config " + d + "/c.yaml";
      },
      {"{dir}/c.yaml"});
  add("ConfigMissingFile", "fuse --config naming a file that does not exist",
      [fuse](const std::string& d) { return fuse(d) + " --config " + d + "/none.yaml"; },
      {"{dir}/none.yaml"});
  add("SetUnknownKey", "fuse --set with an unknown key",
      [fuse](const std::string& d) { return fuse(d) + " --set no_such_key=1"; }, {"no_such_key"});
  add("FuseBadFrameMidSequence", "fuse over posed depth whose 3rd depth image is 16x12",
      [fuse](const std::string& d) {
        const std::string args = fuse(d);
        WriteImage(d + "/pd/depth/0002.png", Depth16(16, 12, 1500));
        return args;
      },
      {"{dir}/pd/depth/0002.png", "16x12"});

  // ---- dualgrid eval surface: PLY ----
  auto surface = [](const std::string& d, const std::string& mesh) {
    WriteTextFile(d + "/gt.ply", kPlyAscii);
    WriteTextFile(d + "/mesh.ply", mesh);
    return "eval surface --gt " + d + "/gt.ply --mesh " + d + "/mesh.ply --out " + d +
           "/out --samples 1000 --no-plots";
  };
  add("PlyNoMagic", "PLY without the 'ply' magic line",
      [surface](const std::string& d) { return surface(d, std::string(kPlyAscii).substr(4)); },
      {"{dir}/mesh.ply:1"});
  add("PlyTruncatedAscii", "ASCII PLY cut in the middle of the vertices",
      [surface](const std::string& d) {
        const std::string ply = kPlyAscii;
        return surface(d, ply.substr(0, ply.find("1 0 0\n")));
      },
      {"{dir}/mesh.ply"});
  add("PlyTruncatedBinary", "binary PLY with 20 of its 36 vertex bytes",
      [surface](const std::string& d) {
        return surface(d,
                       "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                       "property float y\nproperty float z\nend_header\n" +
                           std::string(20, '\0'));
      },
      {"{dir}/mesh.ply", "truncated"});
  add("PlyUnknownFormat", "PLY with 'format binary_middle_endian 1.0'",
      [surface](const std::string& d) {
        return surface(d, Replace(kPlyAscii, "ascii", "binary_middle_endian"));
      },
      {"{dir}/mesh.ply:2"});
  add("PlyFaceIndexOutOfRange", "PLY face naming vertex 7 of 3",
      [surface](const std::string& d) {
        return surface(d, Replace(kPlyAscii, "3 0 1 2", "3 0 1 7"));
      },
      {"{dir}/mesh.ply"});
  add("PlyNaNVertex", "PLY vertex with a nan coordinate",
      [surface](const std::string& d) {
        return surface(d, Replace(kPlyAscii, "1 0 0\n", "1 nan 0\n"));
      },
      {"{dir}/mesh.ply"});
  add("PlyHugeVertexCount", "PLY header claiming 10^15 vertices",
      [surface](const std::string& d) {
        return surface(d,
                       Replace(kPlyAscii, "element vertex 3", "element vertex 1000000000000000"));
      },
      {"{dir}/mesh.ply"});

  // ---- dualgrid eval traj: trajectory files ----
  auto traj = [](const std::string& d, const std::string& est, const std::string& out = "/out") {
    WriteTextFile(d + "/gt.txt", TumTrajectory(5));
    WriteTextFile(d + "/est.txt", est);
    return "eval traj --gt " + d + "/gt.txt --est " + d + "/est.txt --out " + d + out +
           " --no-plots";
  };
  add("TrajWrongColumnCount", "eval traj --est with a 7-column TUM line",
      [traj](const std::string& d) {
        return traj(d, TumTrajectory(2) + "3.0 2 0 0 0 0 1\n" + "4.0 3 0 0 0 0 0 1\n");
      },
      {"{dir}/est.txt:4"});
  add("TrajNaN", "eval traj --est with nan in a translation",
      [traj](const std::string& d) { return traj(d, TumTrajectory(2) + "3.0 nan 0 0 0 0 0 1\n"); },
      {"{dir}/est.txt:4"});
  add("TrajTimesNotIncreasing", "eval traj --est whose timestamps go backwards",
      [traj](const std::string& d) { return traj(d, TumTrajectory(3) + "2.5 2 0 0 0 0 0 1\n"); },
      {"{dir}/est.txt:5"});
  add("TrajKittiNotOrthonormal", "eval traj --est KITTI file with a non-orthonormal rotation",
      [traj](const std::string& d) {
        const std::string args = traj(d, KittiPoses(2) + "1 0.3 0 0 0 1 0 0 0 0 1 0\n");
        WriteTextFile(d + "/gt.txt", KittiPoses(3));
        return args;
      },
      {"{dir}/est.txt:3"});
  add("TrajEmpty", "eval traj --est that holds only comments",
      [traj](const std::string& d) { return traj(d, "# nothing\n"); }, {"{dir}/est.txt"});

  // ---- unwritable outputs (a regular file where the output folder should be) ----
  add("FuseOutUnwritable", "fuse --out below a regular file",
      [](const std::string& d) {
        WriteTextFile(d + "/file", "x\n");
        return "fuse --data " + Posed(d) + " --out " + d + "/file/out";
      },
      {"{dir}/file/out"});
  add("SynthOutUnwritable", "synth --out below a regular file",
      [](const std::string& d) {
        WriteTextFile(d + "/file", "x\n");
        return "synth --frames 2 --no-mesh --out " + d + "/file/out";
      },
      {"{dir}/file/out"});
  add("EvalOutUnwritable", "eval traj --out below a regular file",
      [traj](const std::string& d) {
        WriteTextFile(d + "/file", "x\n");
        return traj(d, TumTrajectory(5), "/file/out");
      },
      {"{dir}/file/out"});

  // ---- dualgrid track ----
  add("TrackBrokenCalib", "track over a KITTI folder with an empty calib.txt",
      [](const std::string& d) {
        const std::string k = Kitti(d);
        WriteTextFile(k + "/calib.txt", "");
        return "track --data " + k + " --out " + d + "/out";
      },
      {"{dir}/kitti/calib.txt"});
  add("TrackConfigUnknownKey", "track --config with an unknown key",
      [](const std::string& d) {
        WriteTextFile(d + "/t.yaml", "tracker:\n  no_such_key: 3\n");
        return "track --data " + Kitti(d) + " --out " + d + "/out --config " + d + "/t.yaml";
      },
      {"{dir}/t.yaml:2", "tracker.no_such_key"});
  return cases;
}

class BadInputMatrix : public ::testing::TestWithParam<Case> {};

TEST_P(BadInputMatrix, OneLineNamingTheInputAndExitCode) {
  const Case& c = GetParam();
  TempDir dir;
  const Outcome outcome = RunCase(c, dir);
  EXPECT_LT(outcome.exit_code, 128) << "crashed (signal): " << outcome.stderr_text;
  EXPECT_EQ(outcome.exit_code, c.exit_code) << outcome.stderr_text;
  EXPECT_EQ(std::count(outcome.stderr_text.begin(), outcome.stderr_text.end(), '\n'), 1)
      << "expected exactly one line on stderr, got:\n"
      << outcome.stderr_text;
  EXPECT_EQ(outcome.stderr_text.rfind("error: ", 0), 0u) << outcome.stderr_text;
  for (const std::string& expected : c.expect) {
    EXPECT_THAT(outcome.stderr_text, ::testing::HasSubstr(Replace(expected, "{dir}", dir.path())));
  }
}

INSTANTIATE_TEST_SUITE_P(Cli, BadInputMatrix, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           return info.param.name;
                         });

TEST(BadInputMatrixTable, AtLeastThirtyDistinctCases) {
  const std::vector<Case> cases = Cases();
  std::set<std::string> names;
  for (const Case& c : cases) names.insert(c.name);
  EXPECT_EQ(names.size(), cases.size()) << "duplicate case names";
  EXPECT_GE(cases.size(), 30u);

  const char* table_path = std::getenv("DG_RELIABILITY_TABLE");
  if (!table_path) return;
  std::ofstream table(table_path);
  table << "| # | malformed input | command | exit | message (stderr) |\n|---|---|---|---|---|\n";
  int n = 0;
  for (const Case& c : cases) {
    TempDir dir;
    const Outcome outcome = RunCase(c, dir);
    std::string message = Replace(outcome.stderr_text, dir.path(), "<tmp>");
    message = Replace(message, "\n", "");
    if (message.size() > 200) message = message.substr(0, 200) + " ...";  // long key lists
    message = Replace(message, "|", "\\|");
    std::string command = c.setup(dir.path());
    command = command.substr(0, command.find(" --"));
    table << "| " << ++n << " | " << c.description << " | `dualgrid " << command << "` | "
          << outcome.exit_code << " | `" << message << "` |\n";
  }
}

}  // namespace
}  // namespace dg::test
