// readVolume dispatch, the raw-buffer-to-grid conversion and the helpers every reader shares.
#include <algorithm>
#include <cctype>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include <zlib.h>

#include "incise/base/error.h"
#include "incise/volumes/phantom.h"
#include "incise/volumes/volume.h"
#include "raw_volume.h"

namespace fs = std::filesystem;

namespace incise::volumes::detail {

int sampleSize(SampleType t) {
  switch (t) {
  case SampleType::u8:
  case SampleType::i8: return 1;
  case SampleType::i16:
  case SampleType::u16: return 2;
  case SampleType::i32:
  case SampleType::u32:
  case SampleType::f32: return 4;
  case SampleType::f64: return 8;
  }
  return 1;
}

const char* sampleTypeName(SampleType t) {
  switch (t) {
  case SampleType::u8: return "uint8";
  case SampleType::i8: return "int8";
  case SampleType::i16: return "int16";
  case SampleType::u16: return "uint16";
  case SampleType::i32: return "int32";
  case SampleType::u32: return "uint32";
  case SampleType::f32: return "float32";
  case SampleType::f64: return "float64";
  }
  return "?";
}

std::int64_t checkDims(const std::string& path, const std::array<std::int64_t, 3>& dims,
                       const ReadOptions& options) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] <= 0)
      throw InputError(path + ": header gives " + std::to_string(dims[a]) +
                       " voxels along axis " + std::to_string(a) +
                       "; every dimension must be at least 1");
  // Multiply in long double so absurd headers cannot overflow before the comparison.
  const long double n = static_cast<long double>(dims[0]) * dims[1] * dims[2];
  if (n > static_cast<long double>(options.maxVoxels) || dims[0] > INT32_MAX ||
      dims[1] > INT32_MAX || dims[2] > INT32_MAX) {
    std::ostringstream msg;
    msg << path << ": header says " << dims[0] << "x" << dims[1] << "x" << dims[2] << " = "
        << static_cast<double>(n) << " voxels, over the limit of " << options.maxVoxels
        << " voxels (ReadOptions.maxVoxels); if the volume really is that large, raise the "
           "limit with --max-voxels, otherwise the header is corrupt";
    throw InputError(msg.str());
  }
  return static_cast<std::int64_t>(dims[0] * dims[1] * dims[2]);
}

openvdb::math::Transform::Ptr makeTransform(const std::string& path,
                                            const std::array<double, 16>& m, VolumeInfo& info) {
  for (double v : m)
    if (!std::isfinite(v))
      throw InputError(path + ": the index-to-world transform holds a non-finite number; "
                              "fix the spacing and orientation fields of the header");
  std::array<double, 3> s{};
  for (int c = 0; c < 3; ++c) {
    s[c] = std::sqrt(m[c] * m[c] + m[4 + c] * m[4 + c] + m[8 + c] * m[8 + c]);
    if (!(s[c] > 0))
      throw InputError(path + ": voxel spacing along axis " + std::to_string(c) +
                       " is zero; fix the spacing field of the header");
    // Beyond this range a header is corrupt (no scanner makes 0.1 um or 10 m voxels), and
    // later geometry (meshing, inverse maps) would lose all precision.
    if (s[c] < kMinSpacingMm || s[c] > kMaxSpacingMm) {
      std::ostringstream msg;
      msg << path << ": voxel spacing along axis " << c << " is " << s[c]
          << " mm, outside the sane range " << kMinSpacingMm << " to " << kMaxSpacingMm
          << " mm; fix the spacing (pixdim, ElementSpacing, spacings or space directions) "
             "field of the header";
      throw InputError(msg.str());
    }
  }
  for (int r = 0; r < 3; ++r)
    if (std::fabs(m[r * 4 + 3]) > kMaxOriginMm) {
      std::ostringstream msg;
      msg << path << ": the origin's " << "xyz"[r] << " coordinate is " << m[r * 4 + 3]
          << " mm, beyond the sane limit of " << kMaxOriginMm
          << " mm; fix the origin (offset, qoffset, srow or space origin) field of the header";
      throw InputError(msg.str());
    }
  const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                     m[2] * (m[4] * m[9] - m[5] * m[8]);
  if (!(std::fabs(det) > 1e-6 * s[0] * s[1] * s[2]))
    throw InputError(path + ": the orientation matrix is singular (two voxel axes are "
                            "parallel); fix the orientation/direction fields of the header");
  info.leftHanded = det < 0;
  info.spacing = s;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) info.direction[r * 3 + c] = m[r * 4 + c] / s[c];
  info.origin = {m[3], m[7], m[11]};
  info.indexToWorld = m;
  info.indexToWorld[12] = info.indexToWorld[13] = info.indexToWorld[14] = 0;
  info.indexToWorld[15] = 1;
  // OpenVDB multiplies row vectors (v * M), so its matrix is the transpose of ours.
  openvdb::math::Mat4d vm = openvdb::math::Mat4d::identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) vm(c, r) = m[r * 4 + c];
  // OpenVDB refuses a matrix whose determinant is below an absolute 3e-15 (mm^3 here), which
  // the relative test above lets through for voxels a few femtometres wide.
  openvdb::math::MapBase::Ptr map;
  try {
    map.reset(new openvdb::math::AffineMap(vm));
  } catch (const openvdb::ArithmeticError&) {
    std::ostringstream msg;
    msg << path << ": voxels of " << s[0] << " x " << s[1] << " x " << s[2]
        << " mm are too small to place in world space (voxel volume " << std::fabs(det)
        << " mm^3); fix the spacing and orientation fields of the header";
    throw InputError(msg.str());
  }
  return openvdb::math::Transform::Ptr(new openvdb::math::Transform(map));
}

