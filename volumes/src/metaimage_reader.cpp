// MetaImage reader (.mha with the data attached, .mhd with a detached data file).
//
// MetaImage geometry is LPS (the ITK convention); it is converted to the RAS world frame by
// negating x and y. TransformMatrix lists the direction matrix column by column (ITK's
// MetaImageIO: element [i*3 + j] is component j of voxel axis i).
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "incise/base/error.h"
#include "raw_volume.h"

namespace incise::volumes::detail {

Volume readMetaImage(const std::string& path, const ReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the file; check the path and its permissions");
  std::map<std::string, std::string> kv;
  std::string line;
  std::uint64_t dataOffset = 0;
  bool sawDataFile = false;
  int lines = 0;
  while (std::getline(in, line)) {
    if (++lines > 1000)
      throw InputError(path + ": no ElementDataFile line in the first 1000 lines; not a "
                              "MetaImage header");
    const std::size_t eq = line.find('=');
    if (eq == std::string::npos) {
      if (trim(line).empty()) continue;
      throw InputError(path + ": line " + std::to_string(lines) + " ('" + trim(line).substr(0, 40) +
                       "') is not 'Key = Value'; not a MetaImage header");
    }
    const std::string key = trim(line.substr(0, eq));
    kv[key] = trim(line.substr(eq + 1));
    if (key == "ElementDataFile") {
      sawDataFile = true;
      dataOffset = static_cast<std::uint64_t>(in.tellg());
      break;
    }
  }
  if (!sawDataFile)
    throw InputError(path + ": the header has no ElementDataFile line; it is truncated or "
                            "not a MetaImage file");
  in.close();
  auto get = [&](const std::string& k) -> const std::string* {
    auto it = kv.find(k);
    return it == kv.end() ? nullptr : &it->second;
  };
  auto numbers = [&](const std::string& k) { return parseNumbers(path, k, *get(k)); };
  auto isTrue = [&](const std::string& k) {
    const std::string* v = get(k);
    return v && (lower(*v) == "true" || *v == "1");
  };

  if (!get("NDims")) throw InputError(path + ": the header has no NDims; add 'NDims = 3'");
  const int ndims = int(parseInteger(path, "NDims", *get("NDims"), 2, 4));
  if (!get("DimSize")) throw InputError(path + ": the header has no DimSize");
  std::vector<double> ds = numbers("DimSize");
  if (int(ds.size()) != ndims)
    throw InputError(path + ": DimSize has " + std::to_string(ds.size()) + " values but NDims is " +
                     std::to_string(ndims));
  RawVolume raw;
  raw.info.source = path;
  raw.info.format = "metaimage";
  std::array<std::int64_t, 3> dims{1, 1, 1};
  for (int a = 0; a < std::min(ndims, 3); ++a) dims[a] = toDim(path, "DimSize[" + std::to_string(a) + "]", ds[a]);
  if (ndims == 4 && ds[3] > 1)
    raw.info.warnings.push_back("4-D image; only the first volume is read");
  if (const std::string* ch = get("ElementNumberOfChannels"); ch && trim(*ch) != "1")
    throw InputError(path + ": ElementNumberOfChannels is " + *ch +
                     "; only scalar images are supported");
  checkDims(path, dims, options);
  raw.dims = {int(dims[0]), int(dims[1]), int(dims[2])};

  const std::string* et = get("ElementType");
  if (!et) throw InputError(path + ": the header has no ElementType");
  static const std::map<std::string, SampleType> types = {
      {"MET_UCHAR", SampleType::u8},  {"MET_CHAR", SampleType::i8},
      {"MET_SHORT", SampleType::i16}, {"MET_USHORT", SampleType::u16},
      {"MET_INT", SampleType::i32},   {"MET_UINT", SampleType::u32},
      {"MET_LONG", SampleType::i32},  {"MET_ULONG", SampleType::u32},
      {"MET_FLOAT", SampleType::f32}, {"MET_DOUBLE", SampleType::f64}};
  auto t = types.find(*et);
  if (t == types.end())
    throw InputError(path + ": ElementType " + *et +
                     " is not supported; use MET_UCHAR, MET_CHAR, MET_SHORT, MET_USHORT, "
                     "MET_INT, MET_UINT, MET_FLOAT or MET_DOUBLE");
  raw.type = t->second;
  const bool msb = isTrue("ElementByteOrderMSB") || isTrue("BinaryDataByteOrderMSB");
  {
    const std::uint16_t one = 1;
    const bool littleHost = *reinterpret_cast<const unsigned char*>(&one) == 1;
    raw.swapBytes = msb == littleHost;
  }

  std::array<double, 3> sp{1, 1, 1};
  const char* spKey = get("ElementSpacing") ? "ElementSpacing" : get("ElementSize") ? "ElementSize" : nullptr;
  if (spKey) {
    std::vector<double> v = numbers(spKey);
    if (int(v.size()) < std::min(ndims, 3))
      throw InputError(path + ": " + spKey + " has fewer values than NDims");
    for (int a = 0; a < std::min(ndims, 3); ++a) sp[a] = v[a];
  }
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(sp[a]) || sp[a] <= 0)
      throw InputError(path + ": " + (spKey ? spKey : "ElementSpacing") + " along axis " +
                       std::to_string(a) + " is " + std::to_string(sp[a]) +
                       "; voxel spacing must be a positive number of mm");
  std::array<double, 3> origin{0, 0, 0};
  for (const char* k : {"Offset", "Origin", "Position"})
    if (get(k)) {
      std::vector<double> v = numbers(k);
      for (int a = 0; a < std::min<int>(3, int(v.size())); ++a) origin[a] = v[a];
      break;
    }
  std::array<double, 9> dir{1, 0, 0, 0, 1, 0, 0, 0, 1}; // dir[r*3+c]: column c is axis c
  for (const char* k : {"TransformMatrix", "Orientation", "Rotation"})
    if (get(k)) {
      std::vector<double> v = numbers(k);
      const int n = ndims == 2 ? 2 : 3;
      if (int(v.size()) < n * n)
        throw InputError(path + ": " + std::string(k) + " needs " + std::to_string(n * n) + " values");
      const int stride = ndims == 4 ? 4 : n;
      for (int axis = 0; axis < n; ++axis)
        for (int comp = 0; comp < n; ++comp) dir[comp * 3 + axis] = v[axis * stride + comp];
      break;
    }
  std::array<double, 16> m{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m[r * 4 + c] = dir[r * 3 + c] * sp[c];
    m[r * 4 + 3] = origin[r];
  }
  m[15] = 1;
  lpsToRas(m);
  raw.indexToWorld = m;
  if (const std::string* mod = get("Modality")) {
    if (*mod == "MET_MOD_CT") raw.info.modality = "CT";
    else if (*mod == "MET_MOD_MR") raw.info.modality = "MR";
  }

