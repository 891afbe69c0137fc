#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "core/error.h"

namespace dg {
namespace {

TEST(InputErrorTest, FullContext) {
  const InputError e(ErrorContext{"configs/kitti.yaml", 12, "fx"}, "must be positive");
  EXPECT_STREQ(e.what(), "configs/kitti.yaml:12: key 'fx': must be positive");
  EXPECT_EQ(e.context().file, "configs/kitti.yaml");
  EXPECT_EQ(e.context().line, 12);
  EXPECT_EQ(e.context().key, "fx");
  EXPECT_EQ(e.reason(), "must be positive");
}

TEST(InputErrorTest, PartsLeftOut) {
  EXPECT_STREQ(InputError(ErrorContext{"a.txt", 0, "fx"}, "bad").what(), "a.txt: key 'fx': bad");
  EXPECT_STREQ(InputError(ErrorContext{"", 0, "fx"}, "bad").what(), "key 'fx': bad");
  EXPECT_STREQ(InputError(ErrorContext{"", 0, ""}, "bad").what(), "bad");
  EXPECT_STREQ(InputError("a.txt", "missing").what(), "a.txt: missing");
  EXPECT_STREQ(InputError("a.txt", 3, "not a number").what(), "a.txt:3: not a number");
  EXPECT_STREQ(InputError("a.txt", 0, "no line").what(), "a.txt: no line");
  EXPECT_EQ(FormatErrorMessage(ErrorContext{"f", 1, "k"}, "r"), "f:1: key 'k': r");
}

TEST(InputErrorTest, MessageIsOneLine) {
  const InputError e(ErrorContext{"f.txt", 2, "k"}, "first\nsecond\r\nthird");
  const std::string what = e.what();
  EXPECT_EQ(what, "f.txt:2: key 'k': first second  third");
  EXPECT_EQ(what.find('\n'), std::string::npos);
  EXPECT_EQ(what.find('\r'), std::string::npos);
  EXPECT_EQ(e.reason(), "first\nsecond\r\nthird");  // the reason itself is kept as given
}

TEST(InputErrorTest, IsARuntimeError) {
  try {
    throw InputError("x.ply", "truncated");
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "x.ply: truncated");
    return;
  }
  FAIL() << "not caught as std::runtime_error";
}

}  // namespace
}  // namespace dg
