#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/error.h"
#include "io/ply.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

namespace fs = std::filesystem;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Little (or big) endian binary body builder for hand-made files.
class Bytes {
 public:
  explicit Bytes(bool big_endian = false) : big_endian_(big_endian) {}
  template <typename T>
  Bytes& Put(T value) {
    char b[sizeof(T)];
    std::memcpy(b, &value, sizeof(T));
    if (big_endian_) std::reverse(b, b + sizeof(T));
    data_.append(b, sizeof(T));
    return *this;
  }
  const std::string& str() const { return data_; }

 private:
  bool big_endian_;
  std::string data_;
};

// A mesh whose values exercise float round trips: negative zero, tiny, huge and non-decimal.
Mesh TestMesh() {
  Mesh m;
  m.vertices = {{0.0f, 0.0f, 0.0f},
                {1.0f, -0.0f, 0.1f},
                {-1e-30f, 3.4e38f, 1.0f / 3.0f},
                {123456.789f, -7.25f, std::numeric_limits<float>::denorm_min()},
                {0.5f, 0.5f, 2.0f}};
  m.colors = {{0, 0, 0}, {255, 128, 1}, {10, 20, 30}, {254, 255, 253}, {7, 8, 9}};
  m.normals = {{0.0f, 0.0f, 1.0f},
               {0.6f, 0.8f, 0.0f},
               {-1.0f, 0.0f, 0.0f},
               {0.57735026f, 0.57735026f, -0.57735026f},
               {0.0f, -1.0f, 0.0f}};
  m.faces = {{0, 1, 2}, {2, 3, 4}, {4, 0, 1}};
  return m;
}

// The bits of a float: equal bits keep -0.0f apart from 0.0f.
std::uint32_t Bits(float f) {
  std::uint32_t b = 0;
  std::memcpy(&b, &f, sizeof(b));
  return b;
}

void ExpectBitwiseEqual(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const char* what,
                        std::size_t i) {
  for (int k = 0; k < 3; ++k)
    EXPECT_EQ(Bits(a[k]), Bits(b[k])) << what << " " << i << "[" << k << "]";
}

void ExpectMeshesEqual(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  ASSERT_EQ(a.colors.size(), b.colors.size());
  ASSERT_EQ(a.normals.size(), b.normals.size());
  ASSERT_EQ(a.faces.size(), b.faces.size());
  for (std::size_t i = 0; i < a.vertices.size(); ++i) {
    ExpectBitwiseEqual(a.vertices[i], b.vertices[i], "vertex", i);
  }
  for (std::size_t i = 0; i < a.colors.size(); ++i) EXPECT_EQ(a.colors[i], b.colors[i]) << i;
  for (std::size_t i = 0; i < a.normals.size(); ++i) {
    ExpectBitwiseEqual(a.normals[i], b.normals[i], "normal", i);
  }
  for (std::size_t i = 0; i < a.faces.size(); ++i) EXPECT_EQ(a.faces[i], b.faces[i]) << i;
}

// Record sizes of the binary layout: xyz + rgb + normal, and uchar count + 3 int indices.
constexpr std::size_t kVertexBytes = 12 + 3 + 12;
constexpr std::size_t kFaceBytes = 1 + 12;

const char kBinaryHeader[] =
    "ply\n"
    "format binary_little_endian 1.0\n"
    "comment written by dualgrid\n"
    "element vertex 5\n"
    "property float x\n"
    "property float y\n"
    "property float z\n"
    "property uchar red\n"
    "property uchar green\n"
    "property uchar blue\n"
    "property float nx\n"
    "property float ny\n"
    "property float nz\n"
    "element face 3\n"
    "property list uchar int vertex_indices\n"
    "end_header\n";

TEST(PlyTest, BinaryRoundTripIsExact) {
  test::TempDir dir;
  const std::string path = dir / "mesh.ply";
  const Mesh mesh = TestMesh();
  WritePly(path, mesh);  // binary is the default
  const std::string bytes = ReadAll(path);
  const std::string header = kBinaryHeader;
  ASSERT_EQ(bytes.substr(0, header.size()), header);
  EXPECT_EQ(bytes.size(), header.size() + 5 * kVertexBytes + 3 * kFaceBytes);
  // The first face record: count 3, then 0 1 2 as little-endian int32.
  const std::string face0 = Bytes().Put<std::uint8_t>(3).Put(0).Put(1).Put(2).str();
  EXPECT_EQ(bytes.substr(header.size() + 5 * kVertexBytes, kFaceBytes), face0);
  ExpectMeshesEqual(ReadPly(path), mesh);
  int files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);  // no temporary left behind
}

