// Short numbers for messages and warnings: "0.5", "1e+06", "-1000", not "0.500000".
#pragma once

#include <cstdio>
#include <string>

namespace incise {

/// @p v in printf's "%g" style with @p significantDigits significant digits (6 by default,
/// the same as streaming a double): no trailing zeros, exponent only for very large or
/// small values; "inf" and "nan" for non-finite values.
/// @param[in] v                 the number
/// @param[in] significantDigits precision, at least 1
inline std::string fmt(double v, int significantDigits = 6) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", significantDigits < 1 ? 1 : significantDigits, v);
  return buf;
}

} // namespace incise
