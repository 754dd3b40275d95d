// Base64 encoding (RFC 4648, with padding), for VTK's inline binary arrays and data URIs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace incise {

/// Base64 of @p n bytes at @p data.
inline std::string base64(const std::uint8_t* data, std::size_t n) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  for (std::size_t i = 0; i < n; i += 3) {
    const std::uint32_t b0 = data[i], b1 = i + 1 < n ? data[i + 1] : 0, b2 = i + 2 < n ? data[i + 2] : 0;
    const std::uint32_t v = (b0 << 16) | (b1 << 8) | b2;
    out += table[v >> 18 & 63];
    out += table[v >> 12 & 63];
    out += i + 1 < n ? table[v >> 6 & 63] : '=';
    out += i + 2 < n ? table[v & 63] : '=';
  }
  return out;
}

} // namespace incise
