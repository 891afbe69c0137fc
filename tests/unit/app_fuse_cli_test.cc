// `dualgrid fuse` end to end: a synthetic room with supplied GT poses fused into a mesh whose
// accuracy is checked against the GT mesh; the report keys; one-line errors for bad input.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

nlohmann::json Json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

std::string Dualgrid() { return BinaryPath("dualgrid"); }

class FuseCli : public ::testing::Test {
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
TempDir* FuseCli::dir_ = nullptr;

TEST_F(FuseCli, SyntheticRoomMeshIsAccurateAndTheReportComplete) {
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" +
                           " --voxel-size 0.02 --set filter=sorf --out " + *dir_ / "fused",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(*dir_ / "fused/report.json");
  EXPECT_EQ(r["frames_read"], 20);
  EXPECT_EQ(r["frames_fused"], 20);
  EXPECT_EQ(r["integrator"], "weighted");
  EXPECT_DOUBLE_EQ(r["voxel_size_m"].get<double>(), 0.02);
  EXPECT_DOUBLE_EQ(r["truncation_m"].get<double>(), 0.08);
  EXPECT_GT(r["voxels"].get<double>(), 1e5);
  EXPECT_GT(r["bytes_per_voxel"].get<double>(), 8.0);
  EXPECT_GT(r["peak_rss_mb"].get<double>(), 10.0);
  for (const char* stage : {"filter", "integrate", "mesh"}) {
    for (const char* k : {"mean", "p50", "p95"})
      ASSERT_TRUE(r["timing_ms"][stage].contains(k)) << stage;
  }
  EXPECT_TRUE(std::filesystem::exists(*dir_ / "fused/map.vdb"));
  ASSERT_EQ(RunCommand(Dualgrid() + " eval surface --no-plots --samples 100000 --gt " +
                           *dir_ / "room/gt_mesh.ply" + " --mesh " +
                           *dir_ / "fused/mesh.ply --out " + *dir_ / "eval",
                       &out),
            0)
      << out;
  const nlohmann::json s = Json(*dir_ / "eval/surface.json");
  // Clean depth and exact poses: the mesh lies within a fraction of a 2 cm voxel of the truth.
  EXPECT_LT(s["accuracy"]["mean_m"].get<double>(), 0.005);
  EXPECT_LT(s["accuracy"]["p90_m"].get<double>(), 0.01);
}

TEST_F(FuseCli, RlsAndUnregularisedRFusionGiveTheWeightedMesh) {
  std::string out;
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"weighted", ""}, {"rls", ""}, {"rfusion", " --set rfusion.lambda0=0"}, {"rfusion", ""}};
  for (std::size_t i = 0; i < runs.size(); ++i) {
    ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" +
                             " --set max_frames=6 --integrator " + runs[i].first + runs[i].second +
                             " --out " + *dir_ / std::to_string(i),
                         &out),
              0)
        << out;
  }
  const nlohmann::json w = Json(*dir_ / "0/report.json");
  for (const char* run : {"1", "2"}) {
    const nlohmann::json r = Json(*dir_ / (std::string(run) + "/report.json"));
    EXPECT_EQ(w["voxels"], r["voxels"]) << run;
    EXPECT_EQ(w["mesh"]["triangles"], r["mesh"]["triangles"]) << run;
  }
  EXPECT_EQ(Json(*dir_ / "3/report.json")["integrator"], "rfusion");
}

TEST_F(FuseCli, BadInputIsOneLine) {
  std::string out;
  EXPECT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" +
                           " --integrator kinfu --out " + *dir_ / "x",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("integrator"));
  test::WriteTextFile(*dir_ / "bad.yaml", "voxel_size_m: 0.02\nvoxel_sise_m: 0.01\n");
  EXPECT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" + " --config " +
                           *dir_ / "bad.yaml" + " --out " + *dir_ / "x",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("bad.yaml:2"));
  EXPECT_THAT(out, HasSubstr("voxel_sise_m"));
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
}

TEST(FuseCliRealData, StereoDatasetWithoutDepthIsRefused) {
  DG_REQUIRE_DATA(kitti, "kitti-06-stereo-51");
  TempDir dir;
  std::string out;
  EXPECT_EQ(RunCommand(Dualgrid() + " fuse --data " + kitti + " --out " + dir.path(), &out), 2);
  EXPECT_THAT(out, HasSubstr("no depth"));
}

TEST(FuseCliRealData, SevenScenesWithSuppliedPoses) {
  DG_REQUIRE_DATA(scenes, "7scenes-redkitchen-500");
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + scenes +
                           " --set max_frames=30 --set frame_stride=3 --out " + dir.path(),
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(dir / "report.json");
  EXPECT_EQ(r["frames_read"], 30);
  EXPECT_EQ(r["frames_fused"], 10);
  EXPECT_GT(r["mesh"]["triangles"].get<int>(), 10000);
}

}  // namespace
}  // namespace dg::test
