// TumReader: list association, associations.txt, ground truth association and dropped frames,
// intrinsics sources and presets, depth scaling, and one test per kind of bad input.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/tum_reader.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string OpenError(const std::string& dir, const DatasetOptions& options = {}) {
  return InputErrorMessage([&] { TumReader reader(dir, options); });
}

TEST(TumReader, ReadsTheSyntheticSequence) {
  TempDir dir;
  MakeTum(dir.path());
  const TumReader reader(dir.path());
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.type, DatasetType::kTum);
  EXPECT_EQ(info.num_frames, 4u);
  EXPECT_EQ(info.intrinsics_source, "camera.txt");
  EXPECT_EQ(info.camera, (Camera{30, 31, 15.5, 11.5, 32, 24}));
  EXPECT_TRUE(info.has_depth);
  EXPECT_TRUE(info.has_color);
  EXPECT_TRUE(info.has_poses);
  EXPECT_FALSE(info.stereo);
  EXPECT_EQ(info.frames_dropped_no_pose, 0u);
  EXPECT_EQ(info.timestamps_source, "depth.txt");
  EXPECT_THAT(info.depth_encoding, HasSubstr("5000"));

  for (int i = 0; i < 4; ++i) {
    const Frame frame = reader.Read(static_cast<std::size_t>(i));
    EXPECT_EQ(frame.t_ns, SecondsToNs(std::round(TumDepthTime(i) * 1e6) / 1e6));  // depth time
    ASSERT_EQ(frame.depth.type(), CV_32FC1);
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 0)));  // raw 0
    EXPECT_FLOAT_EQ(frame.depth.at<float>(5, 5), static_cast<float>((5000 + 1000 * i) / 5000.0));
    EXPECT_EQ(frame.color.type(), CV_8UC3);
    EXPECT_EQ(cv::norm(frame.color, ColorPattern(32, 24, i), cv::NORM_INF), 0.0);
    EXPECT_EQ(frame.gray.type(), CV_8UC1);
    ASSERT_TRUE(frame.T_w_c);
    // GT at 100 Hz has tx = t; the nearest sample is within 5 ms.
    EXPECT_NEAR(frame.T_w_c->translation().x(), NsToSeconds(frame.t_ns), 0.0051);
    EXPECT_THAT(frame.source, HasSubstr("depth/"));
  }
  ASSERT_TRUE(reader.Poses());
  EXPECT_EQ(reader.Poses()->size(), 4u);
}

TEST(TumReader, UsesAssociationsFileWhenPresent) {
  TempDir dir;
  MakeTum(dir.path(), 4, true, false);
  // Pair frame 2's depth with frame 0's rgb to prove the file is obeyed; skip frames 1 and 3.
  const std::string r0 = TumTimeName(TumRgbTime(0)), d0 = TumTimeName(TumDepthTime(0));
  const std::string d2 = TumTimeName(TumDepthTime(2));
  WriteTextFile(dir / "associations.txt",
                "# t_rgb rgb t_depth depth\n" + r0 + " rgb/" + r0 + ".png " + d0 + " depth/" + d0 +
                    ".png\n" + r0 + " rgb/" + r0 + ".png " + d2 + " depth/" + d2 + ".png\n");
  const TumReader reader(dir.path());
  EXPECT_EQ(reader.Size(), 2u);
  EXPECT_THAT(reader.Info().timestamps_source, HasSubstr("associations.txt"));
  const Frame frame = reader.Read(1);
  EXPECT_FLOAT_EQ(frame.depth.at<float>(5, 5), 7000.0f / 5000.0f);
  EXPECT_EQ(cv::norm(frame.color, ColorPattern(32, 24, 0), cv::NORM_INF), 0.0);
  EXPECT_FALSE(reader.Info().has_poses);
}

