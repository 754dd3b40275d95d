// NIfTI-1 reader (.nii and .nii.gz through zlib's gz* functions, which also read plain files).
//
// World frame: NIfTI's own RAS+ "scanner" frame, unchanged. Geometry comes from the sform when
// sform_code > 0, else the qform when qform_code > 0, else pixdim alone (NIfTI method 1).
#include <cmath>
#include <cstring>
#include <memory>

#include <zlib.h>

#include "incise/base/error.h"
#include "raw_volume.h"

namespace incise::volumes::detail {

namespace {

struct GzCloser {
  void operator()(gzFile_s* f) const { gzclose(f); }
};

/// Reads up to @p n bytes; returns how many arrived (throws on a corrupt stream).
std::size_t gzReadAll(const std::string& path, gzFile f, unsigned char* out, std::size_t n) {
  std::size_t got = 0;
  while (got < n) {
    const unsigned chunk = static_cast<unsigned>(std::min<std::size_t>(n - got, 1u << 30));
    const int r = gzread(f, out + got, chunk);
    if (r < 0) {
      int err = 0;
      const char* msg = gzerror(f, &err);
      // A gzip stream cut short reports Z_BUF_ERROR: that is truncation, reported by the caller.
      if (err == Z_BUF_ERROR) break;
      throw InputError(path + ": the compressed data is corrupt (zlib: " + msg + ")");
    }
    if (r == 0) break;
    got += static_cast<std::size_t>(r);
  }
  return got;
}

struct Reader {
  const unsigned char* h;
  bool swap;
  template <class T> T get(int offset) const {
    unsigned char b[sizeof(T)];
    for (std::size_t i = 0; i < sizeof(T); ++i) b[i] = h[offset + (swap ? sizeof(T) - 1 - i : i)];
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
};

std::array<double, 16> qformMatrix(const std::string& path, const Reader& r,
                                   const std::array<double, 3>& pix, double qfac) {
  double b = r.get<float>(256), c = r.get<float>(260), d = r.get<float>(264);
  const double bcd = b * b + c * c + d * d;
  // (b, c, d) is the vector part of a unit quaternion: its squared length is at most 1. A
  // little over 1 is float round-off (nifti1_io then normalises it and takes a = 0); much
  // more is a corrupt header that would scale the axes by the excess.
  if (!std::isfinite(bcd) || bcd > 1.0 + 1e-4)
    throw InputError(path + ": the qform quaternion (quatern_b, c, d) = (" + std::to_string(b) +
                     ", " + std::to_string(c) + ", " + std::to_string(d) +
                     ") has b^2+c^2+d^2 > 1, so it is not a rotation; fix the qform or set "
                     "qform_code to 0");
  double a = 1.0 - bcd;
  if (a < 1e-7) {
    const double n = 1.0 / std::sqrt(bcd);
    b *= n;
    c *= n;
    d *= n;
    a = 0.0;
  } else {
    a = std::sqrt(a);
  }
  const double R[9] = {a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c),
                       2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b),
                       2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b};
  const double s[3] = {pix[0], pix[1], pix[2] * qfac};
  std::array<double, 16> m{};
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) m[row * 4 + col] = R[row * 3 + col] * s[col];
  m[3] = r.get<float>(268);
  m[7] = r.get<float>(272);
  m[11] = r.get<float>(276);
  m[15] = 1;
  return m;
}

} // namespace

