// DICOM reader through GDCM: a folder holding one or more series, or a single file.
//
// Slices are grouped by SeriesInstanceUID, ordered by their position along the slice normal
// (ImageOrientationPatient row x column, dotted with ImagePositionPatient) and rescaled to HU
// (or the modality's units) with RescaleSlope/RescaleIntercept. DICOM's patient frame is LPS;
// it is converted to the RAS world frame by negating x and y. The slice axis is the mean step
// between the first and last slice positions, so a gantry tilt is kept as a shear.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>

#include "incise/base/error.h"
#include "incise/base/format.h"
#include "isolate.h"
#include "raw_volume.h"

#ifdef INCISE_WITH_GDCM
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmPixelFormat.h>
#include <gdcmReader.h>
#include <gdcmStringFilter.h>
#include <gdcmTrace.h>
#endif

namespace fs = std::filesystem;

namespace incise::volumes::detail {

#ifndef INCISE_WITH_GDCM
Volume readDicom(const std::string& path, const ReadOptions&) {
  throw InputError(path + ": this build has no DICOM support (configure with "
                          "-DINCISE_WITH_GDCM=ON), or convert the series to NIfTI");
}
#else

namespace {

struct SliceHeader {
  std::string path;
  std::string series;
  std::string modality;
  std::array<double, 3> ipp{0, 0, 0};
  std::array<double, 6> iop{1, 0, 0, 0, 1, 0};
  bool hasIpp = false, hasIop = false;
  std::array<double, 2> pixelSpacing{1, 1}; ///< row spacing, column spacing (DICOM order)
  double sliceStep = 0;                     ///< SpacingBetweenSlices or SliceThickness
  int rows = 0, cols = 0;
  int frames = 1; ///< NumberOfFrames (multi-frame files)
  // The image pixel module, as the header states it (-1: absent).
  int samplesPerPixel = -1, bitsAllocated = -1, bitsStored = -1, highBit = -1;
  int pixelRepresentation = -1;
  std::string photometric;
  bool encapsulated = false; ///< compressed transfer syntax (JPEG, JPEG 2000, RLE, ...)
  bool jpeg2000 = false;     ///< JPEG 2000 (lossless or lossy)
  double position = 0; ///< along the slice normal, mm
};

/// "0028" for a tag's group or element, as DICOM writes them.
std::string fmtHex(std::uint16_t v) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04X", unsigned(v));
  return buf;
}

std::vector<double> dicomNumbers(const std::string& s) {
  std::vector<double> out;
  std::string tok;
  std::istringstream ss(s);
  while (std::getline(ss, tok, '\\')) {
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end != tok.c_str()) out.push_back(v);
  }
  return out;
}

void quietGdcm() {
  gdcm::Trace::SetWarning(false);
  gdcm::Trace::SetDebug(false);
  gdcm::Trace::SetError(false);
}