TEST(TumReader, DepthWithoutRgbWithinToleranceIsLeftOut) {
  TempDir dir;
  MakeTum(dir.path());
  DatasetOptions options;
  options.association_tolerance_s = 0.004;  // rgb is 5 ms before depth
  EXPECT_THAT(OpenError(dir.path(), options), AllOf(HasSubstr("depth.txt"), HasSubstr("0.004 s")));

  // Move one rgb entry 50 ms away: that depth image loses its partner.
  std::string rgb = ReadAll(dir / "rgb.txt");
  const std::string r3 = TumTimeName(TumRgbTime(3));
  rgb.replace(rgb.find(r3 + " "), r3.size(), TumTimeName(TumRgbTime(3) + 0.05));
  WriteTextFile(dir / "rgb.txt", rgb);
  const TumReader reader(dir.path());
  EXPECT_EQ(reader.Size(), 3u);
  ASSERT_FALSE(reader.Info().notes.empty());
  EXPECT_THAT(reader.Info().notes[0], HasSubstr("1 depth images have no rgb"));
}

TEST(TumReader, FramesWithoutGroundTruthAreDroppedAndCounted) {
  TempDir dir;
  MakeTum(dir.path(), 4, true, false);
  // Ground truth covers only the first two frames.
  WriteTextFile(dir / "groundtruth.txt",
                "# t tx ty tz qx qy qz qw\n" + TumTimeName(TumDepthTime(0)) + " 1 0 0 0 0 0 1\n" +
                    TumTimeName(TumDepthTime(1) + 0.01) + " 2 0 0 0 0 0 1\n");
  const TumReader reader(dir.path());
  EXPECT_EQ(reader.Size(), 2u);
  EXPECT_EQ(reader.Info().frames_dropped_no_pose, 2u);
  ASSERT_FALSE(reader.Info().notes.empty());
  EXPECT_THAT(reader.Info().notes.back(), HasSubstr("2 frames have no ground-truth pose"));
  EXPECT_DOUBLE_EQ(reader.Read(1).T_w_c->translation().x(), 2.0);
  EXPECT_EQ(reader.Poses()->size(), 2u);
}

TEST(TumReader, AssociateByTimeIsOneToOneAndNearestFirst) {
  auto list = [](std::vector<double> times) {
    std::vector<TumListEntry> entries;
    for (double t : times) entries.push_back({SecondsToNs(t), "", 0});
    return entries;
  };
  // b[0] and b[1] both want a[1]; the closer pair wins, the other takes a[0] if within tolerance.
  const auto a = list({0.98, 1.00, 2.00});
  const auto b = list({0.995, 1.001, 1.99});
  const auto pairs = AssociateByTime(a, b, SecondsToNs(0.03));
  ASSERT_EQ(pairs.size(), 3u);
  using Pairs = std::vector<std::pair<std::size_t, std::size_t>>;
  EXPECT_EQ(pairs, (Pairs{{0, 0}, {1, 1}, {2, 2}}));
  EXPECT_EQ(AssociateByTime(a, b, SecondsToNs(0.01)).size(), 2u);
}

TEST(TumReader, PresetsAndConfigCamera) {
  const auto fr1 = TumCameraPreset("tum_fr1");
  ASSERT_TRUE(fr1);
  EXPECT_EQ(*fr1, (Camera{517.3, 516.5, 318.6, 255.3, 640, 480}));
  EXPECT_EQ(*TumCameraPreset("tum_fr2"), (Camera{520.9, 521.0, 325.1, 249.7, 640, 480}));
  EXPECT_EQ(*TumCameraPreset("tum_fr3"), (Camera{535.4, 539.2, 320.1, 247.6, 640, 480}));
  const auto icl = TumCameraPreset("icl_nuim");
  ASSERT_TRUE(icl);
  EXPECT_DOUBLE_EQ(icl->fy, 480.0);  // published as -480: y flipped, see the preset's comment
  EXPECT_DOUBLE_EQ(icl->fx, 481.2);
  EXPECT_FALSE(TumCameraPreset("kinect"));
}

