// `incise mesh`: a volume in, a validated volumetric G-map out, its boundary written as a
// mesh and its statistics as JSON.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "incise/volumes/field.h"

namespace incise::scenarios {

struct MeshJob {
  std::string volume;                    ///< file, DICOM directory or "phantom:..." spec
  float iso = 0;                         ///< inside is above this value (volume units)
  std::optional<double> spacingMm;       ///< resample to this cell size; unset: voxels are cells
  std::optional<volumes::WorldBox> roi;  ///< world box, mm
  std::string outMesh;                   ///< .vtp, .ply or .obj; empty: no mesh written
  std::string statsPath;                 ///< JSON statistics; empty: none written
  std::int64_t maxVoxels = 1'000'000'000;///< reader's allocation limit
  bool validate = true;                  ///< run the whole-map checks (closed, manifold, valid)
};

/// Runs the job. Returns the statistics (also written to statsPath when set):
/// cells, darts, vertices, edges, boundary_triangles, area_mm2, volume_mm3, closed, manifold,
/// valid, mass_g, timing_ms {read, classify, resample, mesh, validate, export},
/// cells_per_second, bytes_per_cell. Throws InputError for bad input (no file is written then).
nlohmann::json runMeshJob(const MeshJob& job);

/// Parses "x0,y0,z0,x1,y1,z1" (mm) into a box; throws InputError naming @p what.
volumes::WorldBox parseRoi(const std::string& text, const std::string& what);

} // namespace incise::scenarios
