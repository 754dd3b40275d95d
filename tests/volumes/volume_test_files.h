// Writes small NIfTI, MetaImage and NRRD files byte by byte, so the readers can be checked
// against known voxels and transforms without any third-party writer.
#pragma once

#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <zlib.h>

#include "incise/base/error.h"

namespace incise::volumes::testing {

using Bytes = std::vector<unsigned char>;

inline std::string tmpPath(const std::string& name) {
  std::filesystem::create_directories(INCISE_TEST_TMP);
  return std::string(INCISE_TEST_TMP) + "/" + name;
}

/// The message of the InputError @p f throws, or "(no InputError)"; any other exception
/// escapes and fails the test (it would be exit code 1, an internal error).
template <class F> std::string inputErrorOf(F&& f) {
  try {
    f();
  } catch (const incise::InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

inline void writeFile(const std::string& path, const Bytes& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

inline void writeGz(const std::string& path, const Bytes& b) {
  gzFile f = gzopen(path.c_str(), "wb");
  gzwrite(f, b.data(), unsigned(b.size()));
  gzclose(f);
}

/// zlib-compressed copy of @p b (MetaImage CompressedData).
inline Bytes zlibCompress(const Bytes& b) {
  uLongf n = compressBound(uLong(b.size()));
  Bytes out(n);
  compress(out.data(), &n, b.data(), uLong(b.size()));
  out.resize(n);
  return out;
}

/// gzip-compressed copy of @p b (NRRD gzip encoding).
inline Bytes gzipCompress(const Bytes& b) {
  z_stream zs{};
  deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  Bytes out(deflateBound(&zs, uLong(b.size())) + 32);
  zs.next_in = const_cast<unsigned char*>(b.data());
  zs.avail_in = uInt(b.size());
  zs.next_out = out.data();
  zs.avail_out = uInt(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

/// Appends @p v in the given byte order.
template <class T> void put(Bytes& b, T v, bool bigEndian) {
  unsigned char raw[sizeof(T)];
  std::memcpy(raw, &v, sizeof(T));
  for (std::size_t i = 0; i < sizeof(T); ++i) b.push_back(raw[bigEndian ? sizeof(T) - 1 - i : i]);
}

/// Overwrites bytes at @p offset with @p v in the given byte order.
template <class T> void poke(Bytes& b, std::size_t offset, T v, bool bigEndian) {
  Bytes tmp;
  put(tmp, v, bigEndian);
  std::memcpy(b.data() + offset, tmp.data(), sizeof(T));
}

/// NIfTI-1 header fields the tests set.
struct NiftiHeader {
  std::array<std::int16_t, 8> dim{3, 1, 1, 1, 1, 1, 1, 1};
  std::int16_t datatype = 4; // int16
  std::int16_t bitpix = 16;
  std::array<float, 8> pixdim{1, 1, 1, 1, 1, 1, 1, 1};
  float sclSlope = 0, sclInter = 0;
  std::int16_t qformCode = 0, sformCode = 0;
  float qb = 0, qc = 0, qd = 0, qx = 0, qy = 0, qz = 0;
  std::array<float, 12> srow{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  bool bigEndian = false;
  char xyztUnits = 2; // mm
};

/// The 352 header bytes (header plus the empty extension flag) for @p h.
inline Bytes niftiHeaderBytes(const NiftiHeader& h) {
  Bytes b(352, 0);
  const bool be = h.bigEndian;
  poke<std::int32_t>(b, 0, 348, be);
  for (int i = 0; i < 8; ++i) poke<std::int16_t>(b, 40 + 2 * i, h.dim[i], be);
  poke<std::int16_t>(b, 70, h.datatype, be);
  poke<std::int16_t>(b, 72, h.bitpix, be);
  for (int i = 0; i < 8; ++i) poke<float>(b, 76 + 4 * i, h.pixdim[i], be);
  poke<float>(b, 108, 352.0f, be);
  poke<float>(b, 112, h.sclSlope, be);
  poke<float>(b, 116, h.sclInter, be);
  b[123] = static_cast<unsigned char>(h.xyztUnits);
  poke<std::int16_t>(b, 252, h.qformCode, be);
  poke<std::int16_t>(b, 254, h.sformCode, be);
  const float q[6] = {h.qb, h.qc, h.qd, h.qx, h.qy, h.qz};
  for (int i = 0; i < 6; ++i) poke<float>(b, 256 + 4 * i, q[i], be);
  for (int i = 0; i < 12; ++i) poke<float>(b, 280 + 4 * i, h.srow[i], be);
  std::memcpy(b.data() + 344, "n+1\0", 4);
  return b;
}

} // namespace incise::volumes::testing
