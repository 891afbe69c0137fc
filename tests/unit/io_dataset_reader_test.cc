// The reader interface: type names, layout detection, OpenDataset, and the shared image helpers
// (file checks, truncation, depth decoding of ALGORITHMS.md §1, listing, frame copies).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "core/error.h"
#include "io/dataset_reader.h"
#include "io/image_io.h"
#include "tests/support/test_support.h"
#include "tests/unit/io_reader_test_util.h"

namespace dg::test {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

TEST(DatasetType, NamesRoundTrip) {
  for (DatasetType t : {DatasetType::kKitti, DatasetType::kTum, DatasetType::kSevenScenes,
                        DatasetType::kPosedDepth}) {
    EXPECT_EQ(ParseDatasetType(DatasetTypeName(t)), t);
  }
  EXPECT_STREQ(DatasetTypeName(DatasetType::kSevenScenes), "7scenes");
}

TEST(DatasetType, UnknownNameIsNamed) {
  EXPECT_THAT(InputErrorMessage([] { ParseDatasetType("euroc"); }),
              AllOf(HasSubstr("key 'format'"), HasSubstr("euroc")));
}

TEST(DetectDatasetType, EachLayout) {
  TempDir kitti, tum, scenes, posed;
  MakeKitti(kitti.path());
  MakeTum(tum.path(), 2);
  MakeSevenScenes(scenes.path(), 2);
  MakePosedDepth(posed.path(), 2);
  EXPECT_EQ(DetectDatasetType(kitti.path()), DatasetType::kKitti);
  EXPECT_EQ(DetectDatasetType(tum.path()), DatasetType::kTum);
  EXPECT_EQ(DetectDatasetType(scenes.path()), DatasetType::kSevenScenes);
  EXPECT_EQ(DetectDatasetType(posed.path()), DatasetType::kPosedDepth);
  EXPECT_EQ(DetectDatasetType(posed / "posed_depth.yaml"), DatasetType::kPosedDepth);
}

TEST(DetectDatasetType, SevenScenesStartingLaterWithoutIntrinsicsStillDetected) {
  TempDir dir;
  WriteTextFile(dir / "frame-000120.pose.txt", SevenScenesPose(0));
  EXPECT_EQ(DetectDatasetType(dir.path()), DatasetType::kSevenScenes);
}

TEST(DetectDatasetType, TumWithOnlyAssociations) {
  TempDir dir;
  WriteTextFile(dir / "associations.txt", "1 rgb/1.png 1 depth/1.png\n");
  EXPECT_EQ(DetectDatasetType(dir.path()), DatasetType::kTum);
}

TEST(DetectDatasetType, KittiWithMissingRightFolderIsDetectedAndReaderNamesIt) {
  TempDir dir;
  MakeKitti(dir.path());
  fs::remove_all(dir / "image_1");
  EXPECT_EQ(DetectDatasetType(dir.path()), DatasetType::kKitti);
  EXPECT_THAT(InputErrorMessage([&] { OpenDataset(dir.path()); }), HasSubstr("image_1"));
}

TEST(DetectDatasetType, MissingPath) {
  TempDir dir;
  EXPECT_THAT(InputErrorMessage([&] { DetectDatasetType(dir / "nope"); }), HasSubstr(dir / "nope"));
}

TEST(DetectDatasetType, UnknownFolderListsWhatWasLookedFor) {
  TempDir dir;
  WriteTextFile(dir / "readme.txt", "nothing\n");
  EXPECT_THAT(InputErrorMessage([&] { DetectDatasetType(dir.path()); }),
              AllOf(HasSubstr(dir.path()), HasSubstr("calib.txt"), HasSubstr("rgb.txt"),
                    HasSubstr("pose.txt"), HasSubstr("posed_depth.yaml")));
}

TEST(DetectDatasetType, PlainFileIsNotADataset) {
  TempDir dir;
  WriteTextFile(dir / "x.txt", "1\n");
  EXPECT_THAT(InputErrorMessage([&] { DetectDatasetType(dir / "x.txt"); }), HasSubstr("x.txt"));
}

TEST(OpenDataset, DetectsOrObeysTheType) {
  TempDir kitti, scenes;
  MakeKitti(kitti.path());
  MakeSevenScenes(scenes.path(), 2);
  EXPECT_EQ(OpenDataset(kitti.path())->Info().type, DatasetType::kKitti);
  const auto reader = OpenDataset(scenes.path(), {}, DatasetType::kSevenScenes);
  EXPECT_EQ(reader->Size(), 2u);
  EXPECT_TRUE(reader->Read(1).HasDepth());
  // Forcing the wrong type gives that reader's error, naming what it missed.
  EXPECT_THAT(InputErrorMessage([&] { OpenDataset(scenes.path(), {}, DatasetType::kTum); }),
              HasSubstr("rgb.txt"));
}

TEST(OpenDataset, ReadPastTheEndIsOutOfRange) {
  TempDir dir;
  MakeKitti(dir.path());
  const auto reader = OpenDataset(dir.path());
  EXPECT_THROW(reader->Read(3), std::out_of_range);
}

// ---- image helpers ----

TEST(ImageIo, MissingFile) {
  TempDir dir;
  EXPECT_THAT(InputErrorMessage([&] { ReadImageUnchanged(dir / "a.png"); }),
              AllOf(HasSubstr("a.png"), HasSubstr("missing")));
}

TEST(ImageIo, EmptyFile) {
  TempDir dir;
  WriteTextFile(dir / "a.png", "");
  EXPECT_THAT(InputErrorMessage([&] { ReadImageUnchanged(dir / "a.png"); }),
              AllOf(HasSubstr("a.png"), HasSubstr("empty")));
}

TEST(ImageIo, TruncatedPng) {
  TempDir dir;
  WriteImage(dir / "a.png", GrayPattern(64, 48, 1));
  TruncateFile(dir / "a.png");
  EXPECT_THAT(InputErrorMessage([&] { ReadImageUnchanged(dir / "a.png"); }),
              AllOf(HasSubstr("a.png"), HasSubstr("truncated PNG")));
}

TEST(ImageIo, TruncatedJpeg) {
  TempDir dir;
  WriteImage(dir / "a.jpg", ColorPattern(64, 48, 1));
  TruncateFile(dir / "a.jpg", 0.8);
  EXPECT_THAT(InputErrorMessage([&] { ReadImageUnchanged(dir / "a.jpg"); }),
              AllOf(HasSubstr("a.jpg"), HasSubstr("truncated JPEG")));
}

TEST(ImageIo, CorruptPngBody) {
  TempDir dir;
  WriteImage(dir / "a.png", GrayPattern(64, 48, 1));
  std::string bytes = ReadAll(dir / "a.png");
  for (std::size_t i = 40; i < bytes.size() - 20; ++i) bytes[i] = static_cast<char>(0x5a);
  WriteTextFile(dir / "a.png", bytes);  // IEND intact, data garbage
  EXPECT_THAT(InputErrorMessage([&] { ReadImageUnchanged(dir / "a.png"); }),
              AllOf(HasSubstr("a.png"), HasSubstr("decode")));
}

TEST(ImageIo, GreyAndColour) {
  TempDir dir;
  WriteImage(dir / "c.png", ColorPattern(8, 6, 2));
  cv::Mat gray, color;
  ReadGrayAndColor(dir / "c.png", &gray, &color);
  EXPECT_EQ(gray.type(), CV_8UC1);
  EXPECT_EQ(color.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(color, ColorPattern(8, 6, 2), cv::NORM_INF), 0.0);
  WriteImage(dir / "g.png", GrayPattern(8, 6, 2));
  ReadGrayAndColor(dir / "g.png", &gray, &color);
  EXPECT_TRUE(color.empty());
  WriteImage(dir / "d.png", Depth16(8, 6, 1));
  EXPECT_THAT(InputErrorMessage([&] { ReadGrayAndColor(dir / "d.png", &gray, &color); }),
              AllOf(HasSubstr("d.png"), HasSubstr("16-bit unsigned")));
}

TEST(ImageIo, DescribeMatType) {
  EXPECT_EQ(DescribeMatType(CV_8UC1), "8-bit unsigned, 1 channel");
  EXPECT_EQ(DescribeMatType(CV_16UC3), "16-bit unsigned, 3 channels");
  EXPECT_EQ(DescribeMatType(CV_32FC1), "32-bit float, 1 channel");
}

// ALGORITHMS.md §1 on a 1x5 row: 0 (invalid), 1000, 2000, 65535, 4000.
cv::Mat RawRow() {
  cv::Mat raw(1, 5, CV_16UC1);
  const std::uint16_t v[5] = {0, 1000, 2000, 65535, 4000};
  for (int i = 0; i < 5; ++i) raw.at<std::uint16_t>(0, i) = v[i];
  return raw;
}

TEST(DepthDecoding, Linear) {
  DepthDecoding d;
  d.scale = 0.001;
  d.invalid_values = {65535};
  const cv::Mat z = DecodeDepth(RawRow(), d, "x.png");
  ASSERT_EQ(z.type(), CV_32FC1);
  EXPECT_TRUE(std::isnan(z.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(z.at<float>(0, 1), 1.0f);
  EXPECT_FLOAT_EQ(z.at<float>(0, 2), 2.0f);
  EXPECT_TRUE(std::isnan(z.at<float>(0, 3)));
  EXPECT_FLOAT_EQ(z.at<float>(0, 4), 4.0f);
}

TEST(DepthDecoding, Inverse) {
  DepthDecoding d;
  d.encoding = DepthEncoding::kInverse;
  d.scale = 2000.0;
  const cv::Mat z = DecodeDepth(RawRow(), d, "x.png");
  EXPECT_TRUE(std::isnan(z.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(z.at<float>(0, 1), 2.0f);
  EXPECT_FLOAT_EQ(z.at<float>(0, 4), 0.5f);
}

TEST(DepthDecoding, Disparity) {
  DepthDecoding d;
  d.encoding = DepthEncoding::kDisparity;
  d.scale = 1.0 / 16.0;  // 1/16 px units, as OpenCV's StereoSGBM output
  d.fx = 500.0;
  d.baseline_m = 0.1;
  const cv::Mat z = DecodeDepth(RawRow(), d, "x.png");
  EXPECT_TRUE(std::isnan(z.at<float>(0, 0)));
  EXPECT_FLOAT_EQ(z.at<float>(0, 1), static_cast<float>(500.0 * 0.1 / (1000.0 / 16.0)));
  // Float disparities (e.g. a Middlebury TIFF) are accepted too.
  cv::Mat f(1, 2, CV_32FC1);
  f.at<float>(0, 0) = 25.0f;
  f.at<float>(0, 1) = -3.0f;
  d.scale = 1.0;
  const cv::Mat zf = DecodeDepth(f, d, "x.tif");
  EXPECT_FLOAT_EQ(zf.at<float>(0, 0), 2.0f);
  EXPECT_TRUE(std::isnan(zf.at<float>(0, 1)));
}

TEST(DepthDecoding, KinectRaw) {
  DepthDecoding d;
  d.encoding = DepthEncoding::kKinectRaw;
  cv::Mat raw(1, 4, CV_16UC1);
  raw.at<std::uint16_t>(0, 0) = 600;
  raw.at<std::uint16_t>(0, 1) = 1000;
  raw.at<std::uint16_t>(0, 2) = 2047;
  raw.at<std::uint16_t>(0, 3) = 1085;  // just past the pole: 1 / (negative)
  const cv::Mat z = DecodeDepth(raw, d, "x.png");
  EXPECT_NEAR(z.at<float>(0, 0), 1.0 / (600 * -0.0030711016 + 3.3309495161), 1e-6);
  EXPECT_NEAR(z.at<float>(0, 1), 1.0 / (1000 * -0.0030711016 + 3.3309495161), 1e-5);
  EXPECT_TRUE(std::isnan(z.at<float>(0, 2)));
  EXPECT_TRUE(std::isnan(z.at<float>(0, 3)));
}

TEST(DepthDecoding, Float32TiffAndPfmFiles) {
  TempDir dir;
  cv::Mat f(2, 3, CV_32FC1, cv::Scalar(1.25f));
  f.at<float>(0, 0) = std::numeric_limits<float>::infinity();
  f.at<float>(1, 2) = 0.0f;
  WriteImage(dir / "z.tiff", f);
  WriteImage(dir / "z.pfm", f);
  DepthDecoding d;
  d.encoding = DepthEncoding::kFloat32;
  for (const char* name : {"z.tiff", "z.pfm"}) {
    const cv::Mat z = ReadDepthImage(dir / name, d);
    EXPECT_FLOAT_EQ(z.at<float>(0, 1), 1.25f) << name;
    EXPECT_TRUE(std::isnan(z.at<float>(0, 0))) << name;
    EXPECT_TRUE(std::isnan(z.at<float>(1, 2))) << name;
  }
}

TEST(DepthDecoding, WrongTypeNamesFile) {
  DepthDecoding d;
  EXPECT_THAT(
      InputErrorMessage([] { DecodeDepth(cv::Mat(2, 2, CV_8UC1, cv::Scalar(3)), {}, "d.png"); }),
      AllOf(HasSubstr("d.png"), HasSubstr("8-bit unsigned")));
  d.encoding = DepthEncoding::kKinectRaw;
  EXPECT_THAT(InputErrorMessage([&] { DecodeDepth(cv::Mat(2, 2, CV_32FC1), d, "k.tif"); }),
              AllOf(HasSubstr("k.tif"), HasSubstr("kinect_raw")));
  d.encoding = DepthEncoding::kDisparity;  // no baseline
  EXPECT_THAT(InputErrorMessage([&] { DecodeDepth(RawRow(), d, "p.png"); }), HasSubstr("baseline"));
}

TEST(DepthDecoding, EncodingNames) {
  for (DepthEncoding e :
       {DepthEncoding::kLinear, DepthEncoding::kInverse, DepthEncoding::kDisparity,
        DepthEncoding::kKinectRaw, DepthEncoding::kFloat32}) {
    DepthEncoding parsed = DepthEncoding::kLinear;
    ASSERT_TRUE(ParseDepthEncoding(DepthEncodingName(e), &parsed));
    EXPECT_EQ(parsed, e);
  }
  DepthEncoding unused;
  EXPECT_FALSE(ParseDepthEncoding("exr", &unused));
}

TEST(ListFiles, SortsNumericallyAndFiltersExtensions) {
  TempDir dir;
  for (const char* name : {"10.png", "9.png", "100.PNG", "notes.txt"})
    WriteTextFile(dir / name, "x");
  const auto files = ListFiles(dir.path(), {".png"});
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(fs::path(files[0]).filename(), "9.png");
  EXPECT_EQ(fs::path(files[1]).filename(), "10.png");
  EXPECT_EQ(fs::path(files[2]).filename(), "100.PNG");
  EXPECT_THAT(InputErrorMessage([&] { ListFiles(dir / "none", {".png"}); }),
              HasSubstr(dir / "none"));
}

TEST(CloneFrame, CopiesPixels) {
  Frame frame;
  frame.gray = GrayPattern(4, 3, 0);
  frame.depth = cv::Mat(3, 4, CV_32FC1, cv::Scalar(1.0f));
  frame.t_ns = 42;
  Frame copy = CloneFrame(frame);
  copy.gray.setTo(0);
  copy.depth.setTo(2.0f);
  EXPECT_EQ(cv::norm(frame.gray, GrayPattern(4, 3, 0), cv::NORM_INF), 0.0);
  EXPECT_FLOAT_EQ(frame.depth.at<float>(0, 0), 1.0f);
  EXPECT_EQ(copy.t_ns, 42);
}

}  // namespace
}  // namespace dg::test