/// Walks the elements of @p path from the file meta group up to PixelData, checking that each
/// has a plausible VR and a length that fits in the file. GDCM spends seconds on (and then
/// asserts over) a file whose elements are shifted by a lost byte, so such a file is refused
/// here first. Sequences of undefined length are walked into; deflated data sets are left
/// to GDCM. Throws InputError naming the element where the structure breaks.
void checkElementStructure(const std::string& path) {
  const std::vector<unsigned char> b = readFileBytes(path);
  const std::size_t n = b.size();
  auto fail = [&](std::size_t at, const std::string& why) {
    throw InputError(path + ": the DICOM structure breaks at byte " + std::to_string(at) + " (" +
                     why + "); the file is damaged (a byte lost or changed): re-export it");
  };
  std::size_t at = 132;
  bool explicitVr = true, bigEndian = false, inMeta = true;
  std::string syntax;
  auto u16 = [&](std::size_t i, bool be) {
    return be ? std::uint16_t(b[i] << 8 | b[i + 1]) : std::uint16_t(b[i] | b[i + 1] << 8);
  };
  auto u32 = [&](std::size_t i, bool be) {
    return be ? std::uint32_t(u16(i, true)) << 16 | u16(i + 2, true)
              : std::uint32_t(u16(i, false)) | std::uint32_t(u16(i + 2, false)) << 16;
  };
  while (at + 8 <= n) {
    // The meta group is explicit VR little endian; the data set follows the transfer syntax.
    if (inMeta && u16(at, false) != 0x0002) {
      inMeta = false;
      if (syntax == "1.2.840.10008.1.2") explicitVr = false;
      else if (syntax == "1.2.840.10008.1.2.2") bigEndian = true;
      else if (syntax == "1.2.840.10008.1.2.1.99") return; // deflated
    }
    const bool be = bigEndian && !inMeta;
    const std::uint16_t group = u16(at, be), elem = u16(at + 2, be);
    if (group == 0xfffe) { // item and delimiters: tag and a 4-byte length, no VR
      const std::uint32_t len = u32(at + 4, be);
      if (elem != 0xe000 && elem != 0xe00d && elem != 0xe0dd) fail(at, "unknown item tag");
      at += 8;
      if (elem == 0xe000 && len != 0xffffffffu && len > n - at) fail(at, "item longer than the file");
      continue;
    }
    if (group == 0x7fe0 && elem == 0x0010) return; // pixel data: checked by checkPixelModule
    std::uint32_t len = 0;
    std::size_t value = 0;
    bool sequence = false;
    if (explicitVr || inMeta) {
      const char v0 = char(b[at + 4]), v1 = char(b[at + 5]);
      if (!std::isupper(static_cast<unsigned char>(v0)) || !std::isupper(static_cast<unsigned char>(v1)))
        fail(at, "no value representation for element (" + fmtHex(group) + "," + fmtHex(elem) + ")");
      const std::string vr{v0, v1};
      static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
      const bool longVr = std::any_of(std::begin(kLong), std::end(kLong), [&](const char* k) { return vr == k; });
      if (longVr) {
        if (at + 12 > n) fail(at, "the file ends inside an element header");
        len = u32(at + 8, be);
        value = at + 12;
      } else {
        len = u16(at + 6, be);
        value = at + 8;
      }
      sequence = vr == "SQ" || (vr == "UN" && len == 0xffffffffu);
    } else {
      len = u32(at + 4, be);
      value = at + 8;
      sequence = len == 0xffffffffu;
    }
    if (inMeta && group == 0x0002 && elem == 0x0010 && len <= n - value)
{
      syntax.assign(reinterpret_cast<const char*>(b.data() + value), len);
      while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' ')) syntax.pop_back();
    }
    if (sequence || (len == 0xffffffffu)) {
      at = value; // walk into the sequence's items
      continue;
    }
    if (len > n - value)
      fail(at, "element (" + fmtHex(group) + "," + fmtHex(elem) + ") declares " +
                   std::to_string(len) + " bytes but " + std::to_string(n - value) + " remain");
    at = value + len;
  }
}

