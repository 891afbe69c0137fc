// KittiReader: layouts (image_0/1, image_2/3, image_l/r), calib.txt variants, times and poses,
// one test per kind of bad input, and the real kitti-06-stereo-51 sequence.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/kitti_reader.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string OpenError(const std::string& dir, const DatasetOptions& options = {}) {
  return InputErrorMessage([&] { KittiReader reader(dir, options); });
}

TEST(KittiReader, ReadsTheSyntheticSequence) {
  TempDir dir;
  MakeKitti(dir.path());
  const KittiReader reader(dir.path());
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.type, DatasetType::kKitti);
  EXPECT_EQ(info.num_frames, 3u);
  EXPECT_EQ(info.camera.width, 40);
  EXPECT_EQ(info.camera.height, 30);
  EXPECT_DOUBLE_EQ(info.camera.fx, 500.0);
  EXPECT_DOUBLE_EQ(info.camera.cx, 20.0);
  EXPECT_DOUBLE_EQ(info.camera.cy, 15.0);
  ASSERT_TRUE(info.stereo.has_value());
  EXPECT_DOUBLE_EQ(info.stereo->baseline_m, 0.5);
  EXPECT_FALSE(info.has_depth);
  EXPECT_FALSE(info.has_color);
  EXPECT_TRUE(info.has_poses);
  EXPECT_EQ(info.depth_encoding, "stereo (disparity from the pair)");
  EXPECT_EQ(info.timestamps_source, "times.txt");
  EXPECT_THAT(info.intrinsics_source, HasSubstr("calib.txt"));

  for (std::size_t i = 0; i < reader.Size(); ++i) {
    const Frame frame = reader.Read(i);
    EXPECT_EQ(frame.id.value(), static_cast<std::int64_t>(i));
    EXPECT_EQ(frame.t_ns, static_cast<TimeNs>(i) * 100'000'000);
    ASSERT_TRUE(frame.IsStereo());
    EXPECT_EQ(frame.gray.type(), CV_8UC1);
    EXPECT_EQ(cv::norm(frame.gray, GrayPattern(40, 30, static_cast<int>(i)), cv::NORM_INF), 0.0);
    EXPECT_EQ(
        cv::norm(frame.gray_right, GrayPattern(40, 30, static_cast<int>(i) + 100), cv::NORM_INF),
        0.0);
    ASSERT_TRUE(frame.T_w_c.has_value());
    EXPECT_NEAR(frame.T_w_c->translation().z(), 0.5 * static_cast<double>(i), 1e-12);
    EXPECT_THAT(frame.source, HasSubstr(Fmt("image_0/%06d.png", static_cast<int>(i))));
    EXPECT_FALSE(frame.HasDepth());
  }
  const auto poses = reader.Poses();
  ASSERT_TRUE(poses.has_value());
  ASSERT_EQ(poses->size(), 3u);
  EXPECT_EQ((*poses)[2].t_ns, 200'000'000);
}

TEST(KittiReader, FirstFrameCopiesAreIndependent) {
  TempDir dir;
  MakeKitti(dir.path());
  const KittiReader reader(dir.path());
  Frame a = reader.Read(0);
  a.gray.setTo(0);
  const Frame b = reader.Read(0);
  EXPECT_EQ(cv::norm(b.gray, GrayPattern(40, 30, 0), cv::NORM_INF), 0.0);
}

TEST(KittiReader, UnlabelledCalibWithoutTrailingNewline) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n"
                "7.070912e+02 0 6.018873e+02 -3.798145e+02 0 7.070912e+02 1.831104e+02 0 0 0 1 0");
  const KittiReader reader(dir.path());
  EXPECT_DOUBLE_EQ(reader.Info().camera.fx, 707.0912);
  EXPECT_NEAR(reader.Info().stereo->baseline_m, 379.8145 / 707.0912, 1e-12);
}