Volume readNifti(const std::string& path, const ReadOptions& options) {
  std::unique_ptr<gzFile_s, GzCloser> f(gzopen(path.c_str(), "rb"));
  if (!f) throw InputError(path + ": cannot open the file; check the path and its permissions");
  gzbuffer(f.get(), 1 << 17);
  unsigned char hdr[348];
  const std::size_t got = gzReadAll(path, f.get(), hdr, sizeof hdr);
  if (got < 4)
    throw InputError(path + ": the file holds " + std::to_string(got) +
                     " bytes, too few for a NIfTI header (348 bytes); the file is truncated");
  // sizeof_hdr is 348 in the file's byte order: it tells us the byte order.
  Reader r{hdr, false};
  if (r.get<std::int32_t>(0) != 348) {
    r.swap = true;
    if (r.get<std::int32_t>(0) != 348) {
      Reader le{hdr, false}, be{hdr, true};
      if (le.get<std::int32_t>(0) == 540 || be.get<std::int32_t>(0) == 540)
        throw InputError(path + ": NIfTI-2 files are not supported; convert to NIfTI-1 (for "
                                "example with nibabel or c3d)");
      throw InputError(path + ": not a NIfTI-1 file (sizeof_hdr is not 348); check the file");
    }
  }
  if (got < sizeof hdr)
    throw InputError(path + ": the file holds " + std::to_string(got) +
                     " bytes, fewer than the 348-byte NIfTI header; the file is truncated");
  if (std::memcmp(hdr + 344, "n+1", 4) != 0)
    throw InputError(path + ": magic is not 'n+1'; only single-file NIfTI-1 (.nii) is "
                            "supported, not .hdr/.img pairs");

  RawVolume raw;
  raw.info.source = path;
  raw.info.format = "nifti";
  raw.swapBytes = r.swap;
  const int ndim = r.get<std::int16_t>(40);
  if (ndim < 1 || ndim > 7)
    throw InputError(path + ": dim[0] is " + std::to_string(ndim) + ", must be 1..7");
  std::array<std::int64_t, 3> dims{1, 1, 1};
  for (int a = 0; a < 3 && a < ndim; ++a) dims[a] = r.get<std::int16_t>(42 + 2 * a);
  bool multiVolume = false;
  for (int a = 3; a < ndim; ++a) {
    const int n = r.get<std::int16_t>(42 + 2 * a);
    if (n > 1) {
      multiVolume = true;
      raw.info.warnings.push_back("the file holds " + std::to_string(ndim) +
                                  "-D data; only the first 3-D volume is read");
      break;
    }
  }
  checkDims(path, dims, options);
  raw.dims = {int(dims[0]), int(dims[1]), int(dims[2])};

  const int datatype = r.get<std::int16_t>(70);
  switch (datatype) {
  case 2: raw.type = SampleType::u8; break;
  case 4: raw.type = SampleType::i16; break;
  case 8: raw.type = SampleType::i32; break;
  case 16: raw.type = SampleType::f32; break;
  case 64: raw.type = SampleType::f64; break;
  case 256: raw.type = SampleType::i8; break;
  case 512: raw.type = SampleType::u16; break;
  case 768: raw.type = SampleType::u32; break;
  default:
    throw InputError(path + ": NIfTI datatype " + std::to_string(datatype) +
                     " is not supported; use uint8, int8, int16, uint16, int32, uint32, "
                     "float32 or float64 (convert RGB or complex data to scalars first)");
  }

  // Spatial unit: xyzt_units bits 0-2 (1 m, 2 mm, 3 um; 0 unknown, taken as mm).
  const int units = hdr[123] & 7;
  const double toMm = units == 1 ? 1000.0 : units == 3 ? 0.001 : 1.0;

  std::array<double, 3> pix{};
  for (int a = 0; a < 3; ++a) pix[a] = r.get<float>(80 + 4 * a);
  auto checkPixdim = [&] {
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(pix[a]) || pix[a] <= 0)
        throw InputError(path + ": pixdim[" + std::to_string(a + 1) + "] is " +
                         std::to_string(pix[a]) +
                         "; voxel spacing must be a positive number of mm");
  };
  const int qcode = r.get<std::int16_t>(252), scode = r.get<std::int16_t>(254);
  double qfac = r.get<float>(76);
  qfac = qfac < 0 ? -1.0 : 1.0;
  std::array<double, 16> m{};
  std::array<double, 16> q{};
  if (qcode > 0) {
    checkPixdim();
    q = qformMatrix(path, r, pix, qfac);
  }
  if (scode > 0) {
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 4; ++col) m[row * 4 + col] = r.get<float>(280 + 16 * row + 4 * col);
    m[15] = 1;
    if (qcode > 0) {
      double diff = 0;
      for (int k = 0; k < 12; ++k) diff = std::max(diff, std::fabs(m[k] - q[k]));
      if (diff > 1e-3)
        raw.info.warnings.push_back("qform and sform disagree (largest difference " +
                                    std::to_string(diff) + " mm); the sform is used");
    }
  } else if (qcode > 0) {
    m = q;
  } else {
    checkPixdim();
    m = {pix[0], 0, 0, 0, 0, pix[1], 0, 0, 0, 0, pix[2], 0, 0, 0, 0, 1};
    raw.info.warnings.push_back("neither qform nor sform is set; the volume is axis-aligned "
                                "at the origin with pixdim spacing");
  }
  for (int k = 0; k < 12; ++k) m[k] *= toMm;
  raw.indexToWorld = m;

  const double slope = r.get<float>(112), inter = r.get<float>(116);
  if (slope != 0 && std::isfinite(slope)) {
    raw.slope = slope;
    raw.intercept = std::isfinite(inter) ? inter : 0.0;
  }

  // Voxel data from vox_offset (at least 352: the header plus the 4-byte extension flag).
  // Every size is checked against the file before anything is allocated: exactly for a
  // plain file, and against zlib's largest compression ratio for a gzip file, whose data
  // buffer then grows as the stream delivers it.
  const double voxOffset = r.get<float>(108);
  if (!std::isfinite(voxOffset) || voxOffset < 348)
    throw InputError(path + ": vox_offset is " + std::to_string(voxOffset) +
                     "; it must be at least 348");
  const std::uint64_t fileBytes = fileSizeOf(path);
  const bool gzipped = gzdirect(f.get()) == 0;
  const std::uint64_t limit = gzipped ? maxInflatedSize(fileBytes) : fileBytes;
  const std::uint64_t expected =
      std::uint64_t(dims[0]) * std::uint64_t(dims[1]) * std::uint64_t(dims[2]) *
      std::uint64_t(sampleSize(raw.type));
  if (voxOffset > double(limit))
    throw InputError(path + ": vox_offset is " + std::to_string(voxOffset) + " but the file " +
                     (gzipped ? "cannot inflate to more than " + std::to_string(limit)
                              : "holds " + std::to_string(fileBytes)) +
                     " bytes; fix vox_offset (usually 352)");
  const std::uint64_t offset = static_cast<std::uint64_t>(voxOffset);
  if (offset + expected > limit)
    throw InputError(path + ": " + describeSize(raw.dims, raw.type) + " from vox_offset " +
                     std::to_string(offset) + ", but the file " +
                     (gzipped ? "(gzip, " + std::to_string(fileBytes) +
                                    " bytes) cannot inflate to that much"
                              : "holds " + std::to_string(fileBytes) + " bytes, " +
                                    std::to_string(fileBytes > offset ? fileBytes - offset : 0) +
                                    " bytes after vox_offset") +
                     "; the header's dim or datatype is wrong, or the file is truncated");
  {
    unsigned char skip[1 << 16];
    std::uint64_t left = offset - sizeof hdr;
    while (left > 0) {
      const std::size_t n = std::size_t(std::min<std::uint64_t>(left, sizeof skip));
      if (gzReadAll(path, f.get(), skip, n) < n)
        throw InputError(path + ": the file ends before vox_offset " + std::to_string(offset) +
                         "; the file is truncated");
      left -= n;
    }
  }
  // A plain file was checked to hold the data; a gzip stream may still end early, so its
  // buffer grows by kGrowChunk as the bytes arrive.
  std::size_t data = 0;
  while (data < expected) {
    const std::size_t want = gzipped ? std::size_t(std::min<std::uint64_t>(expected, data + kGrowChunk))
                                     : std::size_t(expected);
    raw.bytes.resize(want);
    const std::size_t n = gzReadAll(path, f.get(), raw.bytes.data() + data, want - data);
    data += n;
    if (data < want) break;
  }
  if (data < expected)
    throw InputError(path + ": " + describeSize(raw.dims, raw.type) + " but the file holds " +
                     std::to_string(data) + " bytes after the " + std::to_string(offset) +
                     "-byte header; the file is truncated");
  unsigned char extra[16];
  if (!multiVolume && gzReadAll(path, f.get(), extra, sizeof extra) > 0)
    raw.info.warnings.push_back("the file holds more data than the header describes; only the "
                                "first volume's bytes were read");
  return buildVolume(std::move(raw));
}

} // namespace incise::volumes::detail