/// Reads the header of one file (not its pixels). Returns false if it holds no image.
bool readHeader(const std::string& path, SliceHeader& h) {
  checkElementStructure(path);
  gdcm::Reader reader;
  reader.SetFileName(path.c_str());
  if (!reader.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010))) return false;
  gdcm::StringFilter sf;
  sf.SetFile(reader.GetFile());
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  if (!ds.FindDataElement(gdcm::Tag(0x0028, 0x0010))) return false; // no Rows: not an image
  h.path = path;
  h.series = validUtf8(trim(sf.ToString(gdcm::Tag(0x0020, 0x000e))));
  h.modality = validUtf8(trim(sf.ToString(gdcm::Tag(0x0008, 0x0060))));
  h.rows = std::atoi(sf.ToString(gdcm::Tag(0x0028, 0x0010)).c_str());
  h.cols = std::atoi(sf.ToString(gdcm::Tag(0x0028, 0x0011)).c_str());
  auto intTag = [&](std::uint16_t elem) {
    const gdcm::Tag t(0x0028, elem);
    if (!ds.FindDataElement(t) || ds.GetDataElement(t).IsEmpty()) return -1;
    const std::string v = trim(sf.ToString(t));
    return v.empty() ? -1 : std::atoi(v.c_str());
  };
  h.samplesPerPixel = intTag(0x0002);
  h.bitsAllocated = intTag(0x0100);
  h.bitsStored = intTag(0x0101);
  h.highBit = intTag(0x0102);
  h.pixelRepresentation = intTag(0x0103);
  h.photometric = validUtf8(trim(sf.ToString(gdcm::Tag(0x0028, 0x0004))));
  const gdcm::TransferSyntax& ts = reader.GetFile().GetHeader().GetDataSetTransferSyntax();
  h.encapsulated = ts.IsEncapsulated();
  h.jpeg2000 = ts == gdcm::TransferSyntax::JPEG2000Lossless || ts == gdcm::TransferSyntax::JPEG2000;
  const int nf = std::atoi(sf.ToString(gdcm::Tag(0x0028, 0x0008)).c_str());
  h.frames = nf > 1 ? nf : 1;
  auto ipp = dicomNumbers(sf.ToString(gdcm::Tag(0x0020, 0x0032)));
  if (ipp.size() == 3) {
    h.hasIpp = true;
    std::copy(ipp.begin(), ipp.end(), h.ipp.begin());
  }
  auto iop = dicomNumbers(sf.ToString(gdcm::Tag(0x0020, 0x0037)));
  if (iop.size() == 6) {
    h.hasIop = true;
    std::copy(iop.begin(), iop.end(), h.iop.begin());
  }
  auto ps = dicomNumbers(sf.ToString(gdcm::Tag(0x0028, 0x0030)));
  if (ps.size() == 2) h.pixelSpacing = {ps[0], ps[1]};
  auto sbs = dicomNumbers(sf.ToString(gdcm::Tag(0x0018, 0x0088)));
  auto st = dicomNumbers(sf.ToString(gdcm::Tag(0x0018, 0x0050)));
  h.sliceStep = !sbs.empty() && sbs[0] > 0 ? sbs[0] : !st.empty() && st[0] > 0 ? st[0] : 0;
  return true;
}

/// Where the PixelData element's value starts and how long the file says it is
/// (0xffffffff: encapsulated, of undefined length). Searched from the end of the file.
struct PixelDataElement {
  std::size_t valueAt = 0;
  std::uint32_t length = 0;
};
std::optional<PixelDataElement> findPixelData(const std::vector<unsigned char>& b) {
  for (std::size_t i = b.size() >= 12 ? b.size() - 12 : 0; i-- > 132;) {
    const bool le = b[i] == 0xe0 && b[i + 1] == 0x7f && b[i + 2] == 0x10 && b[i + 3] == 0x00;
    const bool be = b[i] == 0x7f && b[i + 1] == 0xe0 && b[i + 2] == 0x00 && b[i + 3] == 0x10;
    if (!le && !be) continue;
    const bool explicitVr = std::isupper(b[i + 4]) && std::isupper(b[i + 5]);
    const std::size_t lenAt = explicitVr ? i + 8 : i + 4;
    std::uint32_t len = 0;
    for (int k = 0; k < 4; ++k) len |= std::uint32_t(b[lenAt + (le ? k : 3 - k)]) << (8 * k);
    return PixelDataElement{lenAt + 4, len};
  }
  return std::nullopt;
}

/// True if the file ends before its (uncompressed) PixelData element does. GDCM pads a short
/// element silently, so the declared length is compared with the file size here.
bool pixelDataCutShort(const std::string& path) {
  std::vector<unsigned char> b;
  try {
    b = readFileBytes(path);
  } catch (const InputError&) {
    return false;
  }
  const std::optional<PixelDataElement> e = findPixelData(b);
  if (!e || e->length == 0xffffffffu) return false; // encapsulated: the codec reports damage
  return e->valueAt + std::size_t(e->length) > b.size();
}

/// Length of the PixelData element as the file declares it, or -1 when it cannot be found
/// (0xffffffff: encapsulated, of undefined length).
std::int64_t pixelDataLength(const std::vector<unsigned char>& b) {
  const std::optional<PixelDataElement> e = findPixelData(b);
  return e ? std::int64_t(e->length) : -1;
}

