// `dualgrid experiment convergence|farsighted|noise-room` (docs/experiments.md) on tiny settings:
// the figures are checked against ground truth (the known noise, the known wall, the GT mesh).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/test_support.h"

namespace dg::test {
namespace {

using ::testing::HasSubstr;

std::string Dualgrid() { return BinaryPath("dualgrid"); }

nlohmann::json Json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// A CSV file as rows of column -> text.
std::vector<std::map<std::string, std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<std::string> header;
  std::vector<std::map<std::string, std::string>> rows;
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string item;
    while (std::getline(ss, item, ',')) out.push_back(item);
    return out;
  };
  if (std::getline(in, line)) header = split(line);
  while (std::getline(in, line)) {
    const std::vector<std::string> cells = split(line);
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < header.size() && i < cells.size(); ++i) row[header[i]] = cells[i];
    rows.push_back(row);
  }
  return rows;
}

double Num(const std::map<std::string, std::string>& row, const std::string& key) {
  const auto it = row.find(key);
  EXPECT_NE(it, row.end()) << key;
  return it == row.end() ? NAN : std::stod(it->second);
}

int CountLines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

TEST(ExperimentCli, ConvergenceFollowsOneOverRootNAndRFusionIsAhead) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " experiment convergence --instances 16 --no-plots --out " +
                           dir.path(),
                       &out),
            0)
      << out;
  const auto rows = ReadCsv(dir / "convergence.csv");
  ASSERT_EQ(rows.size(), 16u);
  // One instance: the zero crossing of a column is one noisy depth, sigma = 5 voxels, so the
  // mean |error| is about sigma sqrt(2/pi) = 4 voxels (less on the slopes, where the column
  // crosses the profile at another pixel's depth).
  const double w1 = Num(rows[0], "weighted_error_voxels");
  EXPECT_GT(w1, 2.5);
  EXPECT_LT(w1, 4.5);
  // Averaging: the error falls like sigma / sqrt(n): 4 -> 16 instances halves it.
  const double w4 = Num(rows[3], "weighted_error_voxels");
  const double w16 = Num(rows[15], "weighted_error_voxels");
  EXPECT_NEAR(w16 / w4, 0.5, 0.1) << w4 << " " << w16;
  EXPECT_NEAR(Num(rows[0], "weighted_error_voxels") * 0.5, Num(rows[3], "weighted_error_voxels"),
              0.15 * w1);
  // RLS without forgetting is the weighted average (ALGORITHMS.md §4).
  for (const auto& row : rows) {
    EXPECT_NEAR(Num(row, "rls_error_voxels"), Num(row, "weighted_error_voxels"), 1e-3);
  }
  // The regulariser helps most while few instances are fused.
  for (int n : {1, 4}) {
    EXPECT_LT(Num(rows[n - 1], "rfusion_error_voxels"), Num(rows[n - 1], "weighted_error_voxels"))
        << n;
  }
  // Crossings not found: columns next to the two 15 cm steps, where the stencil reaches the
  // unobserved voxels more than mu behind the plateau (about 2.6 %).
  EXPECT_LT(Num(rows[0], "weighted_missing"), 0.05);
  const nlohmann::json j = Json(dir / "experiment.json");
  EXPECT_EQ(j["convergence"]["instances"], 16);
  EXPECT_TRUE(j["convergence"]["integrators"].contains("rfusion"));
}

TEST(ExperimentCli, FarsightedZeroCrossingsLandWhereTheDepthsSay) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() + " experiment farsighted --no-plots --out " + dir.path(), &out),
            0)
      << out;
  std::map<std::string, std::map<std::string, std::string>> by;
  for (const auto& row : ReadCsv(dir / "farsighted.csv")) {
    by[row.at("scenario") + "/" + row.at("fused")] = row;
  }
  ASSERT_EQ(by.size(), 10u);
  for (const char* fused : {"y0_alone", "y1_alone", "weighted", "rls", "rfusion"}) {
    // Unbiased stereo noise (about 2 voxels at 3 m): the mean landing is on the wall (the first
    // crossing from the front of a noisy TSDF lies a little in front: -0.3 voxel alone)...
    EXPECT_NEAR(Num(by[std::string("long_range/") + fused], "mean_signed_voxels"), 0.0, 0.4)
        << fused;
    // ... and with both depths 2 voxels too far along the optical axis, 30 degrees off the wall
    // normal: 2 cos 30 = 1.73 voxels beyond it.
    EXPECT_NEAR(Num(by[std::string("far_sighted/") + fused], "mean_signed_voxels"),
                2.0 * std::cos(M_PI / 6), 0.4)
        << fused;
    EXPECT_GT(Num(by[std::string("long_range/") + fused], "found_share"), 0.95) << fused;
  }
  // Two measurements beat either alone for the average of independent noise.
  EXPECT_LT(Num(by["long_range/weighted"], "mean_abs_voxels"),
            0.85 * std::min(Num(by["long_range/y0_alone"], "mean_abs_voxels"),
                            Num(by["long_range/y1_alone"], "mean_abs_voxels")));
  EXPECT_LT(Num(by["long_range/rfusion"], "std_voxels"),
            Num(by["long_range/weighted"], "std_voxels"));
  EXPECT_TRUE(std::filesystem::exists(dir / "farsighted_profile.csv"));
  EXPECT_TRUE(Json(dir / "experiment.json").contains("farsighted"));
}

TEST(ExperimentCli, NoiseRoomTinyRunWritesTheTable) {
  TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand(Dualgrid() +
                           " experiment noise-room --frames 3 --trajectories orbit "
                           "--noise none --resolution 64x48 --samples 2000 --out " +
                           dir.path(),
                       &out),
            0)
      << out;
  const auto rows = ReadCsv(dir / "noise_room.csv");
  ASSERT_EQ(rows.size(), 3u);  // 1 noise x 1 trajectory x 1 frame count x 3 integrators
  for (const auto& row : rows) {
    EXPECT_GT(Num(row, "vertices"), 100) << row.at("integrator");
    EXPECT_GT(Num(row, "completeness_within_2_voxels"), 0.02);
    // Clean depth, exact poses, 3 views of 64 x 48 px: the mesh lies within 3/4 of the 2 cm
    // voxel of the GT mesh on average (9.3 mm weighted, 7.1 mm rfusion when written).
    EXPECT_LT(Num(row, "accuracy_mean_m"), 0.015) << row.at("integrator");
  }
  std::ifstream md(dir / "noise_room.md");
  std::stringstream text;
  text << md.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("| none | 3 | rfusion |"));
  EXPECT_THAT(text.str(), HasSubstr("| none | orbit | 3 |"));
  const nlohmann::json j = Json(dir / "experiment.json");
  EXPECT_EQ(j["noise_room"]["rows"].size(), 3u);
}

TEST(ExperimentCli, BadFlagsAreOneLineAndExitTwo) {
  TempDir dir;
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"noise-room --frames 6,x", "--frames"},
      {"noise-room --trajectories orbit,spiral", "spiral"},
      {"convergence --instances 0", "--instances"},
      {"convergence --integrators weighted,kalman", "kalman"},
  };
  for (const auto& [args, key] : cases) {
    std::string out;
    EXPECT_EQ(RunCommand(Dualgrid() + " experiment " + args + " --out " + dir.path(), &out), 2)
        << args;
    EXPECT_THAT(out, HasSubstr(key)) << args;
    EXPECT_EQ(CountLines(out), 1) << out;
  }
}

}  // namespace
}  // namespace dg::test
