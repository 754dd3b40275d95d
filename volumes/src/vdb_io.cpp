// OpenVDB files: writeVdb stores VolumeInfo as JSON grid metadata so readVolume restores it.
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <openvdb/io/Stream.h>

#include "incise/base/error.h"
#include "isolate.h"
#include "raw_volume.h"

namespace incise::volumes {

namespace {
constexpr const char* kInfoKey = "incise_volume_info";

nlohmann::json infoToJson(const VolumeInfo& i) {
  return {{"source", i.source},         {"format", i.format},
          {"dims", i.dims},             {"spacing", i.spacing},
          {"direction", i.direction},   {"origin", i.origin},
          {"indexToWorld", i.indexToWorld}, {"leftHanded", i.leftHanded},
          {"dataType", i.dataType},
          {"units", i.units},           {"modality", i.modality},
          {"background", i.background}, {"nonFiniteVoxels", i.nonFiniteVoxels},
          {"warnings", i.warnings}};
}

VolumeInfo infoFromJson(const nlohmann::json& j) {
  VolumeInfo i;
  i.source = j.at("source").get<std::string>();
  i.format = j.at("format").get<std::string>();
  i.dims = j.at("dims").get<std::array<int, 3>>();
  i.spacing = j.at("spacing").get<std::array<double, 3>>();
  i.direction = j.at("direction").get<std::array<double, 9>>();
  i.origin = j.at("origin").get<std::array<double, 3>>();
  i.indexToWorld = j.at("indexToWorld").get<std::array<double, 16>>();
  i.leftHanded = j.value("leftHanded", false);
  i.dataType = j.at("dataType").get<std::string>();
  i.units = j.at("units").get<std::string>();
  i.modality = j.at("modality").get<std::string>();
  i.background = j.at("background").get<float>();
  i.nonFiniteVoxels = j.at("nonFiniteVoxels").get<std::int64_t>();
  i.warnings = j.at("warnings").get<std::vector<std::string>>();
  return i;
}
} // namespace

void writeVdb(const Volume& volume, const std::string& path) {
  openvdb::initialize();
  if (!gridOf(volume)) throw InputError(path + ": cannot write an empty volume");
  // A shallow copy shares the tree; only the metadata differs.
  openvdb::GridBase::Ptr grid = gridOf(volume)->copyGrid();
  grid->insertMeta(kInfoKey, openvdb::StringMetadata(infoToJson(volume.info).dump(
                                 -1, ' ', false, nlohmann::json::error_handler_t::replace)));
  std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  try {
    openvdb::io::File file(tmp);
    openvdb::GridPtrVec grids{grid};
    file.write(grids);
    file.close();
  } catch (const openvdb::Exception& e) {
    std::remove(tmp.c_str());
    throw InputError(path + ": cannot write the VDB file (" + std::string(e.what()) +
                     "); check that the directory exists and is writable");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw InputError(path + ": cannot rename the temporary file into place: " + ec.message());
  }
}

namespace detail {

namespace {
/// Walks a .vdb file's header, file metadata and grid descriptors (the layout of OpenVDB's
/// Archive::readHeader, MetaMap::readMeta and GridDescriptor::read for file versions 220 and
/// later), refusing a string, count or offset that reaches past the end of the file.
/// OpenVDB trusts them: one damaged length made it read for a minute before failing.
void checkVdbLayout(const std::string& path) {
  const std::vector<unsigned char> b = readFileBytes(path);
  const std::size_t n = b.size();
  std::size_t at = 0;
  auto fail = [&](const std::string& why) {
    throw InputError(path + ": the VDB file is damaged at byte " + std::to_string(at) + " (" +
                     why + "); it is truncated or corrupt: write it again");
  };
  auto u32 = [&]() {
    if (n - at < 4) fail("the file ends inside the header");
    std::uint32_t v;
    std::memcpy(&v, b.data() + at, 4);
    at += 4;
    return v;
  };
  auto skip = [&](std::uint64_t k, const char* what) {
    if (k > n - at)
      fail(std::string(what) + " of " + std::to_string(k) + " bytes, but " +
           std::to_string(n - at) + " remain");
    at += std::size_t(k);
  };
  auto string = [&](const char* what) { skip(u32(), what); };
  if (n < 8) fail("too short for an OpenVDB file");
  std::int64_t magic;
  std::memcpy(&magic, b.data(), 8);
  if (magic != 0x56444220) fail("no OpenVDB magic number");
  at = 8;
  const std::uint32_t version = u32();
  if (version < 220 || version > 300) return; // another layout: left to OpenVDB
  u32();                                      // library major
  u32();                                      // library minor
  skip(1, "grid offsets flag");
  skip(36, "UUID");
  const std::uint32_t metaCount = u32();
  if (metaCount > (n - at) / 12) fail(std::to_string(metaCount) + " file metadata entries");
  for (std::uint32_t i = 0; i < metaCount; ++i) {
    string("metadata name");
    string("metadata type name");
    string("metadata value");
  }
  const std::uint32_t gridCount = u32();
  if (gridCount > (n - at) / 36) fail(std::to_string(gridCount) + " grids");
  for (std::uint32_t i = 0; i < gridCount; ++i) {
    string("grid name");
    string("grid type name");
    string("instance parent name");
    std::int64_t offsets[3]; // grid, blocks, end: the next descriptor starts at the end
    for (std::int64_t& offset : offsets) {
      if (n - at < 8) fail("the file ends inside a grid descriptor");
      std::memcpy(&offset, b.data() + at, 8);
      if (offset < 0 || std::uint64_t(offset) > n)
        fail("grid offset " + std::to_string(offset) + " beyond the file");
      at += 8;
    }
    if (std::uint64_t(offsets[2]) < at) fail("a grid ends before its descriptor");
    at = std::size_t(offsets[2]);
  }
}

openvdb::GridPtrVecPtr readGrids(const std::string& path) {
  checkVdbLayout(path);
  try {
    openvdb::io::File file(path);
    file.open(false); // no delayed loading: the file may change after we return
    openvdb::GridPtrVecPtr grids = file.getGrids();
    file.close();
    return grids;
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read the VDB file (" + std::string(e.what()) +
                     "); it is truncated or not an OpenVDB file");
  }
}
} // namespace

Volume readVdb(const std::string& path, const ReadOptions& options) {
  openvdb::initialize();
  openvdb::GridPtrVecPtr grids;
  if (options.isolateDecoders) {
    // OpenVDB trusts the buffer sizes in the file (a few duplicated bytes give a double free
    // in LeafNode::readBuffers), so the file is read in a child process, which sends the
    // grids back as an OpenVDB stream that it wrote itself.
    const std::string stream = runIsolated(path, "OpenVDB", [&] {
      openvdb::GridPtrVecPtr g = readGrids(path);
      std::ostringstream out(std::ios::binary);
      openvdb::io::Stream(out).write(*g);
      return out.str();
    }, options.decoderTimeoutSeconds);
    std::istringstream in(stream, std::ios::binary);
    grids = openvdb::io::Stream(in).getGrids();
  } else {
    grids = readGrids(path);
  }
  openvdb::FloatGrid::Ptr grid;
  for (auto& g : *grids)
    if ((grid = openvdb::gridPtrCast<openvdb::FloatGrid>(g))) break;
  if (!grid)
    throw InputError(path + ": the VDB file holds no float grid; store the volume as a "
                            "FloatGrid");
  Volume out;
  auto meta = grid->getMetadata<openvdb::StringMetadata>(kInfoKey);
  if (meta) {
    try {
      out.info = infoFromJson(nlohmann::json::parse(meta->value()));
    } catch (const std::exception& e) {
      throw InputError(path + ": the '" + std::string(kInfoKey) +
                       "' metadata is corrupt (" + e.what() + ")");
    }
    grid->removeMeta(kInfoKey);
    // The metadata is input like any header: dims within the limit, and the geometry is
    // re-derived from the validated matrix (spacing, direction, origin, handedness), which
    // also becomes the grid's transform so the two cannot disagree.
    checkDims(path, {out.info.dims[0], out.info.dims[1], out.info.dims[2]}, options);
    grid->setTransform(makeTransform(path, out.info.indexToWorld, out.info));
    const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
    if (!box.empty() &&
        (box.min().x() < 0 || box.min().y() < 0 || box.min().z() < 0 ||
         box.max().x() >= out.info.dims[0] || box.max().y() >= out.info.dims[1] ||
         box.max().z() >= out.info.dims[2]))
      throw InputError(path + ": the grid's active voxels reach outside the dims the '" +
                       std::string(kInfoKey) + "' metadata gives; the metadata is corrupt");
    setGrid(out, grid);
    return out;
  }
  // A VDB from elsewhere: index space starts at the active bounding box's corner.
  const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
  if (box.empty()) throw InputError(path + ": the float grid has no active voxels");
  const openvdb::Coord lo = box.min(), ext = box.dim();
  checkDims(path, {ext.x(), ext.y(), ext.z()}, options);
  const openvdb::math::Mat4d vm = grid->transform().baseMap()->getAffineMap()->getMat4();
  std::array<double, 16> m{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m[r * 4 + c] = vm(c, r);
    m[r * 4 + 3] = vm(3, r) + vm(0, r) * lo.x() + vm(1, r) * lo.y() + vm(2, r) * lo.z();
  }
  m[15] = 1;
  VolumeInfo info;
  info.source = path;
  info.format = "vdb";
  info.dims = {ext.x(), ext.y(), ext.z()};
  info.dataType = "float32";
  auto acc = grid->getConstAccessor();
  return buildVolumeFromFunction(std::move(info), m, [&](int i, int j, int k) -> double {
    return acc.getValue(openvdb::Coord(lo.x() + i, lo.y() + j, lo.z() + k));
  });
}

} // namespace detail
} // namespace incise::volumes
