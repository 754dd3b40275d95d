// Short numbers for messages and warnings: "0.5", "1e+06", "-1000", not "0.500000"; and
// text made safe for HTML pages.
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

/// @p text with the characters HTML gives a meaning (< > & ") written as entities.
inline std::string htmlEscape(const std::string& text) {
  std::string o;
  for (char c : text) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else if (c == '"')
      o += "&quot;";
    else
      o += c;
  }
  return o;
}

} // namespace incise