  DataFiles where;
  where.compressed = isTrue("CompressedData");
  where.allowExtra = ndims == 4;
  const std::string df = *get("ElementDataFile");
  if (df == "LOCAL" || df == "Local" || df == "local") {
    where.attached = true;
    where.files = {path};
    where.byteSkip = static_cast<std::int64_t>(dataOffset);
  } else {
    if (const std::string* hs = get("HeaderSize")) where.byteSkip = parseInteger(path, "HeaderSize", *hs, -1, INT64_MAX / 2);
    std::istringstream ss(df);
    std::vector<std::string> parts;
    for (std::string p; ss >> p;) parts.push_back(p);
    if (parts.size() >= 1 && parts[0] == "LIST") {
      // The file names follow on the next lines, one per slice.
      std::ifstream again(path, std::ios::binary);
      again.seekg(static_cast<std::streamoff>(dataOffset));
      for (std::string name; std::getline(again, name);)
        if (!trim(name).empty()) where.files.push_back(relativeTo(path, trim(name)));
    } else if (parts.size() >= 3 && df.find('%') != std::string::npos) {
      const long first = long(parseInteger(path, "ElementDataFile first index", parts[1], 0, 1 << 30));
      const long last = long(parseInteger(path, "ElementDataFile last index", parts[2], 0, 1 << 30));
      const long step = parts.size() >= 4 ? long(parseInteger(path, "ElementDataFile index step",
                                                              parts[3], -(1 << 30), 1 << 30))
                                          : 1;
      if (step == 0 || (last - first) / step > 100000 || (last - first) / step < 0)
        throw InputError(path + ": ElementDataFile pattern range '" + df + "' is invalid");
      for (long i = first; step > 0 ? i <= last : i >= last; i += step)
        where.files.push_back(relativeTo(path, formatPattern(path, parts[0], i)));
    } else {
      where.files = {relativeTo(path, df)};
    }
  }
  readDataFiles(path, where, raw);
  return buildVolume(std::move(raw));
}

} // namespace incise::volumes::detail
