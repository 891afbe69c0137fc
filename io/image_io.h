#pragma once
// Image loading, validation and depth decoding shared by the dataset readers (docs/datasets.md).
// Every function throws InputError naming the image file; nothing here prints.

#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/frame.h"

namespace dg {

/// Reads and decodes an image file as stored (bit depth and channels unchanged). Throws
/// InputError(path) when the file is missing or unreadable, truncated (a PNG without its IEND
/// chunk, a JPEG without its end-of-image marker), or cannot be decoded.
cv::Mat ReadImageUnchanged(const std::string& path);

/// An 8-bit image as grey (CV_8UC1) and, when the file has colour and `color` is non-null, as BGR
/// (CV_8UC3). Grey files leave `*color` empty. Throws InputError(path) for a 16-bit or float file.
void ReadGrayAndColor(const std::string& path, cv::Mat* gray, cv::Mat* color);

/// The colour image of an RGB-D frame: reads `color_path` into frame->gray (and frame->color when
/// `load_color`) and throws InputError(color_path) unless it has the camera's size, naming
/// `depth_path` as the image it must match. `what` names the image in the message ("rgb image").
void ReadColorOfDepthFrame(const std::string& color_path, const std::string& depth_path,
                           const Camera& camera, bool load_color, const std::string& what,
                           Frame* frame);

/// "8-bit unsigned, 1 channel" etc., for error messages.
std::string DescribeMatType(int type);

/// Throws InputError(path) "<what> is WxH, expected WxH (<expected_from>)" unless `image` has the
/// given size.
void RequireImageSize(const cv::Mat& image, int width, int height, const std::string& path,
                      const std::string& what, const std::string& expected_from);

/// Native depth encodings (ALGORITHMS.md §1).
enum class DepthEncoding {
  kLinear,     ///< z = s * v
  kInverse,    ///< z = s / v
  kDisparity,  ///< z = fx * B / (s * v)
  kKinectRaw,  ///< z = 1 / (v * -0.0030711016 + 3.3309495161), v < 2047 (OpenKinect)
  kFloat32,    ///< z = s * v with v a 32-bit float in metres (TIFF or PFM), s = 1 by default
};

/// "linear", "inverse", "disparity", "kinect_raw", "float32".
const char* DepthEncodingName(DepthEncoding encoding);
/// Inverse of DepthEncodingName; returns false for an unknown name.
bool ParseDepthEncoding(const std::string& name, DepthEncoding* encoding);

/// How to turn a raw depth image into metres.
struct DepthDecoding {
  DepthEncoding encoding = DepthEncoding::kLinear;
  double scale = 1.0;       ///< s of the formulas above (unitless factor)
  double fx = 0.0;          ///< focal length in pixels; kDisparity only
  double baseline_m = 0.0;  ///< stereo / projector baseline in metres; kDisparity only
  /// Raw values that mean "no measurement" besides 0 and non-finite ones (e.g. 65535 in 7-Scenes).
  std::vector<double> invalid_values;
};

/// One line for DatasetInfo::depth_encoding, e.g. "png16, z = v * 0.001 m; 0, 65535 invalid".
std::string DescribeDepthDecoding(const DepthDecoding& decoding);

/// Converts a raw depth image to CV_32FC1 metres, NaN = invalid (ALGORITHMS.md §1): raw 0, a listed
/// invalid value, a non-finite value, or a result that is not finite and positive. Accepted raw
/// types: CV_16UC1 or CV_32FC1 for linear / inverse / disparity, CV_16UC1 for kinect_raw, CV_32FC1
/// for float32. Anything else (8-bit, several channels) throws InputError(path).
cv::Mat DecodeDepth(const cv::Mat& raw, const DepthDecoding& decoding, const std::string& path);

/// ReadImageUnchanged + DecodeDepth.
cv::Mat ReadDepthImage(const std::string& path, const DepthDecoding& decoding);

/// Regular files in `dir` whose extension (lower-cased) is one of `extensions` (".png", ...),
/// as full paths sorted by name (numerically when every stem is a number, so "10.png" follows
/// "9.png"). Throws InputError(dir) when `dir` is not a readable folder.
std::vector<std::string> ListFiles(const std::string& dir,
                                   const std::vector<std::string>& extensions);

/// A frame whose images are deep copies (cv::Mat shares pixels otherwise); readers keep the first
/// frame they decode at open time and hand out copies, so nothing is decoded twice.
Frame CloneFrame(const Frame& frame);

}  // namespace dg
