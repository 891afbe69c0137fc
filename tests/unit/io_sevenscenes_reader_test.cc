// SevenScenesReader: frame numbering, 4x4 poses, intrinsics, millimetre depth with 0 / 65535
// invalid, one test per kind of bad input, and the real 7scenes-redkitchen-500 folder.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/sevenscenes_reader.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string OpenError(const std::string& dir) {
  return InputErrorMessage([&] { SevenScenesReader reader(dir); });
}

TEST(SevenScenesReader, ReadsTheSyntheticFolder) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  const SevenScenesReader reader(dir.path());
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.type, DatasetType::kSevenScenes);
  EXPECT_EQ(info.num_frames, 3u);
  EXPECT_EQ(info.camera, (Camera{30, 30, 16, 12, 32, 24}));
  EXPECT_EQ(info.intrinsics_source, "camera-intrinsics.txt");
  EXPECT_TRUE(info.has_depth);
  EXPECT_TRUE(info.has_color);
  EXPECT_TRUE(info.has_poses);
  EXPECT_THAT(info.depth_encoding, HasSubstr("65535"));
  for (int n = 0; n < 3; ++n) {
    const Frame frame = reader.Read(static_cast<std::size_t>(n));
    EXPECT_EQ(frame.t_ns, SecondsToNs(n / 30.0));
    ASSERT_EQ(frame.depth.type(), CV_32FC1);
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 0)));  // raw 0
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 1)));  // raw 65535
    EXPECT_FLOAT_EQ(frame.depth.at<float>(3, 3), static_cast<float>((1000 + 100 * n) * 0.001));
    EXPECT_EQ(frame.color.type(), CV_8UC3);
    EXPECT_EQ(frame.gray.type(), CV_8UC1);
    ASSERT_TRUE(frame.T_w_c);
    EXPECT_NEAR(frame.T_w_c->translation().x(), 0.1 * n, 1e-12);
    EXPECT_THAT(frame.source, HasSubstr(Fmt("frame-%06d.depth.png", n)));
  }
}

TEST(SevenScenesReader, FramesMayStartAfterZero) {
  TempDir dir;
  MakeSevenScenes(dir.path(), 2, 5);
  const SevenScenesReader reader(dir.path());
  EXPECT_EQ(reader.Size(), 2u);
  EXPECT_EQ(reader.Read(0).t_ns, SecondsToNs(5 / 30.0));
  EXPECT_NEAR(reader.Read(1).T_w_c->translation().x(), 0.6, 1e-12);
  ASSERT_FALSE(reader.Info().notes.empty());
  EXPECT_THAT(reader.Info().notes[0], HasSubstr("5"));
}

TEST(SevenScenesReader, ReadPoseMatrixReorthonormalises) {
  TempDir dir;
  // Rotation about z by 0.3 rad printed with 5 digits.
  WriteTextFile(dir / "p.txt", "0.95534 -0.29552 0 1\n0.29552 0.95534 0 2\n0 0 1 3\n0 0 0 1\n");
  const Pose T = ReadPoseMatrix4x4File(dir / "p.txt", 1e-3);
  EXPECT_TRUE(IsRotation(T.linear(), 1e-12));
  EXPECT_NEAR(RotationAngleRad(T), 0.3, 1e-4);
  EXPECT_EQ(T.translation(), Eigen::Vector3d(1, 2, 3));
}

// ---- bad input: one test per case ----

TEST(SevenScenesReaderErrors, MissingFolder) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir / "gone"), HasSubstr(dir / "gone"));
}

TEST(SevenScenesReaderErrors, NoDepthFiles) {
  TempDir dir;
  WriteTextFile(dir / "camera-intrinsics.txt", "30 0 16\n0 30 12\n0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr(dir.path()), HasSubstr("depth.png")));
}

TEST(SevenScenesReaderErrors, MissingIntrinsics) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  fs::remove(dir / "camera-intrinsics.txt");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("camera-intrinsics.txt"));
}

TEST(SevenScenesReaderErrors, GapInFrameNumbers) {
  TempDir dir;
  MakeSevenScenes(dir.path(), 4);
  fs::remove(dir / "frame-000002.depth.png");
  fs::remove(dir / "frame-000002.color.jpg");
  fs::remove(dir / "frame-000002.pose.txt");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000002.depth.png"), HasSubstr("consecutive")));
}

TEST(SevenScenesReaderErrors, MissingPoseFile) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  fs::remove(dir / "frame-000001.pose.txt");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("frame-000001.pose.txt"));
}

TEST(SevenScenesReaderErrors, MissingColourFile) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  fs::remove(dir / "frame-000002.color.jpg");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("frame-000002.color"));
}

TEST(SevenScenesReaderErrors, PoseLastRowWrong) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "frame-000001.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000001.pose.txt:4"), HasSubstr("0 0 0 1")));
}

TEST(SevenScenesReaderErrors, PoseNotOrthonormal) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "frame-000002.pose.txt", "1 0 0 0\n0 1.2 0 0\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000002.pose.txt:1"), HasSubstr("orthonormal")));
}

TEST(SevenScenesReaderErrors, PoseNaN) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "frame-000000.pose.txt", "1 0 0 0\n0 1 0 -nan\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("frame-000000.pose.txt:2"), HasSubstr("nan")));
}