namespace {
template <class T> T loadSample(const unsigned char* p, bool swap) {
  unsigned char b[sizeof(T)];
  if (swap)
    for (std::size_t i = 0; i < sizeof(T); ++i) b[i] = p[sizeof(T) - 1 - i];
  else
    std::memcpy(b, p, sizeof(T));
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}
} // namespace

Volume buildVolume(RawVolume&& raw) {
  const std::size_t size = static_cast<std::size_t>(sampleSize(raw.type));
  const std::size_t nx = raw.dims[0], ny = raw.dims[1];
  const unsigned char* data = raw.bytes.data();
  const bool swap = raw.swapBytes;
  const double slope = raw.slope, inter = raw.intercept;
  const SampleType type = raw.type;
  raw.info.dims = raw.dims;
  raw.info.dataType = sampleTypeName(type);
  auto value = [&](int i, int j, int k) -> double {
    const unsigned char* p = data + ((std::size_t(k) * ny + std::size_t(j)) * nx + i) * size;
    double v = 0;
    switch (type) {
    case SampleType::u8: v = *p; break;
    case SampleType::i8: v = static_cast<signed char>(*p); break;
    case SampleType::i16: v = loadSample<std::int16_t>(p, swap); break;
    case SampleType::u16: v = loadSample<std::uint16_t>(p, swap); break;
    case SampleType::i32: v = loadSample<std::int32_t>(p, swap); break;
    case SampleType::u32: v = loadSample<std::uint32_t>(p, swap); break;
    case SampleType::f32: v = loadSample<float>(p, swap); break;
    case SampleType::f64: v = loadSample<double>(p, swap); break;
    }
    return v * slope + inter;
  };
  Volume out = buildVolumeFromFunction(std::move(raw.info), raw.indexToWorld, value);
  std::vector<unsigned char>().swap(raw.bytes);
  return out;
}

bool looksLikeHounsfield(const std::string& modality, double minValue, double maxValue,
                         double airFraction) {
  if (modality == "CT") return true;
  if (!modality.empty()) return false;
  // CT in HU: air near -1000 (padding down to -3024), tissue up to a few thousand, and a
  // visible share of voxels in the air peak.
  return minValue >= -3100 && minValue <= -900 && maxValue >= 0 && maxValue <= 4100 &&
         airFraction >= 0.01;
}

std::array<double, 16> mul4(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  std::array<double, 16> r{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) r[i * 4 + j] += a[i * 4 + k] * b[k * 4 + j];
  return r;
}

void lpsToRas(std::array<double, 16>& m) {
  for (int c = 0; c < 4; ++c) {
    m[c] = -m[c];
    m[4 + c] = -m[4 + c];
  }
}

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

std::string validUtf8(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  const std::size_t n = s.size();
  for (std::size_t i = 0; i < n;) {
    const unsigned char c = p[i];
    // Sequence length and the allowed range of the second byte (RFC 3629: no overlong
    // forms, no surrogates, nothing above U+10FFFF).
    std::size_t len = 0;
    unsigned char lo = 0x80, hi = 0xbf;
    if (c < 0x80) len = 1;
    else if (c >= 0xc2 && c <= 0xdf) len = 2;
    else if (c == 0xe0) len = 3, lo = 0xa0;
    else if (c >= 0xe1 && c <= 0xec) len = 3;
    else if (c == 0xed) len = 3, hi = 0x9f;
    else if (c >= 0xee && c <= 0xef) len = 3;
    else if (c == 0xf0) len = 4, lo = 0x90;
    else if (c >= 0xf1 && c <= 0xf3) len = 4;
    else if (c == 0xf4) len = 4, hi = 0x8f;
    bool ok = len > 0 && i + len <= n;
    for (std::size_t k = 1; ok && k < len; ++k) {
      const unsigned char b = p[i + k];
      ok = k == 1 ? (b >= lo && b <= hi) : (b >= 0x80 && b <= 0xbf);
    }
    if (ok) {
      out.append(s, i, len);
      i += len;
    } else {
      out += '?';
      ++i;
    }
  }
  return out;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::vector<double> parseNumbers(const std::string& path, const std::string& what,
                                 const std::string& s) {
  std::vector<double> out;
  std::string tok;
  auto flush = [&] {
    if (tok.empty()) return;
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0')
      throw InputError(path + ": field '" + what + "' holds '" + tok +
                       "', which is not a number");
    out.push_back(v);
    tok.clear();
  };
  for (char c : s) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == ',' || c == '(' || c == ')')
      flush();
    else
      tok += c;
  }
  flush();
  return out;
}

