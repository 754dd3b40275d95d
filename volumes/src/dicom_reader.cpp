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
#include <filesystem>
#include <map>
#include <sstream>

#include "incise/base/error.h"
#include "incise/base/format.h"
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
  double position = 0; ///< along the slice normal, mm
};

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

/// Reads the header of one file (not its pixels). Returns false if it holds no image.
bool readHeader(const std::string& path, SliceHeader& h) {
  gdcm::Reader reader;
  reader.SetFileName(path.c_str());
  if (!reader.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010))) return false;
  gdcm::StringFilter sf;
  sf.SetFile(reader.GetFile());
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  if (!ds.FindDataElement(gdcm::Tag(0x0028, 0x0010))) return false; // no Rows: not an image
  h.path = path;
  h.series = trim(sf.ToString(gdcm::Tag(0x0020, 0x000e)));
  h.modality = trim(sf.ToString(gdcm::Tag(0x0008, 0x0060)));
  h.rows = std::atoi(sf.ToString(gdcm::Tag(0x0028, 0x0010)).c_str());
  h.cols = std::atoi(sf.ToString(gdcm::Tag(0x0028, 0x0011)).c_str());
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

/// True if the file ends before its (uncompressed) PixelData element does. GDCM pads a short
/// element silently, so the declared length is compared with the file size here.
bool pixelDataCutShort(const std::string& path) {
  std::vector<unsigned char> b;
  try {
    b = readFileBytes(path);
  } catch (const InputError&) {
    return false;
  }
  for (std::size_t i = b.size() >= 12 ? b.size() - 12 : 0; i-- > 132;) {
    const bool le = b[i] == 0xe0 && b[i + 1] == 0x7f && b[i + 2] == 0x10 && b[i + 3] == 0x00;
    const bool be = b[i] == 0x7f && b[i + 1] == 0xe0 && b[i + 2] == 0x00 && b[i + 3] == 0x10;
    if (!le && !be) continue;
    const bool explicitVr = std::isupper(b[i + 4]) && std::isupper(b[i + 5]);
    const std::size_t lenAt = explicitVr ? i + 8 : i + 4;
    std::uint32_t len = 0;
    for (int k = 0; k < 4; ++k)
      len |= std::uint32_t(b[lenAt + (le ? k : 3 - k)]) << (8 * k);
    if (len == 0xffffffffu) return false; // encapsulated: the codec reports damage
    return lenAt + 4 + std::size_t(len) > b.size();
  }
  return false;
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

} // namespace

Volume readDicom(const std::string& pathAndQuery, const ReadOptions& options) {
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
  const std::size_t nx = first.cols, ny = first.rows;
  return buildVolumeFromFunction(std::move(info), m, [&](int i, int j, int k) -> double {
    return voxels[(std::size_t(k) * ny + std::size_t(j)) * nx + std::size_t(i)];
  });
}

#endif

} // namespace incise::volumes::detail