/// Checks the image pixel module against what this reader (and GDCM's decoders, which
/// assert rather than fail on impossible values) can handle, before any pixel is decoded.
/// Throws InputError naming the file, the field and the fix.
void checkPixelModule(const SliceHeader& h) {
  const std::string& p = h.path;
  if (h.rows < 1 || h.rows > 65535 || h.cols < 1 || h.cols > 65535)
    throw InputError(p + ": Rows x Columns (0028,0010/0011) is " + std::to_string(h.rows) + "x" +
                     std::to_string(h.cols) + "; each must be 1..65535; the header is corrupt");
  if (h.samplesPerPixel != 1 && h.samplesPerPixel != -1)
    throw InputError(p + ": SamplesPerPixel (0028,0002) is " + std::to_string(h.samplesPerPixel) +
                     "; only greyscale images (1 sample per pixel) are supported; convert "
                     "colour images to greyscale");
  if (h.bitsAllocated != 8 && h.bitsAllocated != 16 && h.bitsAllocated != 32 &&
      h.bitsAllocated != 64)
    throw InputError(p + ": BitsAllocated (0028,0100) is " + std::to_string(h.bitsAllocated) +
                     "; it must be 8, 16, 32 or 64 (1-bit and packed 12-bit images are not "
                     "supported); the header is corrupt or the image is not a greyscale scan");
  if (h.bitsStored < 1 || h.bitsStored > h.bitsAllocated)
    throw InputError(p + ": BitsStored (0028,0101) is " + std::to_string(h.bitsStored) +
                     " with BitsAllocated " + std::to_string(h.bitsAllocated) +
                     "; it must be 1..BitsAllocated; the header is corrupt");
  if (h.highBit != -1 && (h.highBit + 1 < h.bitsStored || h.highBit >= h.bitsAllocated))
    throw InputError(p + ": HighBit (0028,0102) is " + std::to_string(h.highBit) +
                     " with BitsStored " + std::to_string(h.bitsStored) + " and BitsAllocated " +
                     std::to_string(h.bitsAllocated) +
                     "; it must be BitsStored - 1; the header is corrupt");
  if (h.pixelRepresentation != -1 && h.pixelRepresentation != 0 && h.pixelRepresentation != 1)
    throw InputError(p + ": PixelRepresentation (0028,0103) is " +
                     std::to_string(h.pixelRepresentation) + "; it must be 0 or 1");
  if (h.photometric != "MONOCHROME1" && h.photometric != "MONOCHROME2")
    throw InputError(p + ": PhotometricInterpretation (0028,0004) is '" + h.photometric +
                     "'; only MONOCHROME1 and MONOCHROME2 (greyscale) images are supported");
  if (h.encapsulated && !h.jpeg2000) return; // the other codecs check their own sizes
  std::vector<unsigned char> b;
  try {
    b = readFileBytes(p);
  } catch (const InputError&) {
    return; // unreadable: GDCM reports it
  }
  if (h.jpeg2000) {
    // OpenJPEG writes past its buffer when the codestream's size disagrees with Rows and
    // Columns, so the SIZ marker segment (after SOC, FF4F FF51) is compared first:
    // Lsiz Rsiz Xsiz Ysiz XOsiz YOsiz (then tiles), Csiz at byte 38 from the FF51 marker.
    auto be32 = [&](std::size_t at) {
      return std::uint32_t(b[at]) << 24 | std::uint32_t(b[at + 1]) << 16 |
             std::uint32_t(b[at + 2]) << 8 | std::uint32_t(b[at + 3]);
    };
    for (std::size_t i = 132; i + 42 < b.size(); ++i) {
      if (!(b[i] == 0xff && b[i + 1] == 0x4f && b[i + 2] == 0xff && b[i + 3] == 0x51)) continue;
      const std::size_t siz = i + 2;
      const std::int64_t w = std::int64_t(be32(siz + 6)) - std::int64_t(be32(siz + 14));
      const std::int64_t hgt = std::int64_t(be32(siz + 10)) - std::int64_t(be32(siz + 18));
      const int comps = int(b[siz + 38]) << 8 | b[siz + 39];
      if (w != h.cols || hgt != h.rows || comps != 1)
        throw InputError(p + ": the JPEG 2000 stream is " + std::to_string(w) + "x" +
                         std::to_string(hgt) + " with " + std::to_string(comps) +
                         " components but the header's Columns x Rows (0028,0011/0010) is " +
                         std::to_string(h.cols) + "x" + std::to_string(h.rows) +
                         " greyscale; the header or the pixel data is corrupt");
      break; // the first frame's codestream; later frames share the header's size
    }
    return;
  }
  const std::int64_t len = pixelDataLength(b);
  const std::uint64_t need = std::uint64_t(h.rows) * std::uint64_t(h.cols) *
                             std::uint64_t(h.frames) * std::uint64_t(h.bitsAllocated / 8);
  if (len < 0 || len == 0xffffffffLL) return;
  if (std::uint64_t(len) < need)
    throw InputError(p + ": the PixelData element holds " + std::to_string(len) +
                     " bytes but Rows x Columns x frames x BitsAllocated (" +
                     std::to_string(h.cols) + "x" + std::to_string(h.rows) + "x" +
                     std::to_string(h.frames) + "x" + std::to_string(h.bitsAllocated) +
                     " bits) needs " + std::to_string(need) +
                     "; Rows, Columns or BitsAllocated is wrong, or the file is truncated");
}