std::vector<unsigned char> readFileBytes(const std::string& path, std::uint64_t offset) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw InputError(path + ": cannot open the file; check the path and its permissions");
  in.seekg(0, std::ios::end);
  const std::streamoff end = in.tellg();
  if (end < 0) // a folder opens, but has no end to seek to
    throw InputError(path + ": cannot read the file (is it a folder?); check the path");
  const std::uint64_t size = static_cast<std::uint64_t>(end);
  if (offset > size) return {};
  in.seekg(static_cast<std::streamoff>(offset));
  std::vector<unsigned char> out(size - offset);
  in.read(reinterpret_cast<char*>(out.data()), static_cast<std::streamsize>(out.size()));
  return out;
}

void inflateAppend(const std::string& path, const unsigned char* in, std::size_t inSize,
                   std::vector<unsigned char>& out, std::size_t expected, bool allowExtra) {
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) // 15+32: accept zlib and gzip headers
    throw InputError(path + ": cannot initialise zlib");
  constexpr std::size_t kChunk = std::size_t(1) << 30; // zlib counts in 32-bit chunks
  const std::size_t base = out.size();
  unsigned char extra[64];
  bool intoExtra = false, more = false;
  int rc = Z_OK;
  std::size_t usedIn = 0, madeOut = 0; // totals kept here: zs.total_* are 32-bit on some hosts
  try {
    while (true) {
      if (zs.avail_in == 0 && usedIn < inSize) {
        zs.next_in = const_cast<unsigned char*>(in + usedIn);
        zs.avail_in = static_cast<uInt>(std::min(inSize - usedIn, kChunk));
      }
      if (zs.avail_out == 0 || (intoExtra && zs.avail_out == sizeof extra)) {
        if (madeOut < expected) {
          // Grow by at most kGrowChunk (or double) beyond what has arrived.
          if (base + madeOut == out.size()) {
            const std::size_t step = std::max<std::size_t>(kGrowChunk, madeOut);
            out.resize(base + std::min(expected, madeOut + step));
          }
          zs.next_out = out.data() + base + madeOut;
          zs.avail_out = static_cast<uInt>(std::min(out.size() - base - madeOut, kChunk));
        } else {
          intoExtra = true;
          zs.next_out = extra;
          zs.avail_out = sizeof extra;
        }
      }
      const uInt inBefore = zs.avail_in, outBefore = zs.avail_out;
      rc = inflate(&zs, Z_NO_FLUSH);
      usedIn += inBefore - zs.avail_in;
      if (!intoExtra) madeOut += outBefore - zs.avail_out;
      if (intoExtra && zs.avail_out != sizeof extra) more = true;
      if (rc != Z_OK || more) break; // Z_BUF_ERROR: no progress possible (input ran out)
    }
  } catch (...) {
    inflateEnd(&zs);
    throw;
  }
  const std::size_t produced = std::min<std::size_t>(madeOut, expected);
  const std::string zmsg = zs.msg ? zs.msg : "";
  inflateEnd(&zs);
  out.resize(base + produced);
  if (rc != Z_STREAM_END && rc != Z_OK && rc != Z_BUF_ERROR)
    throw InputError(path + ": the compressed voxel data is corrupt (zlib: " +
                     (zmsg.empty() ? std::to_string(rc) : zmsg) + ")");
  if (produced < expected)
    throw InputError(path + ": header describes " + std::to_string(expected) +
                     " bytes of voxel data but the compressed data holds only " +
                     std::to_string(produced) + " bytes; the file is truncated");
  if (more && !allowExtra)
    throw InputError(path + ": the compressed data holds more than the " +
                     std::to_string(expected) +
                     " bytes the header describes; the header's sizes or type are wrong");
}

std::int64_t parseInteger(const std::string& path, const std::string& what, const std::string& s,
                          std::int64_t lo, std::int64_t hi) {
  const std::vector<double> v = parseNumbers(path, what, s);
  if (v.empty())
    throw InputError(path + ": field '" + what + "' is empty; give a whole number");
  if (!(v[0] >= double(lo) && v[0] <= double(hi)) || v[0] != std::floor(v[0]))
    throw InputError(path + ": field '" + what + "' is '" + trim(s) +
                     "'; it must be a whole number from " + std::to_string(lo) + " to " +
                     std::to_string(hi));
  return static_cast<std::int64_t>(v[0]);
}