TEST(PlyTest, AsciiRoundTripIsExact) {
  test::TempDir dir;
  const std::string path = dir / "mesh_ascii.ply";
  const Mesh mesh = TestMesh();
  WritePly(path, mesh, PlyFormat::kAscii);
  const std::string text = ReadAll(path);
  EXPECT_EQ(text.rfind("ply\nformat ascii 1.0\n", 0), 0u);
  EXPECT_TRUE(Contains(text, "end_header\n0 0 0 0 0 0 0 0 1\n1 -0 0.1 255 128 1 0.6 0.8 0\n"))
      << text;
  EXPECT_TRUE(Contains(text, "\n3 0 1 2\n3 2 3 4\n3 4 0 1\n")) << text;
  ExpectMeshesEqual(ReadPly(path), mesh);
}

TEST(PlyTest, PointCloudWithoutOptionalData) {
  test::TempDir dir;
  Mesh cloud;
  cloud.vertices = {{1, 2, 3}, {4, 5, 6}};
  for (PlyFormat format : {PlyFormat::kBinary, PlyFormat::kAscii}) {
    const std::string path = dir / "cloud.ply";
    WritePly(path, cloud, format);
    const std::string text = ReadAll(path);
    EXPECT_FALSE(Contains(text, "face"));
    EXPECT_FALSE(Contains(text, "red"));
    EXPECT_FALSE(Contains(text, "nx"));
    const Mesh back = ReadPly(path);
    ExpectMeshesEqual(back, cloud);
    EXPECT_FALSE(back.HasColors());
    EXPECT_FALSE(back.HasNormals());
  }
  Mesh empty;
  WritePly(dir / "empty.ply", empty);
  EXPECT_TRUE(ReadPly(dir / "empty.ply").vertices.empty());
}