/// Decodes one file's pixels into @p out (cols*rows*frames floats, rescaled).
/// @return the on-disk sample type name
std::string decodeSlice(const std::string& path, std::size_t expected, float* out,
                        std::array<unsigned, 3>* dimsOut = nullptr) {
  gdcm::ImageReader reader;
  reader.SetFileName(path.c_str());
  if (!reader.Read())
    throw InputError(path + ": GDCM cannot read the image (the file is truncated or "
                            "corrupt, or its transfer syntax is unsupported)");
  const gdcm::Image& image = reader.GetImage();
  const gdcm::PixelFormat& pf = image.GetPixelFormat();
  if (pf.GetSamplesPerPixel() != 1)
    throw InputError(path + ": colour (" + std::to_string(pf.GetSamplesPerPixel()) +
                     " samples per pixel) images are not supported; only greyscale");
  std::array<unsigned, 3> d{image.GetDimension(0), image.GetDimension(1),
                            image.GetNumberOfDimensions() > 2 ? image.GetDimension(2) : 1u};
  if (dimsOut) *dimsOut = d;
  const std::size_t n = std::size_t(d[0]) * d[1] * d[2];
  if (expected != 0 && n != expected)
    throw InputError(path + ": the image is " + std::to_string(d[0]) + "x" +
                     std::to_string(d[1]) + " but the other slices of the series are not");
  if (!out) return "";
  std::vector<char> buf(image.GetBufferLength());
  // Uncompressed pixel data shorter than the image: GDCM would pad it silently.
  if (const gdcm::ByteValue* bv = image.GetDataElement().GetByteValue())
    if (bv->GetLength() < buf.size() || pixelDataCutShort(path))
      throw InputError(path + ": the pixel data element is cut short (the file holds fewer "
                       "bytes than its " + std::to_string(bv->GetLength()) + "-byte length) and a " + std::to_string(d[0]) + "x" + std::to_string(d[1]) +
                       "x" + std::to_string(d[2]) + " image needs " + std::to_string(buf.size()) +
                       "; the file is truncated");
  if (!image.GetBuffer(buf.data()))
    throw InputError(path + ": GDCM cannot decode the pixel data (the file is truncated or "
                            "corrupt)");
  const double slope = image.GetSlope() != 0 ? image.GetSlope() : 1.0;
  const double inter = image.GetIntercept();
  std::string type;
  auto convert = [&](auto tag) {
    using T = decltype(tag);
    if (buf.size() < n * sizeof(T))
      throw InputError(path + ": the pixel data holds " + std::to_string(buf.size()) +
                       " bytes but the image needs " + std::to_string(n * sizeof(T)) +
                       "; the file is truncated");
    const T* p = reinterpret_cast<const T*>(buf.data());
    for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<float>(p[i] * slope + inter);
  };
  switch (pf.GetScalarType()) {
  case gdcm::PixelFormat::UINT8: convert(std::uint8_t{}); type = "uint8"; break;
  case gdcm::PixelFormat::INT8: convert(std::int8_t{}); type = "int8"; break;
  case gdcm::PixelFormat::UINT16: convert(std::uint16_t{}); type = "uint16"; break;
  case gdcm::PixelFormat::INT16: convert(std::int16_t{}); type = "int16"; break;
  case gdcm::PixelFormat::UINT32: convert(std::uint32_t{}); type = "uint32"; break;
  case gdcm::PixelFormat::INT32: convert(std::int32_t{}); type = "int32"; break;
  case gdcm::PixelFormat::FLOAT32: convert(float{}); type = "float32"; break;
  case gdcm::PixelFormat::FLOAT64: convert(double{}); type = "float64"; break;
  default:
    throw InputError(path + ": pixel type " + std::string(pf.GetScalarTypeAsString()) +
                     " is not supported");
  }
  if (image.GetPhotometricInterpretation() == gdcm::PhotometricInterpretation::MONOCHROME1)
    for (std::size_t i = 0; i < n; ++i) out[i] = -out[i]; // MONOCHROME1: bright means low
  return type;
}

