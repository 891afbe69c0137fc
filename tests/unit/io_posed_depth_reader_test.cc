// PosedDepthReader: the YAML manifest (keys, required keys, types, encodings), pose formats and
// conventions, timestamps, each depth encoding end to end, one test per kind of bad input.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/posed_depth_reader.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::string OpenError(const std::string& path) {
  return InputErrorMessage([&] { PosedDepthReader reader(path); });
}

// kPosedManifest with `line` (a whole "key: value" line) replaced or appended.
std::string ManifestWith(const std::string& key, const std::string& line) {
  std::string m = kPosedManifest;
  const std::size_t at = m.find("\n" + key + ":");
  if (at == std::string::npos) return m + line + "\n";
  const std::size_t end = m.find('\n', at + 1);
  return m.substr(0, at + 1) + line + m.substr(end);
}

std::string ManifestWithout(const std::string& key) {
  std::string m = kPosedManifest;
  const std::size_t at = m.find("\n" + key + ":");
  const std::size_t end = m.find('\n', at + 1);
  return m.substr(0, at) + m.substr(end);
}

TEST(PosedDepthReader, ReadsTheSyntheticDataset) {
  TempDir dir;
  MakePosedDepth(dir.path());
  const PosedDepthReader reader(dir.path());  // the folder: finds posed_depth.yaml
  const DatasetInfo& info = reader.Info();
  EXPECT_EQ(info.type, DatasetType::kPosedDepth);
  EXPECT_EQ(info.path, dir / "posed_depth.yaml");
  EXPECT_EQ(info.num_frames, 3u);
  EXPECT_EQ(info.camera, (Camera{30, 30, 15.5, 11.5, 32, 24}));
  EXPECT_EQ(info.intrinsics_source, "manifest");
  EXPECT_TRUE(info.has_depth);
  EXPECT_TRUE(info.has_color);
  EXPECT_TRUE(info.has_poses);
  EXPECT_THAT(info.depth_encoding, HasSubstr("linear, z = 0.001 * v"));
  EXPECT_EQ(info.timestamps_source, "poses.txt");
  for (int i = 0; i < 3; ++i) {
    const Frame frame = reader.Read(static_cast<std::size_t>(i));
    EXPECT_EQ(frame.t_ns, SecondsToNs(10.5 + i));
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 0)));
    EXPECT_FLOAT_EQ(frame.depth.at<float>(4, 4), static_cast<float>((1500 + i) * 0.001));
    EXPECT_EQ(frame.color.type(), CV_8UC3);
    EXPECT_DOUBLE_EQ(frame.T_w_c->translation().x(), i);
  }
}

TEST(PosedDepthReader, ManifestFileDirectlyAndManifestYamlName) {
  TempDir dir;
  MakePosedDepth(dir.path());
  fs::rename(dir / "posed_depth.yaml", dir / "sensor.yml");
  EXPECT_EQ(PosedDepthReader(dir / "sensor.yml").Size(), 3u);
  fs::rename(dir / "sensor.yml", dir / "manifest.yaml");
  EXPECT_EQ(PosedDepthReader(dir.path()).Info().path, dir / "manifest.yaml");
}