TEST(KittiReader, ColourPairUsesP2P3AndMovesPosesToCamera2) {
  TempDir dir;
  KittiLayout layout;
  layout.left = "image_2";
  layout.right = "image_3";
  MakeKitti(dir.path(), layout);
  // KITTI seq 00 style: P2 has tx = +46.8878 (camera 2 sits ~6 cm left of camera 0).
  WriteTextFile(dir / "calib.txt",
                "P0: 700 0 20 0 0 700 15 0 0 0 1 0\n"
                "P1: 700 0 20 -378 0 700 15 0 0 0 1 0\n"
                "P2: 700 0 20 46.2 0 700 15 0 0 0 1 0\n"
                "P3: 700 0 20 -333.9 0 700 15 0 0 0 1 0\n"
                "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  const KittiReader reader(dir.path());
  EXPECT_NEAR(reader.Info().stereo->baseline_m, (46.2 + 333.9) / 700.0, 1e-12);
  EXPECT_THAT(reader.Info().intrinsics_source, HasSubstr("P2"));
  const auto poses = reader.Poses();
  ASSERT_TRUE(poses);
  // Pose 0 of camera 0 is the identity: camera 2's centre is at x = -46.2 / 700 m.
  EXPECT_NEAR((*poses)[0].T_w_c.translation().x(), -46.2 / 700.0, 1e-12);
  EXPECT_NEAR((*poses)[1].T_w_c.translation().z(), 0.5, 1e-12);
}

TEST(KittiReader, ImageLImageRFolders) {
  TempDir dir;
  KittiLayout layout;
  layout.left = "image_l";
  layout.right = "image_r";
  MakeKitti(dir.path(), layout);
  const KittiReader reader(dir.path());
  EXPECT_EQ(reader.Size(), 3u);
  EXPECT_THAT(reader.Read(1).source, HasSubstr("image_l/000001.png"));
}

TEST(KittiReader, ColourImagesGiveGreyAndColour) {
  TempDir dir;
  KittiLayout layout;
  layout.left = "image_2";
  layout.right = "image_3";
  MakeKitti(dir.path(), layout);
  for (int i = 0; i < 3; ++i) {
    WriteImage(dir / ("image_2/" + Fmt("%06d.png", i)), ColorPattern(40, 30, i));
  }
  // Two unlabelled lines: they are the pair in use, whatever the folder names.
  WriteTextFile(dir / "calib.txt",
                "500 0 20 0 0 500 15 0 0 0 1 0\n500 0 20 -250 0 500 15 0 0 0 1 0\n");
  const KittiReader with_color(dir.path());
  EXPECT_TRUE(with_color.Info().has_color);
  const Frame frame = with_color.Read(1);
  EXPECT_EQ(frame.color.type(), CV_8UC3);
  EXPECT_EQ(frame.gray.type(), CV_8UC1);

  DatasetOptions options;
  options.load_color = false;
  const KittiReader without(dir.path(), options);
  EXPECT_FALSE(without.Info().has_color);
  EXPECT_TRUE(without.Read(1).color.empty());
}

TEST(KittiReader, LabelledFileWithoutP2ForImage2IsAnError) {
  TempDir dir;
  KittiLayout layout;
  layout.left = "image_2";
  layout.right = "image_3";
  MakeKitti(dir.path(), layout);
  WriteTextFile(dir / "calib.txt",
                std::string(kKittiCalibLabelled) + "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt"), HasSubstr("P2")));
}

TEST(KittiReader, WithoutTimesFramesAreTenHertz) {
  TempDir dir;
  KittiLayout layout;
  layout.times = false;
  MakeKitti(dir.path(), layout);
  const KittiReader reader(dir.path());
  EXPECT_EQ(reader.Read(2).t_ns, 200'000'000);
  EXPECT_THAT(reader.Info().timestamps_source, HasSubstr("0.1 s"));
  ASSERT_FALSE(reader.Info().notes.empty());
  EXPECT_THAT(reader.Info().notes[0], HasSubstr("times.txt"));
}

TEST(KittiReader, WithoutPosesHasNoPoses) {
  TempDir dir;
  KittiLayout layout;
  layout.poses = false;
  MakeKitti(dir.path(), layout);
  const KittiReader reader(dir.path());
  EXPECT_FALSE(reader.Info().has_poses);
  EXPECT_FALSE(reader.Poses().has_value());
  EXPECT_FALSE(reader.Read(1).T_w_c.has_value());
}

TEST(KittiReader, StampedPosesGiveTimesWhenTimesTxtIsAbsent) {
  TempDir dir;
  KittiLayout layout;
  layout.times = false;
  MakeKitti(dir.path(), layout);
  WriteTextFile(dir / "poses.txt", "0 " + KittiPoseLine(0) + "\n0.25 " + KittiPoseLine(1) +
                                       "\n0.5 " + KittiPoseLine(2) + "\n");
  const KittiReader reader(dir.path());
  EXPECT_EQ(reader.Read(1).t_ns, 250'000'000);
  EXPECT_NEAR(reader.Read(2).T_w_c->translation().z(), 2.0, 1e-12);
}