TEST(TumReader, IntrinsicsPriorityCameraTxtThenConfigThenPreset) {
  TempDir dir;
  MakeTum(dir.path(), 2, /*camera_txt=*/false);
  DatasetOptions options;
  options.camera_preset = "tum_fr1";
  // The preset is 640x480 but the images are 32x24: the error names the depth file and the preset.
  EXPECT_THAT(OpenError(dir.path(), options),
              AllOf(HasSubstr("depth/"), HasSubstr("32x24"), HasSubstr("preset tum_fr1")));
  options.camera = Camera{40, 40, 16, 12, 32, 24};
  const TumReader with_config(dir.path(), options);
  EXPECT_EQ(with_config.Info().intrinsics_source, "config");
  EXPECT_DOUBLE_EQ(with_config.Info().camera.fx, 40.0);
  WriteTextFile(dir / "camera.txt", "30 31 15.5 11.5 32 24");
  const TumReader with_file(dir.path(), options);
  EXPECT_EQ(with_file.Info().intrinsics_source, "camera.txt");
  EXPECT_DOUBLE_EQ(with_file.Info().camera.fx, 30.0);
}

TEST(TumReader, PresetMatchingTheImages) {
  TempDir dir;
  MakeTum(dir.path(), 1, /*camera_txt=*/false, /*groundtruth=*/false);
  WriteImage(dir / ("depth/" + TumTimeName(TumDepthTime(0)) + ".png"), Depth16(640, 480, 5000));
  WriteImage(dir / ("rgb/" + TumTimeName(TumRgbTime(0)) + ".png"), ColorPattern(640, 480, 0));
  DatasetOptions options;
  options.camera_preset = "icl_nuim";
  const TumReader reader(dir.path(), options);
  EXPECT_EQ(reader.Info().intrinsics_source, "preset icl_nuim");
  EXPECT_EQ(reader.Info().camera.width, 640);
}

TEST(TumReader, LoadColorFalseKeepsGrey) {
  TempDir dir;
  MakeTum(dir.path(), 2);
  DatasetOptions options;
  options.load_color = false;
  const TumReader reader(dir.path(), options);
  EXPECT_FALSE(reader.Info().has_color);
  const Frame frame = reader.Read(1);
  EXPECT_TRUE(frame.color.empty());
  EXPECT_EQ(frame.gray.type(), CV_8UC1);
}

// ---- bad input: one test per case ----

TEST(TumReaderErrors, MissingFolder) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir / "absent"), HasSubstr(dir / "absent"));
}

TEST(TumReaderErrors, MissingRgbTxt) {
  TempDir dir;
  MakeTum(dir.path());
  fs::remove(dir / "rgb.txt");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("rgb.txt"));
}

TEST(TumReaderErrors, NoIntrinsicsListsTheThreeWays) {
  TempDir dir;
  MakeTum(dir.path(), 2, /*camera_txt=*/false);
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr(dir.path()), HasSubstr("camera.txt"), HasSubstr("--camera"),
                    HasSubstr("--camera-preset"), HasSubstr("tum_fr1")));
}

TEST(TumReaderErrors, UnknownPreset) {
  TempDir dir;
  MakeTum(dir.path(), 2, /*camera_txt=*/false);
  DatasetOptions options;
  options.camera_preset = "tum_fr9";
  EXPECT_THAT(OpenError(dir.path(), options),
              AllOf(HasSubstr("camera_preset"), HasSubstr("tum_fr9")));
}

TEST(TumReaderErrors, CameraTxtMalformed) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "camera.txt", "# fx fy cx cy w h\n30 31 15.5 11.5 32\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("camera.txt:2"), HasSubstr("expected 6 fields")));
}

TEST(TumReaderErrors, CameraTxtNegativeFocal) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "camera.txt", "30 -31 15.5 11.5 32 24\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("camera.txt:1"), HasSubstr("fy")));
}

TEST(TumReaderErrors, MissingDepthImageIsFoundAtOpen) {
  TempDir dir;
  MakeTum(dir.path());
  const std::string name = "depth/" + TumTimeName(TumDepthTime(2)) + ".png";
  fs::remove(dir / name);
  // Line 6: three header comments, then frames 0, 1, 2.
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr(name), HasSubstr("missing"), HasSubstr("depth.txt:6")));
}