/// A spacing or slice position (mm) as error messages and warnings quote it: four significant
/// digits, enough to tell slices apart and short enough to read.
std::string fmtMm(double v) { return fmt(v, 4); }

/// What the GDCM side of the reader produces: the geometry and the rescaled voxels, i fastest.
struct DicomPixels {
  VolumeInfo info;                  ///< source, format, modality, units, dataType, warnings
  std::array<double, 16> m{};       ///< index -> world (RAS) mm
  std::vector<float> voxels;        ///< dims product values
};

std::string serialise(const DicomPixels& px) {
  ByteWriter w;
  for (const std::string* s : {&px.info.source, &px.info.format, &px.info.modality,
                               &px.info.units, &px.info.dataType})
    w.str(*s);
  w.pod<std::uint64_t>(px.info.warnings.size());
  for (const std::string& s : px.info.warnings) w.str(s);
  w.pod(px.info.dims);
  w.pod(px.m);
  w.pod<std::uint64_t>(px.voxels.size());
  w.raw(px.voxels.data(), px.voxels.size() * sizeof(float));
  return std::move(w.out);
}

DicomPixels deserialise(const std::string& bytes) {
  ByteReader r{bytes};
  DicomPixels px;
  for (std::string* s : {&px.info.source, &px.info.format, &px.info.modality, &px.info.units,
                         &px.info.dataType})
    *s = r.str();
  const auto nw = r.pod<std::uint64_t>();
  for (std::uint64_t i = 0; i < nw; ++i) px.info.warnings.push_back(r.str());
  px.info.dims = r.pod<std::array<int, 3>>();
  px.m = r.pod<std::array<double, 16>>();
  const auto n = r.pod<std::uint64_t>();
  r.need(n * sizeof(float));
  px.voxels.resize(n);
  r.raw(px.voxels.data(), n * sizeof(float));
  return px;
}