TEST(PosedDepthReader, InverseEncodingWithKittiPosesAndTimesFile) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      "depth_dir: depth\nintrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}\n"
      "poses: poses_kitti.txt\npose_format: kitti\ntimestamps: times.txt\n"
      "depth_encoding: inverse\ndepth_scale: 3000\ninvalid_values: [1501]\n");
  WriteTextFile(dir / "poses_kitti.txt", KittiPoseLine(1) + "\n" + KittiPoseLine(2) + "\n");
  WriteTextFile(dir / "times.txt", "5.0\n5.25\n");
  const PosedDepthReader reader(dir.path());
  EXPECT_FALSE(reader.Info().has_color);
  EXPECT_EQ(reader.Info().timestamps_source, "times.txt");
  const Frame f0 = reader.Read(0);
  EXPECT_FLOAT_EQ(f0.depth.at<float>(4, 4), 2.0f);  // 3000 / 1500
  EXPECT_EQ(f0.t_ns, 5'000'000'000);
  const Frame f1 = reader.Read(1);
  EXPECT_TRUE(std::isnan(f1.depth.at<float>(4, 4)));  // raw 1501 listed as invalid
  EXPECT_EQ(f1.t_ns, 5'250'000'000);
  EXPECT_DOUBLE_EQ(f1.T_w_c->translation().z(), 2.0);
}

TEST(PosedDepthReader, DisparityEncoding) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      ManifestWith("depth_encoding", "depth_encoding: disparity") + "baseline_m: 0.075\n");
  // depth_scale 0.001 stays: z = fx * B / (s * v) = 30 * 0.075 / (0.001 * 1500) = 1.5 m.
  const PosedDepthReader reader(dir.path());
  EXPECT_THAT(reader.Info().depth_encoding, HasSubstr("disparity"));
  EXPECT_FLOAT_EQ(reader.Read(0).depth.at<float>(4, 4), 1.5f);
}

TEST(PosedDepthReader, KinectRawEncoding) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      "depth_dir: depth\nintrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}\n"
      "poses: poses.txt\npose_format: tum\ndepth_encoding: kinect_raw\n");
  cv::Mat raw(24, 32, CV_16UC1, cv::Scalar(800));
  raw.at<std::uint16_t>(0, 1) = 2047;  // "no reading"
  raw.at<std::uint16_t>(0, 2) = 1100;  // 1 / (1100 * a + b) < 0: invalid
  WriteImage(dir / "depth/0000.png", raw);
  const PosedDepthReader reader(dir.path());
  const Frame frame = reader.Read(0);
  // ALGORITHMS.md §1: z = 1 / (v * -0.0030711016 + 3.3309495161).
  EXPECT_FLOAT_EQ(frame.depth.at<float>(5, 5),
                  static_cast<float>(1.0 / (800 * -0.0030711016 + 3.3309495161)));
  EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 1)));
  EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 2)));
}

TEST(PosedDepthReader, Float32TiffAndPfmWithPosesPerFileWorldToCamera) {
  TempDir dir;
  WriteTextFile(
      dir / "m.yaml",
      "depth_dir: d\nintrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}\n"
      "poses: p\npose_format: matrix4x4_per_file\npose_convention: world_to_camera\n"
      "depth_encoding: float32\nframe_period_s: 0.05\n");
  cv::Mat z(24, 32, CV_32FC1, cv::Scalar(2.25f));
  z.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  z.at<float>(0, 1) = -1.0f;
  WriteImage(dir / "d/000.tiff", z);
  WriteImage(dir / "d/001.pfm", z);
  WriteTextFile(dir / "p/000.txt", "1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  WriteTextFile(dir / "p/001.txt", "1 0 0 0\n0 1 0 2\n0 0 1 0\n0 0 0 1\n");
  const PosedDepthReader reader(dir / "m.yaml");
  EXPECT_EQ(reader.Size(), 2u);
  EXPECT_THAT(reader.Info().timestamps_source, HasSubstr("0.05"));
  for (std::size_t i = 0; i < 2; ++i) {
    const Frame frame = reader.Read(i);
    EXPECT_FLOAT_EQ(frame.depth.at<float>(3, 3), 2.25f) << i;
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 0))) << i;
    EXPECT_TRUE(std::isnan(frame.depth.at<float>(0, 1))) << i;  // negative: invalid
    EXPECT_EQ(frame.t_ns, static_cast<TimeNs>(i) * 50'000'000);
  }
  // world_to_camera files are inverted: T_c_w translates by +1 in x, so T_w_c by -1.
  EXPECT_DOUBLE_EQ(reader.Read(0).T_w_c->translation().x(), -1.0);
  EXPECT_DOUBLE_EQ(reader.Read(1).T_w_c->translation().y(), -2.0);
}