TEST(TumReaderErrors, TruncatedDepthPngInRead) {
  TempDir dir;
  MakeTum(dir.path());
  const std::string name = "depth/" + TumTimeName(TumDepthTime(2)) + ".png";
  TruncateFile(dir / name);
  const TumReader reader(dir.path());
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(2); }),
              AllOf(HasSubstr(name), HasSubstr("truncated")));
}

TEST(TumReaderErrors, EightBitDepth) {
  TempDir dir;
  MakeTum(dir.path());
  const std::string name = "depth/" + TumTimeName(TumDepthTime(0)) + ".png";
  WriteImage(dir / name, GrayPattern(32, 24, 0));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr(name), HasSubstr("16-bit"), HasSubstr("8-bit")));
}

TEST(TumReaderErrors, DepthSizeDiffersFromCameraTxt) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "camera.txt", "30 31 15.5 11.5 64 48\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("depth/"), HasSubstr("camera.txt"), HasSubstr("64x48")));
}

TEST(TumReaderErrors, RgbSizeDiffersFromDepth) {
  TempDir dir;
  MakeTum(dir.path());
  const std::string name = "rgb/" + TumTimeName(TumRgbTime(0)) + ".png";
  WriteImage(dir / name, ColorPattern(30, 24, 0));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr(name), HasSubstr("30x24")));
}

TEST(TumReaderErrors, RgbTimesNotIncreasing) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "rgb.txt", "# c\n1.0 rgb/a.png\n1.2 rgb/b.png\n1.1 rgb/c.png\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("rgb.txt:4"), HasSubstr("not increasing")));
}

TEST(TumReaderErrors, DepthTimesDuplicate) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "depth.txt", "1.0 depth/a.png\n1.0 depth/b.png\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("depth.txt:2"), HasSubstr("duplicate")));
}

TEST(TumReaderErrors, ListLineWithExtraField) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "depth.txt", "# c\n1.0 depth/a.png\n1.1 depth/b.png extra\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("depth.txt:3"), HasSubstr("expected 2 fields")));
}

TEST(TumReaderErrors, AssociationsListMissingRgb) {
  TempDir dir;
  MakeTum(dir.path());
  const std::string d0 = TumTimeName(TumDepthTime(0));
  WriteTextFile(dir / "associations.txt", "1.0 rgb/none.png " + d0 + " depth/" + d0 + ".png\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("rgb/none.png"), HasSubstr("associations.txt:1")));
}

TEST(TumReaderErrors, AssociationsMalformedTime) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "associations.txt", "1.0 rgb/a.png 1.0x depth/a.png\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("associations.txt:1"), HasSubstr("1.0x")));
}

TEST(TumReaderErrors, GroundTruthNaN) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "groundtruth.txt", "# gt\n1.0 0 0 0 0 0 0 1\n1.01 nan 0 0 0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("groundtruth.txt:3"), HasSubstr("nan")));
}

TEST(TumReaderErrors, GroundTruthQuaternionNotUnit) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "groundtruth.txt", "1.0 0 0 0 0 0 0 2\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("groundtruth.txt:1"), HasSubstr("unit")));
}

TEST(TumReaderErrors, GroundTruthNotIncreasing) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "groundtruth.txt", "1.0 0 0 0 0 0 0 1\n0.9 0 0 0 0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("groundtruth.txt:2"), HasSubstr("not increasing")));
}

TEST(TumReaderErrors, GroundTruthCoversNoFrame) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "groundtruth.txt", "100.0 0 0 0 0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("groundtruth.txt"), HasSubstr("no frame")));
}

TEST(TumReaderErrors, GroundTruthWithoutTimestamps) {
  TempDir dir;
  MakeTum(dir.path());
  WriteTextFile(dir / "groundtruth.txt", KittiPoseLine(0) + "\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("groundtruth.txt"), HasSubstr("timestamps")));
}

}  // namespace
}  // namespace dg::test