DicomPixels decodeDicom(const std::string& pathAndQuery, const ReadOptions& options) {
  quietGdcm();
  std::string path = pathAndQuery, wantSeries;
  if (const std::size_t q = pathAndQuery.find('?'); q != std::string::npos) {
    path = pathAndQuery.substr(0, q);
    const std::string query = pathAndQuery.substr(q + 1);
    if (query.compare(0, 7, "series=") != 0)
      throw InputError(pathAndQuery + ": unknown query '" + query +
                       "'; the only key for a DICOM folder is series=UID");
    wantSeries = query.substr(7);
  }
  VolumeInfo info;
  info.source = pathAndQuery;
  info.format = "dicom";

  std::vector<SliceHeader> slices;
  if (fs::is_directory(path)) {
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(path))
      if (e.is_regular_file()) files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    for (const std::string& f : files) {
      if (!hasDicomMarker(f)) continue; // SOURCE.txt and the like: never handed to GDCM
      SliceHeader h;
      if (readHeader(f, h)) slices.push_back(h);
    }
    if (slices.empty())
      throw InputError(path + ": the folder holds no DICOM images (no file with the DICM "
                              "marker and pixel data); point at a folder of .dcm slices");
  } else {
    if (!hasDicomMarker(path))
      throw InputError(path + ": not a DICOM file (no 'DICM' marker at byte 128)");
    SliceHeader h;
    if (!readHeader(path, h))
      throw InputError(path + ": the DICOM file holds no image (or its header is truncated)");
    slices.push_back(h);
  }

  // Group by series; take the requested one or the largest.
  std::map<std::string, std::vector<SliceHeader>> bySeries;
  for (auto& s : slices) bySeries[s.series].push_back(s);
  std::string chosen;
  if (!wantSeries.empty()) {
    if (!bySeries.count(wantSeries)) {
      std::string known;
      for (auto& [uid, v] : bySeries) known += " " + uid + " (" + std::to_string(v.size()) + " files)";
      throw InputError(path + ": no series " + wantSeries + "; the folder holds:" + known);
    }
    chosen = wantSeries;
  } else {
    std::size_t best = 0;
    for (auto& [uid, v] : bySeries)
      if (v.size() > best) {
        best = v.size();
        chosen = uid;
      }
    if (bySeries.size() > 1) {
      std::string others;
      for (auto& [uid, v] : bySeries)
        if (uid != chosen) others += " " + uid + " (" + std::to_string(v.size()) + " files)";
      info.warnings.push_back("the folder holds " + std::to_string(bySeries.size()) +
                              " series; read the largest, " + chosen +
                              "; the others are:" + others + " (pick one with " + path +
                              "?series=UID)");
    }
  }
  std::vector<SliceHeader> s = bySeries[chosen];
  const SliceHeader& first = s.front();
  info.modality = first.modality;

  // Orientation must be shared by every slice.
  for (const auto& h : s) {
    double d = 0;
    for (int k = 0; k < 6; ++k) d = std::max(d, std::fabs(h.iop[k] - first.iop[k]));
    if (d > 1e-3)
      throw InputError(path + ": slices have different orientations (" + fs::path(first.path).filename().string() +
                       " and " + fs::path(h.path).filename().string() +
                       "); the series mixes stacks, read one stack per folder");
    if (h.rows != first.rows || h.cols != first.cols)
      throw InputError(path + ": slices have different sizes (" + fs::path(first.path).filename().string() +
                       " is " + std::to_string(first.cols) + "x" + std::to_string(first.rows) +
                       ", " + fs::path(h.path).filename().string() + " is " +
                       std::to_string(h.cols) + "x" + std::to_string(h.rows) + ")");
  }
  const double* r = first.iop.data();
  const double* c = first.iop.data() + 3;
  const double n[3] = {r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]};
  const double nlen = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (!(nlen > 1e-3))
    throw InputError(first.path + ": ImageOrientationPatient is singular (row and column "
                                  "directions are parallel or zero)");
  if (s.size() > 1) {
    for (auto& h : s) {
      if (!h.hasIpp)
        throw InputError(h.path + ": no ImagePositionPatient; cannot order the slices of the series");
      h.position = (n[0] * h.ipp[0] + n[1] * h.ipp[1] + n[2] * h.ipp[2]) / nlen;
    }
    std::stable_sort(s.begin(), s.end(),
                     [](const SliceHeader& a, const SliceHeader& b) { return a.position < b.position; });
  }
  for (int a = 0; a < 2; ++a)
    if (!std::isfinite(first.pixelSpacing[a]) || first.pixelSpacing[a] <= 0)
      throw InputError(first.path + ": PixelSpacing is " + fmtMm(first.pixelSpacing[0]) + "\\" +
                       fmtMm(first.pixelSpacing[1]) + "; it must be positive (mm)");

  // Slice spacing: a jump means a missing file, small variations only a warning.
  if (s.size() > 2) {
    std::vector<double> steps;
    for (std::size_t i = 0; i + 1 < s.size(); ++i) steps.push_back(s[i + 1].position - s[i].position);
    std::vector<double> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (std::size_t i = 0; i < steps.size(); ++i) {
      if (steps[i] < 1e-3)
        throw InputError(path + ": " + fs::path(s[i].path).filename().string() + " and " +
                         fs::path(s[i + 1].path).filename().string() +
                         " lie at the same position (" + fmtMm(s[i].position) +
                         " mm); the folder holds a duplicate slice or two stacks");
      if (steps[i] > 1.5 * median)
        throw InputError(path + ": gap of " + fmtMm(steps[i]) + " mm between " +
                         fs::path(s[i].path).filename().string() + " (" + fmtMm(s[i].position) +
                         " mm) and " + fs::path(s[i + 1].path).filename().string() + " (" +
                         fmtMm(s[i + 1].position) + " mm) where the other slices are " +
                         fmtMm(median) + " mm apart; a slice is missing, add it to the folder");
    }
    double worst = 0;
    for (double d : steps) worst = std::max(worst, std::fabs(d - median));
    if (worst > 0.01 * median && worst > 1e-3)
      info.warnings.push_back("slice spacing is uneven (steps differ from the median " +
                              fmtMm(median) + " mm by up to " + fmtMm(worst) +
                              " mm); the mean step is used");
  }

  for (const auto& h : s) checkPixelModule(h);
  const std::size_t sliceVoxels = std::size_t(first.rows) * std::size_t(first.cols);
  const std::int64_t frames = s.size() == 1 ? first.frames : 1;
  checkDims(path, {first.cols, first.rows, std::int64_t(s.size()) * frames}, options);
  info.dims = {first.cols, first.rows, int(s.size() * frames)};
  std::vector<float> voxels(sliceVoxels * s.size() * frames);
  std::string type;
  for (std::size_t k = 0; k < s.size(); ++k)
    type = decodeSlice(s[k].path, sliceVoxels * frames, voxels.data() + k * sliceVoxels * frames);
  info.dataType = type;

  // Geometry in LPS, then RAS.
  std::array<double, 16> m{};
  double kAxis[3];
  if (s.size() > 1) {
    for (int a = 0; a < 3; ++a) kAxis[a] = (s.back().ipp[a] - s.front().ipp[a]) / double(s.size() - 1);
  } else {
    const double step = first.sliceStep > 0 ? first.sliceStep : 1.0;
    for (int a = 0; a < 3; ++a) kAxis[a] = n[a] / nlen * step;
  }
  for (int a = 0; a < 3; ++a) {
    m[a * 4 + 0] = r[a] * first.pixelSpacing[1];
    m[a * 4 + 1] = c[a] * first.pixelSpacing[0];
    m[a * 4 + 2] = kAxis[a];
    m[a * 4 + 3] = s.front().ipp[a];
  }
  m[15] = 1;
  lpsToRas(m);
  if (info.modality == "CT") info.units = "HU";
  DicomPixels px;
  px.info = std::move(info);
  px.m = m;
  px.voxels = std::move(voxels);
  return px;
}

} // namespace

