// NRRD reader (.nrrd with attached data, .nhdr with detached data files).
//
// Space conversion to the RAS world frame: right-anterior-superior and scanner-xyz /
// 3D-right-handed are kept; left-posterior-superior negates x and y; left-anterior-superior
// negates x; 3D-left-handed negates y (as a mirror, since a left-handed frame has no
// right-handed equivalent without one). Without space directions the volume is axis-aligned
// with the per-axis spacings at the space origin.
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "incise/base/error.h"
#include "raw_volume.h"

namespace incise::volumes::detail {

namespace {

/// "(1,0,0) none (0,1,0)" -> {vector, empty, vector}.
std::vector<std::vector<double>> parseVectors(const std::string& path, const std::string& key,
                                              const std::string& s) {
  std::vector<std::vector<double>> out;
  std::size_t i = 0;
  while (i < s.size()) {
    if (std::isspace(static_cast<unsigned char>(s[i]))) {
      ++i;
    } else if (s[i] == '(') {
      const std::size_t e = s.find(')', i);
      if (e == std::string::npos)
        throw InputError(path + ": '" + key + "' has an unclosed '('");
      out.push_back(parseNumbers(path, key, s.substr(i + 1, e - i - 1)));
      i = e + 1;
    } else if (s.compare(i, 4, "none") == 0) {
      out.emplace_back();
      i += 4;
    } else {
      throw InputError(path + ": cannot parse '" + key + "': " + s);
    }
  }
  return out;
}

SampleType parseType(const std::string& path, const std::string& t) {
  static const std::map<std::string, SampleType> types = {
      {"signed char", SampleType::i8},         {"int8", SampleType::i8},
      {"int8_t", SampleType::i8},              {"uchar", SampleType::u8},
      {"unsigned char", SampleType::u8},       {"uint8", SampleType::u8},
      {"uint8_t", SampleType::u8},             {"short", SampleType::i16},
      {"short int", SampleType::i16},          {"signed short", SampleType::i16},
      {"signed short int", SampleType::i16},   {"int16", SampleType::i16},
      {"int16_t", SampleType::i16},            {"ushort", SampleType::u16},
      {"unsigned short", SampleType::u16},     {"unsigned short int", SampleType::u16},
      {"uint16", SampleType::u16},             {"uint16_t", SampleType::u16},
      {"int", SampleType::i32},                {"signed int", SampleType::i32},
      {"int32", SampleType::i32},              {"int32_t", SampleType::i32},
      {"uint", SampleType::u32},               {"unsigned int", SampleType::u32},
      {"uint32", SampleType::u32},             {"uint32_t", SampleType::u32},
      {"float", SampleType::f32},              {"double", SampleType::f64}};
  auto it = types.find(t);
  if (it == types.end())
    throw InputError(path + ": NRRD type '" + t +
                     "' is not supported; use int8, uint8, int16, uint16, int32, uint32, "
                     "float or double");
  return it->second;
}

} // namespace

Volume readNrrd(const std::string& path, const ReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the file; check the path and its permissions");
  std::string line;
  if (!std::getline(in, line) || line.compare(0, 7, "NRRD000") != 0)
    throw InputError(path + ": does not start with 'NRRD000x'; not a NRRD file");
  std::map<std::string, std::string> f;
  std::vector<std::string> listFiles; // "data file: LIST" names follow the field
  bool inList = false;
  std::uint64_t dataOffset = 0;
  bool blank = false;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) {
      blank = true;
      dataOffset = static_cast<std::uint64_t>(in.tellg());
      break;
    }
    if (inList) {
      listFiles.push_back(trim(line));
      continue;
    }
    if (line[0] == '#') continue;
    if (line.find(":=") != std::string::npos) continue; // key/value comments
    const std::size_t c = line.find(": ");
    if (c == std::string::npos)
      throw InputError(path + ": header line '" + line.substr(0, 60) +
                       "' is not 'field: value'; the header is corrupt");
    std::string key = lower(trim(line.substr(0, c)));
    if (key == "datafile") key = "data file";
    if (key == "byteskip") key = "byte skip";
    if (key == "lineskip") key = "line skip";
    f[key] = trim(line.substr(c + 2));
    if (key == "data file" && f[key].compare(0, 4, "LIST") == 0) inList = true;
  }
  in.close();
  auto get = [&](const char* k) -> const std::string* {
    auto it = f.find(k);
    return it == f.end() ? nullptr : &it->second;
  };
  for (const char* k : {"type", "dimension", "sizes", "encoding"})
    if (!get(k)) throw InputError(path + ": the header has no '" + std::string(k) + "' field");

  RawVolume raw;
  raw.info.source = path;
  raw.info.format = "nrrd";
  raw.type = parseType(path, *get("type"));
  const int dim = int(parseInteger(path, "dimension", *get("dimension"), 1, 16));
  std::vector<double> sizes = parseNumbers(path, "sizes", *get("sizes"));
  if (dim < 2 || dim > 4 || int(sizes.size()) != dim)
    throw InputError(path + ": dimension " + std::to_string(dim) + " with " +
                     std::to_string(sizes.size()) +
                     " sizes; only 2-D, 3-D and the first volume of 4-D data are supported");

  // Which axes are spatial: from space directions ("none" marks a non-spatial axis).
  std::vector<std::vector<double>> dirs;
  if (const std::string* sd = get("space directions")) {
    dirs = parseVectors(path, "space directions", *sd);
    if (int(dirs.size()) != dim)
      throw InputError(path + ": 'space directions' has " + std::to_string(dirs.size()) +
                       " entries but dimension is " + std::to_string(dim));
  }
  std::vector<int> spatial;
  for (int a = 0; a < dim; ++a)
    if (dirs.empty() ? a < 3 : !dirs[a].empty()) spatial.push_back(a);
  if (spatial.size() < 2 || spatial.size() > 3 || spatial[0] != 0 ||
      spatial.back() != int(spatial.size()) - 1)
    throw InputError(path + ": only volumes whose leading 2 or 3 axes are spatial are "
                            "supported (vector or multi-component data is not)");
  std::array<std::int64_t, 3> dims{1, 1, 1};
  for (std::size_t a = 0; a < spatial.size(); ++a) dims[a] = toDim(path, "sizes[" + std::to_string(a) + "]", sizes[a]);
  bool extraVolumes = false;
  for (int a = int(spatial.size()); a < dim; ++a)
    if (sizes[a] > 1) extraVolumes = true;
  if (extraVolumes) raw.info.warnings.push_back("4-D data; only the first volume is read");
  checkDims(path, dims, options);
  raw.dims = {int(dims[0]), int(dims[1]), int(dims[2])};

  std::array<double, 16> m{};
  m[15] = 1;
  if (!dirs.empty()) {
    for (std::size_t a = 0; a < spatial.size(); ++a) {
      if (dirs[a].size() != 3)
        throw InputError(path + ": space direction " + std::to_string(a) +
                         " does not have 3 components; only 3-D spaces are supported");
      for (int r = 0; r < 3; ++r) m[r * 4 + int(a)] = dirs[a][r];
    }
    if (spatial.size() == 2) {
      // A single slice: unit step along the normal.
      const double* u = dirs[0].data();
      const double* v = dirs[1].data();
      double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
      const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      for (int r = 0; r < 3; ++r) m[r * 4 + 2] = len > 0 ? n[r] / len : 0;
    }
  } else {
    std::array<double, 3> sp{1, 1, 1};
    if (const std::string* s = get("spacings")) {
      std::vector<double> v;
      std::istringstream ss(*s);
      // NaN marks an axis without spacing; a spatial axis needs one, so it is refused below.
      for (std::string t; ss >> t;)
        v.push_back(lower(t) == "nan" ? std::nan("") : parseNumbers(path, "spacings", t).at(0));
      for (std::size_t a = 0; a < spatial.size() && a < v.size(); ++a) sp[a] = v[a];
    }
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(sp[a]) || sp[a] <= 0)
        throw InputError(path + ": 'spacings' gives " + std::to_string(sp[a]) + " along axis " +
                         std::to_string(a) +
                         "; a spatial axis needs a positive, finite spacing in mm");
      m[a * 4 + a] = sp[a];
    }
  }
  if (const std::string* o = get("space origin")) {
    auto v = parseVectors(path, "space origin", *o);
    if (v.size() != 1 || v[0].size() != 3)
      throw InputError(path + ": 'space origin' must be one 3-vector such as (0,0,0)");
    for (int r = 0; r < 3; ++r) m[r * 4 + 3] = v[0][r];
  }
  std::string space = get("space") ? lower(*get("space")) : "";
  const std::size_t timePos = space.find("-time");
  if (timePos != std::string::npos) space = space.substr(0, timePos);
  if (space == "left-posterior-superior" || space == "lps") {
    lpsToRas(m);
  } else if (space == "left-anterior-superior" || space == "las") {
    for (int c = 0; c < 4; ++c) m[c] = -m[c];
  } else if (space == "3d-left-handed") {
    for (int c = 0; c < 4; ++c) m[4 + c] = -m[4 + c];
  } else if (!(space.empty() || space == "right-anterior-superior" || space == "ras" ||
               space == "scanner-xyz" || space == "3d-right-handed")) {
    throw InputError(path + ": space '" + *get("space") +
                     "' is not supported; use right-anterior-superior, "
                     "left-posterior-superior, left-anterior-superior or scanner-xyz");
  }
  raw.indexToWorld = m;

  const std::string* endian = get("endian");
  const std::uint16_t one = 1;
  const bool littleHost = *reinterpret_cast<const unsigned char*>(&one) == 1;
  if (sampleSize(raw.type) > 1) {
    if (!endian) throw InputError(path + ": the header has no 'endian' field (little or big)");
    if (*endian != "little" && *endian != "big")
      throw InputError(path + ": endian is '" + *endian + "'; use little or big");
    raw.swapBytes = (*endian == "little") != littleHost;
  }

  DataFiles where;
  where.allowExtra = extraVolumes;
  const std::string enc = lower(*get("encoding"));
  if (enc == "gzip" || enc == "gz") where.compressed = true;
  else if (enc != "raw")
    throw InputError(path + ": encoding '" + enc + "' is not supported; use raw or gzip");
  if (const std::string* bs = get("byte skip")) where.byteSkip = parseInteger(path, "byte skip", *bs, -1, INT64_MAX / 2);
  if (const std::string* ls = get("line skip")) where.lineSkip = int(parseInteger(path, "line skip", *ls, 0, 1 << 30));
  if (where.byteSkip < -1 || (where.byteSkip == -1 && where.compressed))
    throw InputError(path + ": byte skip must be >= 0 (or -1 for raw data)");
  if (const std::string* df = get("data file")) {
    std::istringstream ss(*df);
    std::vector<std::string> parts;
    for (std::string p; ss >> p;) parts.push_back(p);
    if (!parts.empty() && parts[0] == "LIST") {
      for (const std::string& n : listFiles) where.files.push_back(relativeTo(path, n));
    } else if (parts.size() >= 3 && df->find('%') != std::string::npos) {
      const long first = long(parseInteger(path, "data file first index", parts[1], -(1 << 30), 1 << 30));
      const long last = long(parseInteger(path, "data file last index", parts[2], -(1 << 30), 1 << 30));
      const long step = parts.size() >= 4 ? long(parseInteger(path, "data file index step",
                                                              parts[3], -(1 << 30), 1 << 30))
                                          : 1;
      if (step == 0 || (last - first) / step < 0 || (last - first) / step > 100000)
        throw InputError(path + ": data file range in '" + *df + "' is invalid");
      for (long i = first; step > 0 ? i <= last : i >= last; i += step)
        where.files.push_back(relativeTo(path, formatPattern(path, parts[0], i)));
    } else {
      where.files = {relativeTo(path, *df)};
    }
  } else {
    if (!blank)
      throw InputError(path + ": the header has no 'data file' and no blank line before "
                              "attached data; the file is truncated");
    where.attached = true;
    where.files = {path};
    if (where.byteSkip > 0) dataOffset += std::uint64_t(where.byteSkip);
    if (where.byteSkip == -1) {
      where.attached = false; // the data ends the file: handled like a detached file
    } else {
      where.byteSkip = std::int64_t(dataOffset);
    }
  }
  readDataFiles(path, where, raw);
  return buildVolume(std::move(raw));
}

} // namespace incise::volumes::detail
