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
  EXPECT_EQ(r["integrator"], "rfusion") << "the default";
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

TEST_F(FuseCli, DepthFiltersSupportAndTvrRunInOrderAndAreReported) {
  // filter: support,tvr (ALGORITHMS.md §7, thesis §6.2) on the clean synthetic room: the support
  // filter removes little (image borders of thin objects), TVR barely moves clean depth, so the
  // mesh stays as accurate as without filters.
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" +
                           " --voxel-size 0.02 --set max_frames=6 --set filter=support,tvr"
                           " --set tvr.iterations=20 --out " +
                           *dir_ / "filters",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(*dir_ / "filters/report.json");
  EXPECT_EQ(r["filter"], "support,tvr");
  ASSERT_TRUE(r["filters"].contains("support"));
  ASSERT_TRUE(r["filters"].contains("tvr"));
  EXPECT_EQ(r["filters"]["tvr"]["pixels_removed"], 0);
  EXPECT_EQ(r["filters"]["support"]["timing_ms"]["count"], 6);
  EXPECT_EQ(r["filter_pixels_removed"], r["filters"]["support"]["pixels_removed"]);
  EXPECT_LT(r["filter_pixels_removed"].get<double>(), 0.01 * 6 * 640 * 480);
  EXPECT_EQ(r["config"]["tvr.iterations"], "20");
  ASSERT_EQ(RunCommand(Dualgrid() + " eval surface --no-plots --samples 100000 --gt " +
                           *dir_ / "room/gt_mesh.ply" + " --mesh " +
                           *dir_ / "filters/mesh.ply --out " + *dir_ / "eval_filters",
                       &out),
            0)
      << out;
  EXPECT_LT(Json(*dir_ / "eval_filters/surface.json")["accuracy"]["mean_m"].get<double>(), 0.005);
}

TEST_F(FuseCli, BadFilterListsAndOptionsAreOneLine) {
  std::string out;
  for (const char* bad : {"filter=support,median", "filter=tvr,tvr", "filter=support,",
                          "support.min_support_pairs=-1", "tvr.tgv_weight=0"}) {
    const std::string set = bad;
    const std::string extra = set.rfind("filter=", 0) == 0 ? "" : " --set filter=support,tvr";
    EXPECT_EQ(RunCommand(Dualgrid() + " fuse --data " + *dir_ / "room" + " --set " + set + extra +
                             " --out " + *dir_ / "bad_filter",
                         &out),
              2)
        << bad;
    const std::string key = set.substr(0, set.find('='));
    EXPECT_THAT(out, HasSubstr(key)) << bad;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  }
}

TEST(BenchFiltersCli, ComparesSorfSupportAndTvrOnTheSameFrames) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " bench filters --frames 1 --tvr-iterations 10 --out " +
                           dir / "filters.json",
                       &out),
            0)
      << out;
  const nlohmann::json j = Json(dir / "filters.json");
  for (const char* f : {"sorf", "support"}) {
    EXPECT_GT(j[f]["outlier_recall"].get<double>(), 0.8) << f;
    EXPECT_LT(j[f]["inlier_loss"].get<double>(), 0.05) << f;
    EXPECT_GT(j[f]["median_cpu_ms"].get<double>(), 0.0) << f;
  }
  EXPECT_LT(j["tvr"]["rms_smooth_after_m"].get<double>(),
            j["tvr"]["rms_smooth_before_m"].get<double>());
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

namespace dg::test {
namespace {

TEST(FuseCliTruncation, FollowsTheFirstFramesNoiseUnlessConfigured) {
  // Gaussian depth noise of 2 cm at 2 cm voxels: the band must hold it, so mu = 6 sigma = 12 cm
  // (3 voxels more than the 4-voxel floor); the clean room of the fixture above gets 8 cm.
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " synth --scene room --frames 2 --noise gaussian " +
                           "--gaussian-sigma 0.02 --no-mesh --out " + dir / "noisy",
                       &out),
            0)
      << out;
  ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + dir / "noisy" + " --voxel-size 0.02 --out " +
                           dir / "auto",
                       &out),
            0)
      << out;
  const nlohmann::json r = Json(dir / "auto/report.json");
  EXPECT_NEAR(r["truncation_m"].get<double>(), 0.12, 0.012);
  EXPECT_THAT(r["truncation_source"].get<std::string>(), HasSubstr("auto"));
  ASSERT_EQ(RunCommand(Dualgrid() + " fuse --data " + dir / "noisy" +
                           " --voxel-size 0.02 --set truncation_m=0.1 --out " + dir / "set",
                       &out),
            0)
      << out;
  const nlohmann::json s = Json(dir / "set/report.json");
  EXPECT_DOUBLE_EQ(s["truncation_m"].get<double>(), 0.1);
  EXPECT_EQ(s["truncation_source"], "config");
}

}  // namespace
}  // namespace dg::test