TEST(PosedDepthReader, ManifestParsesEveryKey) {
  TempDir dir;
  WriteTextFile(
      dir / "m.yaml",
      "depth_dir: /abs/depth\ncolor_dir: rgb\n"
      "intrinsics:\n  fx: 525\n  fy: 526\n  cx: 319.5\n  cy: 239.5\n  width: 640\n  height: 480\n"
      "poses: traj.csv\npose_format: euroc\npose_convention: camera_to_world\n"
      "depth_encoding: disparity\ndepth_scale: 0.125\nbaseline_m: 0.075\n"
      "invalid_values: 65535\ntimestamps: t.txt\nframe_period_s: 0.1\n");
  const PosedDepthManifest m = ReadPosedDepthManifest(dir / "m.yaml");
  EXPECT_EQ(m.depth_dir, "/abs/depth");
  EXPECT_EQ(m.color_dir, dir / "rgb");
  EXPECT_EQ(m.camera, (Camera{525, 526, 319.5, 239.5, 640, 480}));
  EXPECT_EQ(m.poses_path, dir / "traj.csv");
  EXPECT_EQ(m.pose_format, "euroc");
  EXPECT_FALSE(m.poses_are_world_to_camera);
  EXPECT_EQ(m.depth.encoding, DepthEncoding::kDisparity);
  EXPECT_DOUBLE_EQ(m.depth.scale, 0.125);
  EXPECT_DOUBLE_EQ(m.depth.baseline_m, 0.075);
  EXPECT_DOUBLE_EQ(m.depth.fx, 525.0);
  EXPECT_EQ(m.depth.invalid_values, std::vector<double>{65535});
  EXPECT_EQ(m.timestamps_path, dir / "t.txt");
  EXPECT_DOUBLE_EQ(m.frame_period_s, 0.1);
}

// ---- bad input: one test per case ----

TEST(PosedDepthReaderErrors, MissingPath) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir / "nothing.yaml"), HasSubstr(dir / "nothing.yaml"));
}

TEST(PosedDepthReaderErrors, FolderWithoutManifest) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr(dir.path()), HasSubstr("manifest")));
}

TEST(PosedDepthReaderErrors, UnknownKeyIsNamedWithLine) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, std::string(kPosedManifest) + "depth_scael: 0.001\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml:9"), HasSubstr("key 'depth_scael'"),
                    HasSubstr("unknown key")));
}

TEST(PosedDepthReaderErrors, UnknownIntrinsicsKey) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      ManifestWith(
          "intrinsics",
          "intrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24, k1: 0.1}"));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml:4"), HasSubstr("intrinsics.k1")));
}

TEST(PosedDepthReaderErrors, DuplicateKey) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, std::string(kPosedManifest) + "depth_dir: other\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml:9"), HasSubstr("duplicate")));
}

TEST(PosedDepthReaderErrors, MissingRequiredKey) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWithout("poses"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml"), HasSubstr("key 'poses'"),
                                           HasSubstr("required")));
}

TEST(PosedDepthReaderErrors, MissingIntrinsicsField) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      ManifestWith("intrinsics", "intrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32}"));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml"), HasSubstr("intrinsics.height")));
}

TEST(PosedDepthReaderErrors, YamlSyntaxError) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, "depth_dir: depth\nintrinsics: {fx: 30, fy: [30\nposes: p.txt\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml:"), HasSubstr("YAML")));
}

TEST(PosedDepthReaderErrors, NumberExpected) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("depth_scale", "depth_scale: one"));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml:8"), HasSubstr("depth_scale"), HasSubstr("'one'")));
}

TEST(PosedDepthReaderErrors, NegativeFocalLength) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      ManifestWith("intrinsics",
                   "intrinsics: {fx: -30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}"));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("posed_depth.yaml:4"), HasSubstr("intrinsics.fx")));
}

TEST(PosedDepthReaderErrors, UnknownDepthEncoding) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("depth_encoding", "depth_encoding: log"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml:7"),
                                           HasSubstr("depth_encoding"), HasSubstr("'log'")));
}

