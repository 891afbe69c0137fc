#include "io/image_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace fs = std::filesystem;

namespace dg {

namespace {

std::vector<unsigned char> ReadFileBytes(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path, "image file is missing");
  if (!fs::is_regular_file(path, ec)) throw InputError(path, "not a regular file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open image file (unreadable)");
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path, "read error");
  return bytes;
}

// True when `pattern` occurs within the last `window` bytes of `bytes`.
bool TailContains(const std::vector<unsigned char>& bytes, const std::string& pattern,
                  std::size_t window) {
  const std::size_t start = bytes.size() > window ? bytes.size() - window : 0;
  const auto it = std::search(
      bytes.begin() + static_cast<std::ptrdiff_t>(start), bytes.end(), pattern.begin(),
      pattern.end(), [](unsigned char a, char b) { return a == static_cast<unsigned char>(b); });
  return it != bytes.end();
}

bool StartsWith(const std::vector<unsigned char>& bytes, const std::string& magic) {
  if (bytes.size() < magic.size()) return false;
  for (std::size_t i = 0; i < magic.size(); ++i) {
    if (bytes[i] != static_cast<unsigned char>(magic[i])) return false;
  }
  return true;
}

std::string FormatNumber(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%g", value);
  return buffer;
}

std::string LowerExtension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

bool AllDigits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

std::string StripLeadingZeros(const std::string& s) {
  const std::size_t first = s.find_first_not_of('0');
  return first == std::string::npos ? "0" : s.substr(first);
}

}  // namespace

cv::Mat ReadImageUnchanged(const std::string& path) {
  const std::vector<unsigned char> bytes = ReadFileBytes(path);
  if (bytes.empty()) throw InputError(path, "image file is empty");
  // libpng reports a cut file only on stderr and libjpeg silently pads it with grey: check the
  // end markers ourselves so that a truncated file is an error that names it.
  if (StartsWith(bytes, "\x89PNG")) {
    if (!TailContains(bytes, "IEND", 64)) {
      throw InputError(path, "truncated PNG (no IEND chunk at the end of the file)");
    }
  } else if (StartsWith(bytes, "\xFF\xD8")) {
    if (!TailContains(bytes, "\xFF\xD9", 64)) {
      throw InputError(path, "truncated JPEG (no end-of-image marker at the end of the file)");
    }
  }
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(path, std::string("cannot decode image: ") + e.what());
  }
  if (image.empty()) throw InputError(path, "cannot decode image (corrupt or unsupported format)");
  return image;
}

std::string DescribeMatType(int type) {
  std::string depth;
  switch (CV_MAT_DEPTH(type)) {
    case CV_8U:
      depth = "8-bit unsigned";
      break;
    case CV_8S:
      depth = "8-bit signed";
      break;
    case CV_16U:
      depth = "16-bit unsigned";
      break;
    case CV_16S:
      depth = "16-bit signed";
      break;
    case CV_32S:
      depth = "32-bit integer";
      break;
    case CV_32F:
      depth = "32-bit float";
      break;
    case CV_64F:
      depth = "64-bit float";
      break;
    default:
      depth = "unknown depth";
      break;
  }
  const int channels = CV_MAT_CN(type);
  return depth + ", " + std::to_string(channels) + (channels == 1 ? " channel" : " channels");
}

void ReadGrayAndColor(const std::string& path, cv::Mat* gray, cv::Mat* color) {
  const cv::Mat image = ReadImageUnchanged(path);
  if (image.depth() != CV_8U) {
    throw InputError(path, "expected an 8-bit image, got " + DescribeMatType(image.type()));
  }
  if (color) color->release();
  switch (image.channels()) {
    case 1:
      if (gray) *gray = image;
      break;
    case 3:
      if (gray) cv::cvtColor(image, *gray, cv::COLOR_BGR2GRAY);
      if (color) *color = image;
      break;
    case 4:
      if (gray) cv::cvtColor(image, *gray, cv::COLOR_BGRA2GRAY);
      if (color) cv::cvtColor(image, *color, cv::COLOR_BGRA2BGR);
      break;
    default:
      throw InputError(path,
                       "expected a grey or colour image, got " + DescribeMatType(image.type()));
  }
}