TEST(SevenScenesReaderErrors, PoseRowTooShort) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "frame-000000.pose.txt", "1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000000.pose.txt:2"), HasSubstr("expected 4 fields")));
}

TEST(SevenScenesReaderErrors, PoseTooFewLines) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "frame-000000.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000000.pose.txt"), HasSubstr("found 3 lines")));
}

TEST(SevenScenesReaderErrors, IntrinsicsWithSkew) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "camera-intrinsics.txt", "30 0.5 16\n0 30 12\n0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("camera-intrinsics.txt:1"), HasSubstr("skew")));
}

TEST(SevenScenesReaderErrors, IntrinsicsMalformed) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteTextFile(dir / "camera-intrinsics.txt", "30 0 16\n0 thirty 12\n0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("camera-intrinsics.txt:2"), HasSubstr("thirty")));
}

TEST(SevenScenesReaderErrors, EightBitDepth) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteImage(dir / "frame-000000.depth.png", GrayPattern(32, 24, 0));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000000.depth.png"), HasSubstr("16-bit")));
}

TEST(SevenScenesReaderErrors, ColourSizeDiffersFromDepth) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteImage(dir / "frame-000000.color.jpg", ColorPattern(64, 48, 0));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("frame-000000.color.jpg"), HasSubstr("64x48")));
}

TEST(SevenScenesReaderErrors, LaterDepthSizeDiffersInRead) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  WriteImage(dir / "frame-000002.depth.png", Depth16(33, 24, 1000));
  const SevenScenesReader reader(dir.path());
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(2); }),
              AllOf(HasSubstr("frame-000002.depth.png"), HasSubstr("33x24")));
}

TEST(SevenScenesReaderErrors, TruncatedJpegInRead) {
  TempDir dir;
  MakeSevenScenes(dir.path());
  TruncateFile(dir / "frame-000001.color.jpg", 0.7);
  const SevenScenesReader reader(dir.path());
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(1); }),
              AllOf(HasSubstr("frame-000001.color.jpg"), HasSubstr("truncated")));
}

// ---- real data ----

TEST(SevenScenesReaderRealData, RedKitchen500) {
  DG_REQUIRE_DATA(scenes, "7scenes-redkitchen-500");
  const SevenScenesReader reader(scenes);
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.num_frames, 500u);
  EXPECT_EQ(info.camera, (Camera{585, 585, 320, 240, 640, 480}));
  EXPECT_TRUE(info.has_color);
  const auto poses = reader.Poses();
  ASSERT_TRUE(poses);
  ASSERT_EQ(poses->size(), 500u);
  for (const StampedPose& p : poses->poses()) {
    EXPECT_TRUE(IsRotation(p.T_w_c.linear(), 1e-9));  // re-orthonormalised on reading
  }
  // frame-000000.pose.txt, last column: -3.4045634e-01, 1.6469818e-02, 2.9656917e-01.
  EXPECT_NEAR((*poses)[0].T_w_c.translation().x(), -3.4045634e-01, 1e-9);
  EXPECT_NEAR((*poses)[0].T_w_c.translation().y(), 1.6469818e-02, 1e-9);
  EXPECT_NEAR((*poses)[0].T_w_c.translation().z(), 2.9656917e-01, 1e-9);
  EXPECT_EQ((*poses)[30].t_ns, kNsPerSecond);  // frame 30 at 1 s

  // Why DatasetOptions::rotation_tolerance defaults to 1e-3: at core's 1e-4 the very first file
  // (max |R^T R - I| = 1.1e-4) is rejected.
  DatasetOptions strict;
  strict.rotation_tolerance = kRotationTolerance;
  EXPECT_THAT(InputErrorMessage([&] { SevenScenesReader r(scenes, strict); }),
              AllOf(HasSubstr("frame-000000.pose.txt:1"), HasSubstr("orthonormal")));

  for (std::size_t index : {std::size_t{0}, std::size_t{250}}) {
    const Frame frame = reader.Read(index);
    ASSERT_EQ(frame.depth.type(), CV_32FC1);
    ASSERT_EQ(frame.depth.size(), cv::Size(640, 480));
    EXPECT_EQ(frame.color.size(), cv::Size(640, 480));
    std::vector<float> valid;
    int invalid = 0;
    for (int r = 0; r < frame.depth.rows; ++r) {
      for (int c = 0; c < frame.depth.cols; ++c) {
        const float z = frame.depth.at<float>(r, c);
        if (std::isnan(z)) {
          ++invalid;
        } else {
          valid.push_back(z);
        }
      }
    }
    EXPECT_GT(invalid, 0) << index;  // Kinect holes are NaN
    ASSERT_GT(valid.size(), 640u * 480u / 2) << index;
    const auto [lo, hi] = std::minmax_element(valid.begin(), valid.end());
    EXPECT_GE(*lo, 0.3f) << index;
    EXPECT_LE(*hi, 6.0f) << index;
    std::nth_element(valid.begin(), valid.begin() + static_cast<std::ptrdiff_t>(valid.size() / 2),
                     valid.end());
    const float median = valid[valid.size() / 2];
    EXPECT_GT(median, 1.0f) << index;
    EXPECT_LT(median, 3.0f) << index;
  }
}

}  // namespace
}  // namespace dg::test