std::int64_t toDim(const std::string& path, const std::string& what, double v) {
  if (!(v >= 1 && v <= double(INT32_MAX)) || v != std::floor(v)) {
    std::ostringstream msg;
    msg << path << ": " << what << " is " << v
        << "; every size must be a whole number of voxels from 1 to " << INT32_MAX
        << "; fix the header's size field";
    throw InputError(msg.str());
  }
  return static_cast<std::int64_t>(v);
}

std::uint64_t fileSizeOf(const std::string& path) {
  std::error_code ec;
  const std::uintmax_t n = fs::file_size(path, ec);
  if (ec)
    throw InputError(path + ": cannot open the file (" + ec.message() +
                     "); check the path and its permissions");
  return n;
}

std::uint64_t maxInflatedSize(std::uint64_t packedBytes) { return packedBytes * 1040 + 4096; }

std::string describeSize(const std::array<int, 3>& dims, SampleType t) {
  const std::uint64_t bytes =
      std::uint64_t(dims[0]) * std::uint64_t(dims[1]) * std::uint64_t(dims[2]) * sampleSize(t);
  return "header says " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
         std::to_string(dims[2]) + " " + sampleTypeName(t) + " (" + std::to_string(bytes) +
         " bytes)";
}

std::string relativeTo(const std::string& headerPath, const std::string& file) {
  fs::path p(file);
  if (p.is_absolute()) return file;
  return (fs::path(headerPath).parent_path() / p).string();
}

std::string formatPattern(const std::string& path, const std::string& pattern, long index) {
  // Allow exactly one integer conversion (%d, %03d, %i ...) and nothing else.
  const std::size_t pos = pattern.find('%');
  if (pos == std::string::npos || pattern.find('%', pos + 1) != std::string::npos)
    throw InputError(path + ": data file pattern '" + pattern +
                     "' must contain exactly one %d conversion");
  std::size_t e = pos + 1;
  while (e < pattern.size() && (std::isdigit(static_cast<unsigned char>(pattern[e])))) ++e;
  if (e >= pattern.size() || (pattern[e] != 'd' && pattern[e] != 'i' && pattern[e] != 'u'))
    throw InputError(path + ": data file pattern '" + pattern + "' must use %d");
  char buf[64];
  const std::string spec = pattern.substr(pos, e - pos) + "ld";
  std::snprintf(buf, sizeof buf, spec.c_str(), index);
  return pattern.substr(0, pos) + buf + pattern.substr(e + 1);
}

bool hasDicomMarker(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  char buf[132];
  in.read(buf, sizeof buf);
  return in.gcount() == 132 && std::memcmp(buf + 128, "DICM", 4) == 0;
}

} // namespace incise::volumes::detail

namespace incise::volumes {

namespace {
bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
} // namespace

Volume readVolume(const std::string& pathOrSpec, const ReadOptions& options) {
  using namespace detail;
  if (isPhantomSpec(pathOrSpec)) return makePhantom(pathOrSpec, options);
  if (options.maxVoxels <= 0)
    throw InputError("--max-voxels must be positive (got " + std::to_string(options.maxVoxels) + ")");
  // "folder?series=UID" picks one DICOM series among several.
  const std::size_t q = pathOrSpec.find('?');
  if (q != std::string::npos && fs::is_directory(pathOrSpec.substr(0, q)))
    return readDicom(pathOrSpec, options);
  std::error_code ec;
  if (!fs::exists(pathOrSpec, ec))
    throw InputError(pathOrSpec + ": no such file or directory; check the path");
  if (fs::is_directory(pathOrSpec, ec)) return readDicom(pathOrSpec, options);
  const std::string name = lower(fs::path(pathOrSpec).filename().string());
  if (endsWith(name, ".nii") || endsWith(name, ".nii.gz")) return readNifti(pathOrSpec, options);
  if (endsWith(name, ".mha") || endsWith(name, ".mhd")) return readMetaImage(pathOrSpec, options);
  if (endsWith(name, ".nrrd") || endsWith(name, ".nhdr")) return readNrrd(pathOrSpec, options);
  if (endsWith(name, ".vdb")) return readVdb(pathOrSpec, options);
  if (endsWith(name, ".dcm") || hasDicomMarker(pathOrSpec)) return readDicom(pathOrSpec, options);
  throw InputError(pathOrSpec +
                   ": unknown volume format; use .nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr, "
                   ".vdb, a DICOM file or folder, or a phantom spec such as phantom:skin-pad");
}

} // namespace incise::volumes