void RequireImageSize(const cv::Mat& image, int width, int height, const std::string& path,
                      const std::string& what, const std::string& expected_from) {
  if (image.cols != width || image.rows != height) {
    throw InputError(path, what + " is " + std::to_string(image.cols) + "x" +
                               std::to_string(image.rows) + ", expected " + std::to_string(width) +
                               "x" + std::to_string(height) + " (" + expected_from + ")");
  }
}

const char* DepthEncodingName(DepthEncoding encoding) {
  switch (encoding) {
    case DepthEncoding::kLinear:
      return "linear";
    case DepthEncoding::kInverse:
      return "inverse";
    case DepthEncoding::kDisparity:
      return "disparity";
    case DepthEncoding::kKinectRaw:
      return "kinect_raw";
    case DepthEncoding::kFloat32:
      return "float32";
  }
  return "?";
}

bool ParseDepthEncoding(const std::string& name, DepthEncoding* encoding) {
  for (DepthEncoding e :
       {DepthEncoding::kLinear, DepthEncoding::kInverse, DepthEncoding::kDisparity,
        DepthEncoding::kKinectRaw, DepthEncoding::kFloat32}) {
    if (name == DepthEncodingName(e)) {
      *encoding = e;
      return true;
    }
  }
  return false;
}

std::string DescribeDepthDecoding(const DepthDecoding& d) {
  const std::string s = FormatNumber(d.scale);
  std::string text;
  switch (d.encoding) {
    case DepthEncoding::kLinear:
      text = "linear, z = " + s + " * v m";
      break;
    case DepthEncoding::kInverse:
      text = "inverse, z = " + s + " / v m";
      break;
    case DepthEncoding::kDisparity:
      text = "disparity, z = fx * B / (" + s + " * v) m with fx " + FormatNumber(d.fx) + " px, B " +
             FormatNumber(d.baseline_m) + " m";
      break;
    case DepthEncoding::kKinectRaw:
      text = "kinect_raw, z = 1 / (v * -0.0030711016 + 3.3309495161) m, v < 2047";
      break;
    case DepthEncoding::kFloat32:
      text = d.scale == 1.0 ? "float32 metres" : "float32, z = " + s + " * v m";
      break;
  }
  text += "; invalid: 0";
  for (double v : d.invalid_values) text += ", " + FormatNumber(v);
  return text;
}

namespace {

// Kinect raw disparity to metres (OpenKinect; ALGORITHMS.md §1).
constexpr double kKinectA = -0.0030711016;
constexpr double kKinectB = 3.3309495161;
constexpr double kKinectMaxRaw = 2047.0;

template <typename T, typename Convert>
cv::Mat DecodeWith(const cv::Mat& raw, const std::vector<double>& invalid, Convert convert) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat depth(raw.rows, raw.cols, CV_32FC1);
  for (int r = 0; r < raw.rows; ++r) {
    const T* in = raw.ptr<T>(r);
    float* out = depth.ptr<float>(r);
    for (int c = 0; c < raw.cols; ++c) {
      const double v = static_cast<double>(in[c]);
      bool valid = std::isfinite(v) && v != 0.0;
      for (double bad : invalid) valid = valid && v != bad;
      const double z = valid ? convert(v) : 0.0;
      out[c] = valid && std::isfinite(z) && z > 0.0 ? static_cast<float>(z) : nan;
    }
  }
  return depth;
}

template <typename T>
cv::Mat DecodeTyped(const cv::Mat& raw, const DepthDecoding& d) {
  const double s = d.scale;
  switch (d.encoding) {
    case DepthEncoding::kLinear:
    case DepthEncoding::kFloat32:
      return DecodeWith<T>(raw, d.invalid_values, [s](double v) { return s * v; });
    case DepthEncoding::kInverse:
      return DecodeWith<T>(raw, d.invalid_values, [s](double v) { return s / v; });
    case DepthEncoding::kDisparity: {
      const double fb = d.fx * d.baseline_m;
      return DecodeWith<T>(raw, d.invalid_values, [s, fb](double v) { return fb / (s * v); });
    }
    case DepthEncoding::kKinectRaw:
      return DecodeWith<T>(raw, d.invalid_values, [](double v) {
        return v >= kKinectMaxRaw ? std::numeric_limits<double>::quiet_NaN()
                                  : 1.0 / (v * kKinectA + kKinectB);
      });
  }
  return {};
}

}  // namespace