Volume readDicom(const std::string& pathAndQuery, const ReadOptions& options) {
  // GDCM asserts (abort) or corrupts the heap on some malformed files even after the checks
  // of checkPixelModule, so by default it runs in a child process.
  DicomPixels px =
      options.isolateDecoders
          ? deserialise(runIsolated(pathAndQuery, "GDCM",
                                    [&] { return serialise(decodeDicom(pathAndQuery, options)); },
                                    options.decoderTimeoutSeconds))
          : decodeDicom(pathAndQuery, options);
  const std::size_t nx = std::size_t(px.info.dims[0]), ny = std::size_t(px.info.dims[1]);
  if (px.voxels.size() != nx * ny * std::size_t(px.info.dims[2]))
    throw std::runtime_error(pathAndQuery + ": DICOM decode returned " +
                             std::to_string(px.voxels.size()) + " voxels for " +
                             std::to_string(px.info.dims[0]) + "x" + std::to_string(px.info.dims[1]) +
                             "x" + std::to_string(px.info.dims[2]));
  const std::vector<float>& voxels = px.voxels;
  return buildVolumeFromFunction(std::move(px.info), px.m, [&](int i, int j, int k) -> double {
    return voxels[(std::size_t(k) * ny + std::size_t(j)) * nx + std::size_t(i)];
  });
}

#endif

} // namespace incise::volumes::detail