TEST(KittiReader, ExplicitPosesPathOption) {
  TempDir dir;
  KittiLayout layout;
  layout.poses = false;
  MakeKitti(dir.path(), layout);
  WriteTextFile(dir / "elsewhere/06.txt",
                KittiPoseLine(7) + "\n" + KittiPoseLine(8) + "\n" + KittiPoseLine(9));
  DatasetOptions options;
  options.poses_path = dir / "elsewhere/06.txt";
  const KittiReader reader(dir.path(), options);
  EXPECT_TRUE(reader.Info().has_poses);
  EXPECT_NEAR(reader.Read(2).T_w_c->translation().z(), 9.0, 1e-12);
}

// ---- bad input: one test per case ----

TEST(KittiReaderErrors, MissingFolder) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir / "nope"), HasSubstr(dir / "nope"));
}

TEST(KittiReaderErrors, MissingCalib) {
  TempDir dir;
  MakeKitti(dir.path());
  fs::remove(dir / "calib.txt");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("calib.txt"));
}

TEST(KittiReaderErrors, MissingRightFolder) {
  TempDir dir;
  MakeKitti(dir.path());
  fs::remove_all(dir / "image_1");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("image_1"));
}

TEST(KittiReaderErrors, MissingRightImage) {
  TempDir dir;
  MakeKitti(dir.path());
  fs::remove(dir / "image_1/000001.png");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("image_1/000001.png"));
}

TEST(KittiReaderErrors, ExtraRightImage) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteImage(dir / "image_1/000003.png", GrayPattern(40, 30, 3));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("image_1"), HasSubstr("4 images")));
}

TEST(KittiReaderErrors, EmptyImageFolder) {
  TempDir dir;
  fs::create_directories(dir / "image_0");
  fs::create_directories(dir / "image_1");
  WriteTextFile(dir / "calib.txt", kKittiCalibLabelled);
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("image_0"), HasSubstr("no images")));
}

TEST(KittiReaderErrors, TruncatedFirstImageAtOpen) {
  TempDir dir;
  MakeKitti(dir.path());
  TruncateFile(dir / "image_0/000000.png");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("image_0/000000.png"), HasSubstr("truncated")));
}

TEST(KittiReaderErrors, TruncatedLaterImageInRead) {
  TempDir dir;
  MakeKitti(dir.path());
  TruncateFile(dir / "image_1/000002.png");
  const KittiReader reader(dir.path());  // only the first pair is decoded at open time
  EXPECT_NO_THROW(reader.Read(1));
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(2); }), HasSubstr("image_1/000002.png"));
}

TEST(KittiReaderErrors, GarbageImage) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "image_0/000000.png", "this is not a png");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("image_0/000000.png"));
}

TEST(KittiReaderErrors, LeftRightSizeDiffer) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteImage(dir / "image_1/000000.png", GrayPattern(41, 30, 0));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("image_1/000000.png"), HasSubstr("41x30")));
}

TEST(KittiReaderErrors, LaterFrameSizeDiffersInRead) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteImage(dir / "image_0/000002.png", GrayPattern(40, 31, 0));
  const KittiReader reader(dir.path());
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(2); }),
              AllOf(HasSubstr("image_0/000002.png"), HasSubstr("40x31"), HasSubstr("40x30")));
}

TEST(KittiReaderErrors, SixteenBitImage) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteImage(dir / "image_0/000000.png", cv::Mat(30, 40, CV_16UC1, cv::Scalar(1000)));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("image_0/000000.png"), HasSubstr("8-bit")));
}

TEST(KittiReaderErrors, TimesNotIncreasing) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "times.txt", "0.0\n0.2\n0.1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("times.txt:3"), HasSubstr("not increasing")));
}

TEST(KittiReaderErrors, DuplicateTimes) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "times.txt", "0.0\n0.1\n0.1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("times.txt:3"), HasSubstr("duplicate")));
}

TEST(KittiReaderErrors, TimesCountDiffers) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "times.txt", "0.0\n0.1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("times.txt"), HasSubstr("2 times")));
}

TEST(KittiReaderErrors, TimesMalformedNumber) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "times.txt", "0.0\n0.1x\n0.2\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("times.txt:2"), HasSubstr("0.1x")));
}

TEST(KittiReaderErrors, CalibMalformedNumber) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 20 0 0 500 15 0 0 0 1 0\nP1: 500 0 20 abc 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:2"), HasSubstr("abc")));
}

TEST(KittiReaderErrors, CalibTooFewNumbers) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 20 0 0 500 15 0 0 0 1\nP1: 500 0 20 -250 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:1"), HasSubstr("found 11")));
}

TEST(KittiReaderErrors, CalibNaN) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 nan 0 0 500 15 0 0 0 1 0\nP1: 500 0 20 -250 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:1"), HasSubstr("NaN")));
}