TEST(PosedDepthReaderErrors, UnknownPoseFormat) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("pose_format", "pose_format: vicon"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml:6"), HasSubstr("vicon")));
}

TEST(PosedDepthReaderErrors, ScaleMissingForLinear) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWithout("depth_scale"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml"), HasSubstr("depth_scale"),
                                           HasSubstr("required")));
}

TEST(PosedDepthReaderErrors, BaselineMissingForDisparity) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("depth_encoding", "depth_encoding: disparity"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml"), HasSubstr("baseline_m")));
}

TEST(PosedDepthReaderErrors, BaselineGivenForLinear) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, std::string(kPosedManifest) + "baseline_m: 0.1\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("posed_depth.yaml:9"), HasSubstr("baseline_m"),
                                           HasSubstr("disparity")));
}

TEST(PosedDepthReaderErrors, MissingDepthFolder) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("depth_dir", "depth_dir: depth_maps"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("depth_maps"), HasSubstr("depth_dir")));
}

TEST(PosedDepthReaderErrors, MissingPoseFile) {
  TempDir dir;
  MakePosedDepth(dir.path());
  fs::remove(dir / "poses.txt");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("poses.txt"));
}

TEST(PosedDepthReaderErrors, PoseCountDiffers) {
  TempDir dir;
  MakePosedDepth(dir.path());
  WriteTextFile(dir / "poses.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n");
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("poses.txt"), HasSubstr("2 poses"), HasSubstr("3 depth images")));
}

TEST(PosedDepthReaderErrors, ColourCountDiffers) {
  TempDir dir;
  MakePosedDepth(dir.path());
  fs::remove(dir / "color/0002.jpg");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("color"), HasSubstr("2 colour images")));
}

TEST(PosedDepthReaderErrors, TimestampsCountDiffers) {
  TempDir dir;
  MakePosedDepth(dir.path(), 3, std::string(kPosedManifest) + "timestamps: times.txt\n");
  WriteTextFile(dir / "times.txt", "1\n2\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("times.txt"), HasSubstr("2 times")));
}

TEST(PosedDepthReaderErrors, EightBitDepth) {
  TempDir dir;
  MakePosedDepth(dir.path());
  WriteImage(dir / "depth/0000.png", GrayPattern(32, 24, 0));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("depth/0000.png"), HasSubstr("8-bit unsigned")));
}

TEST(PosedDepthReaderErrors, Float32ExpectedButSixteenBit) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("depth_encoding", "depth_encoding: float32"));
  EXPECT_THAT(OpenError(dir.path()),
              AllOf(HasSubstr("depth/0000.png"), HasSubstr("float32"), HasSubstr("16-bit")));
}

TEST(PosedDepthReaderErrors, DepthSizeDiffersFromIntrinsics) {
  TempDir dir;
  MakePosedDepth(
      dir.path(), 2,
      ManifestWith("intrinsics",
                   "intrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 64, height: 24}"));
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("depth/0000.png"), HasSubstr("64x24"),
                                           HasSubstr("posed_depth.yaml")));
}

TEST(PosedDepthReaderErrors, ColourSizeDiffersFromDepthInRead) {
  TempDir dir;
  MakePosedDepth(dir.path());
  WriteImage(dir / "color/0002.jpg", ColorPattern(16, 12, 0));
  const PosedDepthReader reader(dir.path());
  EXPECT_THAT(InputErrorMessage([&] { reader.Read(2); }),
              AllOf(HasSubstr("color/0002.jpg"), HasSubstr("16x12")));
}

TEST(PosedDepthReaderErrors, PoseFileRotationNotOrthonormal) {
  TempDir dir;
  MakePosedDepth(dir.path(), 2, ManifestWith("pose_format", "pose_format: kitti"));
  WriteTextFile(dir / "poses.txt", KittiPoseLine(0) + "\n1 0 0 0 0 1 0 0 0 0.5 1 0\n");
  EXPECT_THAT(OpenError(dir.path()), AllOf(HasSubstr("poses.txt:2"), HasSubstr("orthonormal")));
}

}  // namespace
}  // namespace dg::test