cv::Mat DecodeDepth(const cv::Mat& raw, const DepthDecoding& d, const std::string& path) {
  const bool u16 = raw.type() == CV_16UC1;
  const bool f32 = raw.type() == CV_32FC1;
  bool accepted = false;
  std::string expected;
  switch (d.encoding) {
    case DepthEncoding::kLinear:
    case DepthEncoding::kInverse:
    case DepthEncoding::kDisparity:
      accepted = u16 || f32;
      expected = "a 16-bit single-channel image (PNG) or a 32-bit float one (TIFF/PFM)";
      break;
    case DepthEncoding::kKinectRaw:
      accepted = u16;
      expected = "a 16-bit single-channel image (PNG)";
      break;
    case DepthEncoding::kFloat32:
      accepted = f32;
      expected = "a 32-bit float single-channel image (TIFF or PFM)";
      break;
  }
  if (!accepted) {
    throw InputError(path, std::string("depth encoding '") + DepthEncodingName(d.encoding) +
                               "' expects " + expected + ", got " + DescribeMatType(raw.type()));
  }
  if (!(std::isfinite(d.scale) && d.scale > 0.0)) {
    throw InputError(ErrorContext{path, 0, "depth_scale"}, "must be finite and positive");
  }
  if (d.encoding == DepthEncoding::kDisparity &&
      !(std::isfinite(d.fx) && d.fx > 0.0 && std::isfinite(d.baseline_m) && d.baseline_m > 0.0)) {
    throw InputError(ErrorContext{path, 0, "baseline_m"},
                     "disparity decoding needs a positive focal length and baseline");
  }
  return u16 ? DecodeTyped<std::uint16_t>(raw, d) : DecodeTyped<float>(raw, d);
}

cv::Mat ReadDepthImage(const std::string& path, const DepthDecoding& decoding) {
  return DecodeDepth(ReadImageUnchanged(path), decoding, path);
}

std::vector<std::string> ListFiles(const std::string& dir,
                                   const std::vector<std::string>& extensions) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir, "folder is missing");
  std::vector<fs::path> files;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const std::string ext = LowerExtension(it->path());
    if (std::find(extensions.begin(), extensions.end(), ext) != extensions.end()) {
      files.push_back(it->path());
    }
  }
  if (ec) throw InputError(dir, "cannot list folder: " + ec.message());
  const bool numeric = std::all_of(files.begin(), files.end(),
                                   [](const fs::path& p) { return AllDigits(p.stem().string()); });
  std::sort(files.begin(), files.end(), [numeric](const fs::path& a, const fs::path& b) {
    if (numeric) {
      const std::string na = StripLeadingZeros(a.stem().string());
      const std::string nb = StripLeadingZeros(b.stem().string());
      if (na.size() != nb.size()) return na.size() < nb.size();
      if (na != nb) return na < nb;
    }
    return a.filename().string() < b.filename().string();
  });
  std::vector<std::string> paths;
  paths.reserve(files.size());
  for (const fs::path& p : files) paths.push_back(p.string());
  return paths;
}

void ReadColorOfDepthFrame(const std::string& color_path, const std::string& depth_path,
                           const Camera& camera, bool load_color, const std::string& what,
                           Frame* frame) {
  ReadGrayAndColor(color_path, &frame->gray, load_color ? &frame->color : nullptr);
  RequireImageSize(frame->gray, camera.width, camera.height, color_path, what,
                   "size of the depth image " + depth_path);
}

Frame CloneFrame(const Frame& frame) {
  Frame copy = frame;
  copy.gray = frame.gray.clone();
  copy.gray_right = frame.gray_right.clone();
  copy.color = frame.color.clone();
  copy.depth = frame.depth.clone();
  return copy;
}

}  // namespace dg
