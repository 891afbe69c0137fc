#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/error.h"
#include "io/text_file.h"
#include "tests/support/test_support.h"

namespace dg {
namespace {

using test::InputErrorMessage;

std::vector<std::string> Tokens(const std::string& joined_by_space) {
  std::vector<std::string> out;
  std::string token;
  for (char c : joined_by_space + " ") {
    if (c == ' ') {
      if (!token.empty()) out.push_back(token);
      token.clear();
    } else {
      token += c;
    }
  }
  return out;
}

TEST(TextFileTest, CrlfAndMissingFinalNewline) {
  test::TempDir dir;
  const std::string path = dir / "list.txt";
  test::WriteTextFile(path, "1 2 3\r\n4\t5 6\r\n7 8");
  const std::vector<TextLine> lines = ReadTextLines(path);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0].number, 1);
  EXPECT_EQ(lines[0].tokens, Tokens("1 2 3"));
  EXPECT_EQ(lines[1].number, 2);
  EXPECT_EQ(lines[1].tokens, Tokens("4 5 6"));  // no '\r' left on the last token
  EXPECT_EQ(lines[2].number, 3);
  EXPECT_EQ(lines[2].tokens, Tokens("7 8"));
}

TEST(TextFileTest, CommentsAndBlankLinesKeepLineNumbers) {
  test::TempDir dir;
  const std::string path = dir / "rgb.txt";
  test::WriteTextFile(path,
                      "# color images\n\n1.0 rgb/1.png\n   # indented comment\n  \t\n2.0 x\n");
  const std::vector<TextLine> lines = ReadTextLines(path);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].number, 3);
  EXPECT_EQ(lines[0].tokens, Tokens("1.0 rgb/1.png"));
  EXPECT_EQ(lines[1].number, 6);

  TextFileOptions keep;
  keep.skip_comments = false;
  const std::vector<TextLine> all = ReadTextLines(path, keep);
  ASSERT_EQ(all.size(), 4u);
  EXPECT_EQ(all[0].number, 1);
  EXPECT_EQ(all[0].tokens, Tokens("# color images"));
  EXPECT_EQ(all[2].number, 4);
}

TEST(TextFileTest, CommaSeparated) {
  test::TempDir dir;
  const std::string path = dir / "data.csv";
  test::WriteTextFile(path, "#timestamp,x,y\n1403636579763555584,4.688,-1.786\r\n");
  TextFileOptions csv;
  csv.comma_separated = true;
  const std::vector<TextLine> lines = ReadTextLines(path, csv);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0].number, 2);
  EXPECT_EQ(lines[0].tokens, Tokens("1403636579763555584 4.688 -1.786"));
  EXPECT_EQ(ParseInt(path, lines[0], 0), 1403636579763555584LL);
  EXPECT_DOUBLE_EQ(ParseDouble(path, lines[0], 2), -1.786);
}

TEST(TextFileTest, MissingFileNamesThePath) {
  test::TempDir dir;
  const std::string path = dir / "absent.txt";
  EXPECT_EQ(InputErrorMessage([&] { ReadTextLines(path); }),
            path + ": cannot open file (missing or unreadable)");
}

TextLine Line(int number, const std::string& text) { return TextLine{number, Tokens(text)}; }

TEST(TextFileTest, ParseDoubleValuesAndErrors) {
  const TextLine line = Line(7, "1.5 -2e-3 abc nan 1.5x inf 1e999");
  EXPECT_EQ(ParseDouble("p.txt", line, 0), 1.5);
  EXPECT_EQ(ParseDouble("p.txt", line, 1), -0.002);
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 2); }),
            "p.txt:7: field 3 'abc' is not a number");
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 3); }),
            "p.txt:7: field 4 'nan' is NaN, inf or out of range");
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 4); }),
            "p.txt:7: field 5 '1.5x' is not a number");
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 5); }),
            "p.txt:7: field 6 'inf' is NaN, inf or out of range");
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 6); }),
            "p.txt:7: field 7 '1e999' is NaN, inf or out of range");
  EXPECT_EQ(InputErrorMessage([&] { ParseDouble("p.txt", line, 7); }),
            "p.txt:7: expected at least 8 fields, found 7");
}

TEST(TextFileTest, ParseIntValuesAndErrors) {
  const TextLine line = Line(3, "42 -7 1.5 x 99999999999999999999");
  EXPECT_EQ(ParseInt("c.txt", line, 0), 42);
  EXPECT_EQ(ParseInt("c.txt", line, 1), -7);
  EXPECT_EQ(InputErrorMessage([&] { ParseInt("c.txt", line, 2); }),
            "c.txt:3: field 3 '1.5' is not an integer");
  EXPECT_EQ(InputErrorMessage([&] { ParseInt("c.txt", line, 3); }),
            "c.txt:3: field 4 'x' is not an integer");
  EXPECT_EQ(InputErrorMessage([&] { ParseInt("c.txt", line, 4); }),
            "c.txt:3: field 5 '99999999999999999999' is not an integer");
  EXPECT_EQ(InputErrorMessage([&] { ParseInt("c.txt", line, 5); }),
            "c.txt:3: expected at least 6 fields, found 5");
}

TEST(TextFileTest, RequireFieldCount) {
  const TextLine line = Line(9, "a b c");
  EXPECT_NO_THROW(RequireFieldCount("f.txt", line, 3));
  EXPECT_NO_THROW(RequireFieldCount("f.txt", line, 2, /*at_least=*/true));
  EXPECT_EQ(InputErrorMessage([&] { RequireFieldCount("f.txt", line, 2); }),
            "f.txt:9: expected 2 fields, found 3");
  EXPECT_EQ(InputErrorMessage([&] { RequireFieldCount("f.txt", line, 4, true); }),
            "f.txt:9: expected at least 4 fields, found 3");
}

TEST(TextFileTest, ParseDoubleToken) {
  EXPECT_EQ(ParseDoubleToken("0.25", "f", 1, "fx"), 0.25);
  EXPECT_EQ(InputErrorMessage([] { ParseDoubleToken("", "f", 2, "fx"); }),
            "f:2: fx '' is not a number");
  EXPECT_EQ(InputErrorMessage([] { ParseDoubleToken("-inf", "f", 2, "fx"); }),
            "f:2: fx '-inf' is NaN, inf or out of range");
}

}  // namespace
}  // namespace dg
