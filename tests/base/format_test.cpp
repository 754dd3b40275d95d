// fmt: short numbers for messages, the same text as streaming a double.
#include "incise/base/format.h"

#include <cmath>
#include <sstream>

#include <gtest/gtest.h>

namespace incise {
namespace {

TEST(Fmt, PrintsShortNumbers) {
  EXPECT_EQ(fmt(0.5), "0.5");
  EXPECT_EQ(fmt(-1000), "-1000");
  EXPECT_EQ(fmt(1e6), "1e+06");
  EXPECT_EQ(fmt(1.0 / 3.0), "0.333333");
  EXPECT_EQ(fmt(INFINITY), "inf");
}

TEST(Fmt, MatchesAStreamWithTheSameDigits) {
  for (double v : {0.0, 0.1, -2.5, 123.456789, 1e-7, 6.02e23, 1234567.0})
    for (int digits : {1, 4, 6, 10}) {
      std::ostringstream s;
      s.precision(digits);
      s << v;
      EXPECT_EQ(fmt(v, digits), s.str()) << v << " with " << digits << " digits";
    }
}

TEST(Fmt, FourDigitsRoundSlicePositions) {
  EXPECT_EQ(fmt(123.456, 4), "123.5");
  EXPECT_EQ(fmt(0.48828125, 4), "0.4883");
}

} // namespace
} // namespace incise
