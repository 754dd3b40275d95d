#include "incise/scenarios/mesh_job.h"

#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/base/format.h"
#include "incise/base/stopwatch.h"
#include "incise/engine/mesh_io.h"
#include "incise/engine/tissue_map.h"
#include "incise/scenarios/field_view.h"
#include "incise/volumes/volume.h"

namespace incise::scenarios {
namespace {

using Clock = std::chrono::steady_clock;

/// Bytes the allocator holds for the program (heap and mmapped blocks).
std::size_t heapBytes() {
  const struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
}

} // namespace

volumes::WorldBox parseRoi(const std::string& text, const std::string& what) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size())
        throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw InputError(what + ": '" + item + "' is not a number; expected X0,Y0,Z0,X1,Y1,Z1 in mm");
    }
  }
  if (v.size() != 6)
    throw InputError(what + ": expected 6 numbers X0,Y0,Z0,X1,Y1,Z1 (mm), got " +
                     std::to_string(v.size()));
  volumes::WorldBox b;
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(v[a]) || !std::isfinite(v[a + 3]))
      throw InputError(what + ": the corners must be finite");
    b.min[a] = std::min(v[a], v[a + 3]);
    b.max[a] = std::max(v[a], v[a + 3]);
    if (b.max[a] - b.min[a] <= 0)
      throw InputError(what + ": the box is empty along axis " + std::string(1, char('x' + a)) +
                       " (" + fmt(v[a]) + " to " + fmt(v[a + 3]) + " mm)");
  }
  return b;
}

nlohmann::json runMeshJob(const MeshJob& job) {
  nlohmann::json stats;
  nlohmann::json& timing = stats["timing_ms"];

  auto t0 = Clock::now();
  volumes::ReadOptions ro;
  ro.maxVoxels = job.maxVoxels;
  const volumes::Volume volume = volumes::readVolume(job.volume, ro);
  timing["read"] = msSince(t0);

  t0 = Clock::now();
  volumes::FieldOptions fo;
  fo.spacingMm = job.spacingMm;
  fo.roi = job.roi;
  volumes::SampledField field = volumes::sampleField(volume, fo);
  timing["resample"] = msSince(t0);

  // Classify: one tissue, everything above the iso value. Refuse an iso value the data never
  // crosses, saying what the data holds.
  t0 = Clock::now();
  float lo = INFINITY, hi = -INFINITY;
  std::size_t inside = 0;
  field.labels.assign(field.values.size(), 255);
  for (std::size_t i = 0; i < field.values.size(); ++i) {
    const float v = field.values[i];
    if (!std::isfinite(v))
      continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    if (v > job.iso) {
      field.labels[i] = 0;
      ++inside;
    }
  }
  timing["classify"] = msSince(t0);
  if (!(job.iso > lo && job.iso < hi))
    throw InputError(job.volume + ": iso value " + fmt(job.iso) + " is outside the data range " +
                     fmt(lo) + " to " + fmt(hi) + " (" + volume.info.units +
                     (volume.info.units == "HU" ? ", Hounsfield units: try -500 for skin, 300 for bone"
                                                : ", raw scanner units: run `incise inspect` for suggested iso values") +
                     ")");

  const engine::LatticeFieldView view = latticeView(field);
  engine::MeshOptions mo;
  mo.iso = job.iso;

  t0 = Clock::now();
  const std::size_t heapBefore = heapBytes();
  engine::MeshTimings mt;
  engine::TissueMap map = engine::TissueMap::fromLattice(view, mo, &mt);
  const double meshMs = msSince(t0);
  const std::size_t heapAfter = heapBytes();
  timing["mesh"] = meshMs;

  const engine::MapCounts counts = map.counts();
  stats["cells"] = counts.cells;
  stats["darts"] = counts.darts;
  stats["vertices"] = counts.vertices;
  stats["edges"] = counts.edges;
  stats["faces"] = counts.faces;
  stats["cells_per_second"] = meshMs > 0 ? counts.cells / (meshMs / 1000.0) : 0.0;
  stats["bytes_per_cell"] =
      counts.cells ? double(heapAfter > heapBefore ? heapAfter - heapBefore : 0) / counts.cells : 0.0;
  stats["mass_g"] = map.totalMass();

  t0 = Clock::now();
  const engine::SurfaceMesh surface = map.boundary();
  stats["boundary_triangles"] = surface.triangles.size();
  stats["area_mm2"] = surface.area();
  stats["volume_mm3"] = surface.enclosedVolume();
  stats["cell_volume_mm3"] = map.totalCellVolume();
  if (job.validate) {
    const engine::MapValidation v = map.validate();
    stats["valid"] = v.cgalValid;
    stats["closed"] = v.closed;
    stats["manifold"] = v.manifold;
    stats["no_duplicate_vertices"] = v.noDuplicateVertices;
    stats["orbit_counts_match"] = v.orbitCountsMatch;
    stats["mass_relative_error"] = v.massRelativeError;
    stats["problems"] = v.problems;
  }
  timing["validate"] = msSince(t0);

  stats["input"] = {{"volume", job.volume},
                    {"iso", job.iso},
                    {"units", volume.info.units},
                    {"lattice", field.dims},
                    {"cell_size_mm", field.cellSize()},
                    {"inside_samples", inside}};
  if (job.spacingMm)
    stats["input"]["spacing_mm"] = *job.spacingMm;
  if (job.roi)
    stats["input"]["roi_mm"] = {job.roi->min[0], job.roi->min[1], job.roi->min[2],
                                job.roi->max[0], job.roi->max[1], job.roi->max[2]};
  stats["warnings"] = volume.info.warnings;

  t0 = Clock::now();
  if (!job.outMesh.empty())
    engine::writeSurfaceMesh(surface, job.outMesh);
  timing["export"] = msSince(t0);
  if (!job.statsPath.empty()) {
    try {
      writeFileAtomically(job.statsPath, [&](std::ostream& o) { o << stats.dump(2) << '\n'; });
    } catch (...) {
      // A failed job leaves no output: take the mesh back.
      if (!job.outMesh.empty())
        std::remove(job.outMesh.c_str());
      throw;
    }
  }
  return stats;
}

} // namespace incise::scenarios
