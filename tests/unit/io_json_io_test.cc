#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/error.h"
#include "io/json_io.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(JsonIoTest, WritesPrettyWithTrailingNewline) {
  test::TempDir dir;
  const std::string path = dir / "report.json";
  nlohmann::json j;
  j["frames"] = 3;
  j["rmse_m"] = 0.25;
  j["names"] = {"a", "b"};
  j["empty"] = nlohmann::json::object();
  WriteJson(path, j);
  EXPECT_EQ(ReadAll(path),
            "{\n"
            "  \"empty\": {},\n"
            "  \"frames\": 3,\n"
            "  \"names\": [\n"
            "    \"a\",\n"
            "    \"b\"\n"
            "  ],\n"
            "  \"rmse_m\": 0.25\n"
            "}\n");
  EXPECT_EQ(ReadJson(path), j);
}

TEST(JsonIoTest, RoundTripKeepsNumbersAndUnicode) {
  test::TempDir dir;
  const std::string path = dir / "meta.json";
  const nlohmann::json j = {{"t_ns", 1305031102175304000LL},
                            {"x", 0.1},
                            {"tiny", 1e-300},
                            {"name", "K\u00f6ln \u2192 \u6771\u4eac"},
                            {"list", {1, 2.5, nullptr, true}}};
  WriteJson(path, j);
  const nlohmann::json back = ReadJson(path);
  EXPECT_EQ(back, j);
  EXPECT_EQ(back["t_ns"].get<long long>(), 1305031102175304000LL);
  EXPECT_EQ(back["x"].get<double>(), 0.1);
  EXPECT_NE(ReadAll(path).find("K\u00f6ln"), std::string::npos);  // UTF-8 kept, not \u-escaped
}

TEST(JsonIoTest, InvalidUtf8IsReplacedNotThrown) {
  test::TempDir dir;
  const std::string path = dir / "bad_utf8.json";
  WriteJson(path, nlohmann::json{{"file", std::string("a\xff"
                                                      "b")}});
  EXPECT_EQ(ReadJson(path)["file"].get<std::string>(),
            "a\xef\xbf\xbd"
            "b");  // U+FFFD
}

TEST(JsonIoTest, ParseErrorNamesFileByteAndLine) {
  test::TempDir dir;
  const std::string path = dir / "broken.json";
  // The '}' at byte 20 (line 3, column 8) is where a value is expected.
  test::WriteTextFile(path, "{\n  \"a\": 1,\n  \"b\": }\n");
  const std::string msg = InputErrorMessage([&] { ReadJson(path); });
  EXPECT_EQ(msg.rfind(path + ":3: invalid JSON at byte 20: parse error at line 3, column 8", 0), 0u)
      << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos);
}

TEST(JsonIoTest, ParseErrorOnFirstLineAndTruncatedFile) {
  test::TempDir dir;
  const std::string first = dir / "first.json";
  test::WriteTextFile(first, "[1, 2,, 3]");
  std::string msg = InputErrorMessage([&] { ReadJson(first); });
  EXPECT_EQ(msg.rfind(first + ":1: invalid JSON at byte 7:", 0), 0u) << msg;

  const std::string truncated = dir / "truncated.json";
  test::WriteTextFile(truncated, "{\n  \"a\": [1,\n");
  msg = InputErrorMessage([&] { ReadJson(truncated); });
  EXPECT_EQ(msg.rfind(truncated + ":3: invalid JSON at byte 14:", 0), 0u) << msg;

  const std::string empty = dir / "empty.json";
  test::WriteTextFile(empty, "");
  msg = InputErrorMessage([&] { ReadJson(empty); });
  EXPECT_EQ(msg.rfind(empty + ":1: invalid JSON at byte 1:", 0), 0u) << msg;
}

TEST(JsonIoTest, MissingFileAndFolder) {
  test::TempDir dir;
  EXPECT_EQ(InputErrorMessage([&] { ReadJson(dir / "absent.json"); }),
            (dir / "absent.json") + ": file not found");
  EXPECT_EQ(InputErrorMessage([&] { ReadJson(dir.path()); }),
            dir.path() + ": is a folder, not a JSON file");
  const std::string msg =
      InputErrorMessage([&] { WriteJson(dir / "no/such/dir/x.json", nlohmann::json::array()); });
  EXPECT_EQ(msg.rfind((dir / "no/such/dir/x.json") + ": cannot write", 0), 0u) << msg;
}

TEST(JsonIoTest, WriteReplacesAtomically) {
  test::TempDir dir;
  const std::string path = dir / "x.json";
  WriteJson(path, nlohmann::json{{"v", 1}});
  WriteJson(path, nlohmann::json{{"v", 2}});
  EXPECT_EQ(ReadJson(path)["v"], 2);
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);
}

}  // namespace
}  // namespace dg