TEST(KittiReaderErrors, CalibMissingRightMatrix) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt", "P0: 500 0 20 0 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt"), HasSubstr("P1")));
}

TEST(KittiReaderErrors, CalibNonPositiveBaseline) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 20 0 0 500 15 0 0 0 1 0\nP1: 500 0 20 0 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:2"), HasSubstr("baseline")));
}

TEST(KittiReaderErrors, CalibNotRectified) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 20 0 0 500 15 0 0 0 1 0\nP1: 510 0 20 -250 0 510 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:2"), HasSubstr("rectified")));
}

TEST(KittiReaderErrors, CalibMixedLabels) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "calib.txt",
                "P0: 500 0 20 0 0 500 15 0 0 0 1 0\n500 0 20 -250 0 500 15 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("calib.txt:2"), HasSubstr("label")));
}

TEST(KittiReaderErrors, PoseNaN) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "poses.txt",
                KittiPoseLine(0) + "\n1 0 0 0 0 1 0 0 0 0 1 inf\n" + KittiPoseLine(1));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("poses.txt:2"), HasSubstr("inf")));
}

TEST(KittiReaderErrors, PoseNotOrthonormal) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "poses.txt",
                KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n1 0.1 0 0 0 1 0 0 0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("poses.txt:3"), HasSubstr("orthonormal")));
}

TEST(KittiReaderErrors, PoseMalformedLine) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "poses.txt",
                KittiPoseLine(0) + "\n1 0 0 0 0 1 0 0 0 0 1\n" + KittiPoseLine(1));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("poses.txt:2"), HasSubstr("fields")));
}

TEST(KittiReaderErrors, PoseCountDiffers) {
  TempDir dir;
  MakeKitti(dir.path());
  WriteTextFile(dir / "poses.txt", KittiPoseLine(0) + "\n" + KittiPoseLine(1) + "\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("poses.txt"), HasSubstr("2 poses"), HasSubstr("3 images")));
}

TEST(KittiReaderErrors, ExplicitPosesPathMissing) {
  TempDir dir;
  MakeKitti(dir.path());
  DatasetOptions options;
  options.poses_path = dir / "no_such_poses.txt";
  EXPECT_THAT(OpenError(dir.path(), options), HasSubstr("no_such_poses.txt"));
}

// ---- real data ----

TEST(KittiReaderRealData, Sequence06First51Frames) {
  DG_REQUIRE_DATA(kitti, "kitti-06-stereo-51");
  const KittiReader reader(kitti);
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.num_frames, 51u);
  EXPECT_EQ(info.camera.width, 1226);
  EXPECT_EQ(info.camera.height, 370);
  EXPECT_DOUBLE_EQ(info.camera.fx, 707.0912);
  EXPECT_DOUBLE_EQ(info.camera.cx, 601.8873);
  EXPECT_DOUBLE_EQ(info.camera.cy, 183.1104);
  ASSERT_TRUE(info.stereo);
  EXPECT_NEAR(info.stereo->baseline_m, 0.537, 1e-3);
  EXPECT_NEAR(info.stereo->baseline_m, 379.8145 / 707.0912, 1e-9);
  EXPECT_TRUE(info.has_poses);
  EXPECT_EQ(info.timestamps_source, "times.txt");
  const auto poses = reader.Poses();
  ASSERT_TRUE(poses);
  EXPECT_EQ(poses->size(), 51u);
  // poses.txt line 2: "... -1.401751e-02 ... -2.820321e-02 ... 1.198998e+00"; times.txt line
  // 2: 1.044989e-01.
  EXPECT_NEAR((*poses)[1].T_w_c.translation().x(), -1.401751e-02, 1e-9);
  EXPECT_NEAR((*poses)[1].T_w_c.translation().y(), -2.820321e-02, 1e-9);
  EXPECT_NEAR((*poses)[1].T_w_c.translation().z(), 1.198998, 1e-9);
  EXPECT_EQ((*poses)[1].t_ns, 104'498'900);

  const Frame frame = reader.Read(0);
  EXPECT_EQ(frame.gray.type(), CV_8UC1);
  EXPECT_EQ(frame.gray_right.type(), CV_8UC1);
  EXPECT_EQ(frame.gray.cols, 1226);
  EXPECT_EQ(frame.gray.rows, 370);
  EXPECT_EQ(frame.gray_right.size(), frame.gray.size());
  EXPECT_GT(cv::norm(frame.gray, frame.gray_right, cv::NORM_L1), 0.0);  // two different views
}

}  // namespace
}  // namespace dg::test