TEST(PlyTest, HandWrittenAsciiParsesToKnownNumbers) {
  test::TempDir dir;
  const std::string path = dir / "hand.ply";
  // CRLF, comments, obj_info, double coordinates, alpha and quality to skip, an edge element
  // between vertex and face, a quad and a pentagon (fan-triangulated), 'vertex_index' with an
  // int count and uint indices, and a face property after the list.
  test::WriteTextFile(path,
                      "ply\r\n"
                      "format ascii 1.0\r\n"
                      "comment made by hand\r\n"
                      "obj_info nothing\r\n"
                      "element vertex 5\r\n"
                      "property double x\r\n"
                      "property double y\r\n"
                      "property double z\r\n"
                      "property float quality\r\n"
                      "property uchar red\r\n"
                      "property uchar green\r\n"
                      "property uchar blue\r\n"
                      "property uchar alpha\r\n"
                      "element edge 2\r\n"
                      "property int vertex1\r\n"
                      "property int vertex2\r\n"
                      "element face 2\r\n"
                      "property list int uint vertex_index\r\n"
                      "property uchar flags\r\n"
                      "end_header\r\n"
                      "0 0 0 0.5 255 0 0 255\r\n"
                      "1.5 0 0 0.5 0 255 0 255\r\n"
                      "1.5 2.25 0 0.5 0 0 255 128\r\n"
                      "0 2.25 -1e-3 0.5 1 2 3 0\r\n"
                      "\r\n"
                      "+4 5 6 0.5 255.000 254 253 0\r\n"
                      "0 1\r\n"
                      "1 2\r\n"
                      "4 0 1 2 3 7\r\n"
                      "5 0 1 2 3 4 9");
  const Mesh m = ReadPly(path);
  ASSERT_EQ(m.vertices.size(), 5u);
  EXPECT_EQ(m.vertices[1], Eigen::Vector3f(1.5f, 0.0f, 0.0f));
  EXPECT_EQ(m.vertices[2], Eigen::Vector3f(1.5f, 2.25f, 0.0f));
  EXPECT_EQ(m.vertices[3], Eigen::Vector3f(0.0f, 2.25f, -1e-3f));
  EXPECT_EQ(m.vertices[4], Eigen::Vector3f(4.0f, 5.0f, 6.0f));
  ASSERT_EQ(m.colors.size(), 5u);
  EXPECT_EQ(m.colors[0], Color8(255, 0, 0));
  EXPECT_EQ(m.colors[2], Color8(0, 0, 255));
  EXPECT_EQ(m.colors[3], Color8(1, 2, 3));
  EXPECT_EQ(m.colors[4], Color8(255, 254, 253));
  EXPECT_FALSE(m.HasNormals());
  ASSERT_EQ(m.faces.size(), 5u);  // quad -> 2, pentagon -> 3
  EXPECT_EQ(m.faces[0], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.faces[1], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(m.faces[2], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.faces[3], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(m.faces[4], Eigen::Vector3i(0, 3, 4));
}

TEST(PlyTest, HandBuiltBinaryWithDoublesAndExtraElements) {
  test::TempDir dir;
  const std::string path = dir / "doubles.ply";
  const std::string header =
      "ply\n"
      "format binary_little_endian 1.0\n"
      "element vertex 3\n"
      "property double x\n"
      "property double y\n"
      "property double z\n"
      "property float nx\n"
      "property float ny\n"
      "property float nz\n"
      "property float quality\n"
      "element material 1\n"
      "property list uchar float values\n"
      "element face 1\n"
      "property list int int vertex_indices\n"
      "end_header\n";
  Bytes b;
  b.Put(0.1).Put(0.2).Put(0.3).Put(0.0f).Put(0.0f).Put(1.0f).Put(9.0f);
  b.Put(1.0).Put(2.0).Put(3.0).Put(1.0f).Put(0.0f).Put(0.0f).Put(9.0f);
  b.Put(-1.0).Put(-2.0).Put(-3.0).Put(0.0f).Put(1.0f).Put(0.0f).Put(9.0f);
  b.Put<std::uint8_t>(2).Put(0.5f).Put(0.25f);  // material, skipped
  b.Put<std::int32_t>(3).Put(2).Put(1).Put(0);
  WriteBytes(path, header + b.str());
  const Mesh m = ReadPly(path);
  ASSERT_EQ(m.vertices.size(), 3u);
  EXPECT_EQ(m.vertices[0], Eigen::Vector3f(0.1f, 0.2f, 0.3f));  // double rounded to float
  EXPECT_EQ(m.vertices[2], Eigen::Vector3f(-1.0f, -2.0f, -3.0f));
  ASSERT_EQ(m.normals.size(), 3u);
  EXPECT_EQ(m.normals[1], Eigen::Vector3f(1.0f, 0.0f, 0.0f));
  EXPECT_FALSE(m.HasColors());
  ASSERT_EQ(m.faces.size(), 1u);
  EXPECT_EQ(m.faces[0], Eigen::Vector3i(2, 1, 0));
}

TEST(PlyTest, BigEndianIsSupported) {
  test::TempDir dir;
  const std::string path = dir / "big.ply";
  const std::string header =
      "ply\n"
      "format binary_big_endian 1.0\n"
      "element vertex 3\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "element face 1\n"
      "property list uchar uint vertex_indices\n"
      "end_header\n";
  Bytes b(/*big_endian=*/true);
  b.Put(1.5f).Put(-2.0f).Put(3.25f).Put<std::uint8_t>(1).Put<std::uint8_t>(2).Put<std::uint8_t>(3);
  b.Put(0.0f).Put(0.0f).Put(0.0f).Put<std::uint8_t>(0).Put<std::uint8_t>(0).Put<std::uint8_t>(0);
  b.Put(1.0f).Put(1.0f).Put(1.0f).Put<std::uint8_t>(9).Put<std::uint8_t>(9).Put<std::uint8_t>(9);
  b.Put<std::uint8_t>(3).Put<std::uint32_t>(0).Put<std::uint32_t>(2).Put<std::uint32_t>(1);
  WriteBytes(path, header + b.str());
  const Mesh m = ReadPly(path);
  ASSERT_EQ(m.vertices.size(), 3u);
  EXPECT_EQ(m.vertices[0], Eigen::Vector3f(1.5f, -2.0f, 3.25f));
  EXPECT_EQ(m.colors[0], Color8(1, 2, 3));
  ASSERT_EQ(m.faces.size(), 1u);
  EXPECT_EQ(m.faces[0], Eigen::Vector3i(0, 2, 1));
}

TEST(PlyTest, FloatColoursAreScaled) {
  test::TempDir dir;
  const std::string path = dir / "float_colour.ply";
  test::WriteTextFile(path,
                      "ply\nformat ascii 1.0\nelement vertex 2\n"
                      "property float x\nproperty float y\nproperty float z\n"
                      "property float red\nproperty float green\nproperty float blue\n"
                      "end_header\n"
                      "0 0 0 1 0.5 0\n"
                      "1 1 1 2 -1 0.002\n");
  const Mesh m = ReadPly(path);
  ASSERT_EQ(m.colors.size(), 2u);
  EXPECT_EQ(m.colors[0], Color8(255, 128, 0));  // 127.5 rounds up
  EXPECT_EQ(m.colors[1], Color8(255, 0, 1));    // clamped, 0.51 rounds to 1
}

TEST(PlyTest, AsciiUnderflowReadsAsZeroOverflowIsAnError) {
  test::TempDir dir;
  const std::string path = dir / "tiny.ply";
  test::WriteTextFile(path,
                      "ply\nformat ascii 1.0\nelement vertex 1\n"
                      "property float x\nproperty float y\nproperty double z\n"
                      "end_header\n"
                      "1e-50 1.4e-45 1e-400\n");
  const Mesh m = ReadPly(path);
  ASSERT_EQ(m.vertices.size(), 1u);
  EXPECT_EQ(m.vertices[0], Eigen::Vector3f(0.0f, std::numeric_limits<float>::denorm_min(), 0.0f));

  test::WriteTextFile(path,
                      "ply\nformat ascii 1.0\nelement vertex 1\n"
                      "property float x\nproperty float y\nproperty float z\n"
                      "end_header\n"
                      "0 1e39 0\n");
  EXPECT_EQ(InputErrorMessage([&] { ReadPly(path); }),
            path + ":8: vertex 0: property 'y' value '1e39' is out of range for float");
}

// ---------------------------------------------------------------------------------------------
// Malformed input: every error names the file.

class PlyErrorTest : public ::testing::Test {
 protected:
  // Writes `content` to a file and returns ReadPly's error message without the leading file
  // name, after checking that the message starts with it.
  std::string ErrorFor(const std::string& name, const std::string& content) {
    const std::string path = dir_ / name;
    WriteBytes(path, content);
    const std::string msg = InputErrorMessage([&] { ReadPly(path); });
    EXPECT_EQ(msg.rfind(path, 0), 0u) << "message does not start with the file: " << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos);
    return msg.rfind(path, 0) == 0 ? msg.substr(path.size()) : msg;
  }
  test::TempDir dir_;
};

const char kAsciiTriangleHeader[] =
    "ply\n"                                     // 1
    "format ascii 1.0\n"                        // 2
    "element vertex 3\n"                        // 3
    "property float x\n"                        // 4
    "property float y\n"                        // 5
    "property float z\n"                        // 6
    "element face 1\n"                          // 7
    "property list uchar int vertex_indices\n"  // 8
    "end_header\n";                             // 9

TEST_F(PlyErrorTest, MissingFile) {
  const std::string path = dir_ / "absent.ply";
  EXPECT_EQ(InputErrorMessage([&] { ReadPly(path); }), path + ": file not found");
  EXPECT_EQ(InputErrorMessage([&] { ReadPly(dir_.path()); }),
            dir_.path() + ": is a folder, not a PLY file");
}

TEST_F(PlyErrorTest, BadMagic) {
  EXPECT_EQ(ErrorFor("obj.ply", "v 0 0 0\n"), ":1: not a PLY file (the first line must be 'ply')");
  EXPECT_EQ(ErrorFor("empty.ply", ""), ": not a PLY file (empty file)");
  EXPECT_EQ(ErrorFor("plyx.ply", "plyx\nformat ascii 1.0\nend_header\n"),
            ":1: not a PLY file (the first line must be 'ply')");
}

TEST_F(PlyErrorTest, UnsupportedFormatAndVersion) {
  EXPECT_EQ(ErrorFor("f.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n"),
            ":2: unsupported PLY format 'binary_middle_endian' (expected ascii, "
            "binary_little_endian or binary_big_endian)");
  EXPECT_EQ(ErrorFor("v.ply", "ply\nformat ascii 2.0\nend_header\n"),
            ":2: unsupported PLY version '2.0' (expected 1.0)");
  EXPECT_EQ(ErrorFor("nofmt.ply", "ply\nelement vertex 1\nend_header\n"),
            ":2: 'element' before the 'format' line");
}

TEST_F(PlyErrorTest, HeaderProblems) {
  EXPECT_EQ(ErrorFor("noend.ply", "ply\nformat ascii 1.0\nelement vertex 0\n"),
            ":3: PLY header has no 'end_header' line");
  EXPECT_EQ(ErrorFor("kw.ply", "ply\nformat ascii 1.0\nelemnt vertex 1\nend_header\n"),
            ":3: unknown PLY header keyword 'elemnt'");
  EXPECT_EQ(ErrorFor("count.ply", "ply\nformat ascii 1.0\nelement vertex -4\nend_header\n"),
            ":3: element count '-4' is not a non-negative integer");
  EXPECT_EQ(ErrorFor("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n"),
            ":3: 'property' before any 'element'");
  EXPECT_EQ(ErrorFor("novertex.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n"),
            ": PLY file has no 'vertex' element");
  EXPECT_EQ(ErrorFor("noz.ply",
                     "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                     "property float y\nend_header\n0 0\n"),
            ":3: vertex element has no property 'z'");
  EXPECT_EQ(ErrorFor("partial_colour.ply",
                     "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                     "property float y\nproperty float z\nproperty uchar red\nend_header\n"),
            ":3: vertex colour needs all of red, green and blue, found only some");
  EXPECT_EQ(ErrorFor("noindices.ply",
                     "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                     "property float y\nproperty float z\nelement face 1\n"
                     "property list uchar int verts\nend_header\n3 0 0 0\n"),
            ":7: face element has no list property 'vertex_indices' (or 'vertex_index')");
}

TEST_F(PlyErrorTest, UnsupportedPropertyTypes) {
  EXPECT_EQ(ErrorFor("t1.ply",
                     "ply\nformat binary_little_endian 1.0\nelement vertex 1\n"
                     "property float128 x\nend_header\n"),
            ":4: unknown property type 'float128'");
  EXPECT_EQ(ErrorFor("t2.ply",
                     "ply\nformat binary_little_endian 1.0\nelement vertex 1\n"
                     "property list uchar string names\nend_header\n"),
            ":4: unknown property type 'string'");
  EXPECT_EQ(ErrorFor("t3.ply",
                     "ply\nformat binary_little_endian 1.0\nelement face 1\n"
                     "property list float int vertex_indices\nend_header\n"),
            ":4: list count type 'float' must be an integer type");
  EXPECT_EQ(ErrorFor("t4.ply",
                     "ply\nformat binary_little_endian 1.0\nelement vertex 0\n"
                     "property float x\nproperty float y\nproperty float z\n"
                     "element face 0\nproperty list uchar float vertex_indices\nend_header\n"),
            ":7: face vertex index type 'float' is not an integer type");
  EXPECT_EQ(ErrorFor("t5.ply",
                     "ply\nformat binary_little_endian 1.0\nelement vertex 0\n"
                     "property float x\nproperty float y\nproperty float z\n"
                     "property short red\nproperty short green\nproperty short blue\nend_header\n"),
            ":3: unsupported type 'short' for colour property 'red' (expected uchar, or float "
            "in [0, 1])");
}

TEST_F(PlyErrorTest, TruncatedBinaryBody) {
  test::TempDir dir;
  const std::string good = dir / "good.ply";
  WritePly(good, TestMesh());
  const std::string bytes = ReadAll(good);
  const std::size_t header_size = std::strlen(kBinaryHeader);
  // Cut inside the faces (the last face record loses its last index).
  std::string msg = ErrorFor("cut_face.ply", bytes.substr(0, bytes.size() - 2));
  EXPECT_EQ(msg, ": truncated PLY body: face 2 of 3 needs " + std::to_string(bytes.size()) +
                     " bytes but the file has only " + std::to_string(bytes.size() - 2));
  // Cut inside the vertices (vertex 3 of 5 is incomplete).
  msg = ErrorFor("cut_vertex.ply", bytes.substr(0, header_size + 3 * kVertexBytes + 5));
  EXPECT_TRUE(Contains(msg, "truncated PLY body: vertex 3 of 5")) << msg;
  // No body at all.
  msg = ErrorFor("no_body.ply", bytes.substr(0, header_size));
  EXPECT_TRUE(Contains(msg, "truncated PLY body: vertex 0 of 5")) << msg;
  // A header that promises a billion vertices fails fast instead of allocating.
  std::string huge = bytes;
  huge.replace(huge.find("vertex 5"), 8, "vertex 999999999");
  msg = ErrorFor("huge.ply", huge);
  EXPECT_TRUE(Contains(msg, "truncated PLY body: vertex 6 of 999999999"))
      << msg;  // 174 bytes hold 6
  // A skipped fixed-size element that does not fit.
  msg = ErrorFor("cut_edge.ply",
                 "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n"
                 "property float y\nproperty float z\nelement edge 2\nproperty int v1\n"
                 "property int v2\nend_header\n" +
                     Bytes().Put(0.0f).Put(0.0f).Put(0.0f).Put(0).Put(0).Put(0).str());
  EXPECT_TRUE(Contains(msg, "truncated PLY body: edge 1 of 2")) << msg;
}

TEST_F(PlyErrorTest, TruncatedAsciiBody) {
  const std::string msg =
      ErrorFor("short.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n");
  EXPECT_EQ(msg, ":11: truncated PLY body: the file ends before vertex 2 of 3");
  EXPECT_EQ(ErrorFor("noface.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n"),
            ":12: truncated PLY body: the file ends before face 0 of 1");
}

TEST_F(PlyErrorTest, FaceIndexOutOfRange) {
  EXPECT_EQ(
      ErrorFor("range.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
      ":13: face 0: vertex index 3 is out of range [0, 3)");
  EXPECT_EQ(ErrorFor("negative.ply",
                     std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n"),
            ":13: face 0: vertex index -1 is out of range [0, 3)");
  // Binary: the message names the face but no line.
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n"
      "property float y\nproperty float z\nelement face 2\n"
      "property list uchar int vertex_indices\nend_header\n";
  Bytes b;
  b.Put(0.0f).Put(0.0f).Put(0.0f);
  b.Put<std::uint8_t>(3).Put(0).Put(0).Put(0);
  b.Put<std::uint8_t>(3).Put(0).Put(7).Put(0);
  EXPECT_EQ(ErrorFor("range_bin.ply", header + b.str()),
            ": face 1: vertex index 7 is out of range [0, 1)");
}

TEST_F(PlyErrorTest, NonFiniteCoordinates) {
  EXPECT_EQ(ErrorFor("nan.ply", std::string(kAsciiTriangleHeader) + "0 0 0\nnan 0 0\n0 1 0\n"),
            ":11: vertex 1 has a NaN or infinite coordinate");
  EXPECT_EQ(ErrorFor("inf.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 -inf 0\n"),
            ":12: vertex 2 has a NaN or infinite coordinate");
  Mesh mesh = TestMesh();
  test::TempDir dir;
  WritePly(dir / "m.ply", mesh);
  std::string bytes = ReadAll(dir / "m.ply");
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&bytes[std::strlen(kBinaryHeader) + 2 * kVertexBytes + 4], &nan, 4);  // vertex 2, y
  EXPECT_EQ(ErrorFor("nan_bin.ply", bytes), ": vertex 2 has a NaN or infinite coordinate");
}

TEST_F(PlyErrorTest, DegenerateFaces) {
  EXPECT_EQ(ErrorFor("two.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n2 0 1\n"),
            ":13: face 0 has 2 vertices (a face needs at least 3)");
  EXPECT_EQ(ErrorFor("zero.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n0\n"),
            ":13: face 0 has 0 vertices (a face needs at least 3)");
}

TEST_F(PlyErrorTest, MalformedAsciiValues) {
  EXPECT_EQ(ErrorFor("word.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 zero 0\n0 1 0\n"),
            ":11: vertex 1: property 'y' value 'zero' is not a number");
  EXPECT_EQ(ErrorFor("few.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0\n0 1 0\n"),
            ":11: vertex 1: too few values (2), property 'z' is missing");
  EXPECT_EQ(ErrorFor("many.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0 5\n0 1 0\n"),
            ":11: vertex 1: 4 values, but the header declares 3");
  EXPECT_EQ(
      ErrorFor("list.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 1\n"),
      ":13: face 0: too few values (3), property 'vertex_indices' is missing");
  EXPECT_EQ(
      ErrorFor("uchar.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n"),
      ":13: face 0: property 'vertex_indices' value '300' is out of range for uchar");
  EXPECT_EQ(
      ErrorFor("frac.ply", std::string(kAsciiTriangleHeader) + "0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n"),
      ":13: face 0: property 'vertex_indices' value '1.5' is not an integer (int)");
}

TEST(PlyWriteTest, InconsistentMeshIsRejectedBeforeWriting) {
  test::TempDir dir;
  const std::string path = dir / "bad.ply";
  Mesh m = TestMesh();
  m.colors.pop_back();
  EXPECT_THROW(WritePly(path, m), std::invalid_argument);
  m = TestMesh();
  m.normals.push_back({0, 0, 1});
  EXPECT_THROW(WritePly(path, m), std::invalid_argument);
  m = TestMesh();
  m.faces.push_back({0, 1, 5});
  try {
    WritePly(path, m);
    ADD_FAILURE() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), path + ": face 3 has vertex index 5 out of range [0, 5)");
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

TEST(PlyWriteTest, UnwritableFolder) {
  const std::string msg =
      InputErrorMessage([] { WritePly("/proc/dg_no_such_dir/mesh.ply", TestMesh()); });
  EXPECT_EQ(msg.rfind("/proc/dg_no_such_dir/mesh.ply: cannot write", 0), 0u) << msg;
}

// ---------------------------------------------------------------------------------------------

Mesh LargeMesh(std::size_t num_vertices) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-10.0f, 10.0f);
  Mesh m;
  m.vertices.resize(num_vertices);
  m.colors.resize(num_vertices);
  m.normals.resize(num_vertices);
  for (std::size_t i = 0; i < num_vertices; ++i) {
    m.vertices[i] = {u(rng), u(rng), u(rng)};
    m.colors[i] = Color8(static_cast<std::uint8_t>(i), static_cast<std::uint8_t>(i >> 8),
                         static_cast<std::uint8_t>(i >> 16));
    m.normals[i] = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
  }
  const int n = static_cast<int>(num_vertices);
  m.faces.resize(2 * num_vertices);
  for (int f = 0; f < 2 * n; ++f)
    m.faces[static_cast<std::size_t>(f)] = {f % n, (f + 1) % n, (f * 7 + 3) % n};
  return m;
}

// This thread's CPU time, s: unlike wall time it does not grow when other jobs share the cores.
double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

TEST(PlyPerformanceTest, MillionVertexBinaryMeshIsFast) {
  test::TempDir dir;
  const std::string path = dir / "large.ply";
  const Mesh mesh = LargeMesh(1'000'000);
  const double t0 = ThreadCpuSeconds();
  WritePly(path, mesh);
  const double t1 = ThreadCpuSeconds();
  const Mesh back = ReadPly(path);
  const double t2 = ThreadCpuSeconds();
  const double write_s = t1 - t0;
  const double read_s = t2 - t1;
  RecordProperty("write_cpu_ms", static_cast<int>(write_s * 1e3));
  RecordProperty("read_cpu_ms", static_cast<int>(read_s * 1e3));
  std::printf("1M vertices + 2M faces binary PLY (%.1f MB): write %.0f ms, read %.0f ms CPU\n",
              static_cast<double>(fs::file_size(path)) / 1e6, write_s * 1e3, read_s * 1e3);
  ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
  ASSERT_EQ(back.faces.size(), mesh.faces.size());
  EXPECT_EQ(back.vertices[123456], mesh.vertices[123456]);
  EXPECT_EQ(back.colors[999999], mesh.colors[999999]);
  EXPECT_EQ(back.normals[500000], mesh.normals[500000]);
  EXPECT_EQ(back.faces[1999999], mesh.faces[1999999]);
#if defined(NDEBUG) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  // Optimised builds only: "well under a second" of CPU each (~0.1 s on the dev machine; wall
  // time reached 1.8 s with the 2 cores shared by a load of 15, CPU time does not).
  EXPECT_LT(write_s, 1.0);
  EXPECT_LT(read_s, 1.0);
#endif
}

}  // namespace
}  // namespace dg
