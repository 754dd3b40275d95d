// Reads the voxel bytes a MetaImage or NRRD header points at: attached or detached, raw or
// zlib/gzip, one file or a list of slice files.
#include <filesystem>
#include <fstream>

#include "incise/base/error.h"
#include "raw_volume.h"

namespace incise::volumes::detail {

namespace {
std::uint64_t fileSize(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec))
    throw InputError(path + ": the header names this as its data file, but it is not a file (a "
                            "folder, or an empty or damaged file name); fix the data file field");
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff end = in ? std::streamoff(in.tellg()) : -1;
  if (end < 0)
    throw InputError(path + ": cannot open the data file the header names; check that it "
                            "exists beside the header");
  return static_cast<std::uint64_t>(end);
}

/// Offset of the first byte after @p lines newline characters.
std::uint64_t skipLines(const std::string& path, int lines) {
  if (lines <= 0) return 0;
  std::ifstream in(path, std::ios::binary);
  std::uint64_t off = 0;
  int seen = 0;
  char c;
  while (seen < lines && in.get(c)) {
    ++off;
    if (c == '\n') ++seen;
  }
  if (seen < lines)
    throw InputError(path + ": the file has fewer than the " + std::to_string(lines) +
                     " lines the header's line skip asks to skip");
  return off;
}
} // namespace

void readDataFiles(const std::string& headerPath, const DataFiles& where, RawVolume& raw) {
  const std::size_t total = std::size_t(raw.dims[0]) * std::size_t(raw.dims[1]) *
                            std::size_t(raw.dims[2]) * std::size_t(sampleSize(raw.type));
  const std::size_t n = where.files.size();
  if (n == 0) throw InputError(headerPath + ": the header names no data file");
  if (total % n != 0)
    throw InputError(headerPath + ": " + describeSize(raw.dims, raw.type) + ", which does not "
                     "split evenly over the " + std::to_string(n) + " data files it names");
  const std::size_t per = total / n;
  auto what = [&] {
    return n == 1 ? describeSize(raw.dims, raw.type)
                  : "header says " + std::to_string(per) + " bytes per file";
  };

  // Pass 1: where each file's data starts, checked against the file's size, so that a header
  // that overstates the data is refused before the buffer is allocated.
  std::vector<std::uint64_t> offsets(n), sizes(n);
  for (std::size_t f = 0; f < n; ++f) {
    const std::string& file = where.files[f];
    std::uint64_t offset = where.attached ? std::uint64_t(where.byteSkip) : skipLines(file, where.lineSkip);
    const std::uint64_t size = fileSize(file);
    if (!where.attached && where.byteSkip > 0) offset += std::uint64_t(where.byteSkip);
    if (where.compressed) {
      const std::uint64_t packed = size > offset ? size - offset : 0;
      if (per > maxInflatedSize(packed))
        throw InputError(file + ": " + what() + " but the file holds only " +
                         std::to_string(packed) + " bytes of compressed data, which cannot "
                         "inflate to that much; the header's sizes are wrong or the file is "
                         "truncated");
    } else {
      if (where.byteSkip < 0) {
        if (size < per)
          throw InputError(file + ": " + what() + " but the file holds " + std::to_string(size) +
                           " bytes; the file is truncated");
        offset = size - per;
      }
      const std::uint64_t avail = size > offset ? size - offset : 0;
      if (avail < per)
        throw InputError(file + ": " + what() + " but the file holds " + std::to_string(avail) +
                         " bytes of voxel data; the file is truncated");
      if (avail > per && where.byteSkip >= 0 && !where.allowExtra)
        throw InputError(file + ": " + what() + " but the file holds " + std::to_string(avail) +
                         " bytes of voxel data; the header's sizes or element type disagree "
                         "with the data");
    }
    offsets[f] = offset;
    sizes[f] = size;
  }

  // Pass 2: the data itself.
  raw.bytes.clear();
  if (!where.compressed) raw.bytes.resize(total);
  for (std::size_t f = 0; f < n; ++f) {
    const std::string& file = where.files[f];
    if (where.compressed) {
      std::vector<unsigned char> packed = readFileBytes(file, offsets[f]);
      inflateAppend(file, packed.data(), packed.size(), raw.bytes, per, where.allowExtra);
      continue;
    }
    std::ifstream in(file, std::ios::binary);
    in.seekg(static_cast<std::streamoff>(offsets[f]));
    in.read(reinterpret_cast<char*>(raw.bytes.data() + f * per), static_cast<std::streamsize>(per));
    if (static_cast<std::size_t>(in.gcount()) != per)
      throw InputError(file + ": read error after " + std::to_string(in.gcount()) + " bytes");
  }
}

} // namespace incise::volumes::detail
