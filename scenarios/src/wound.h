// How far the wound opened: the gape along the planned incision at the skin.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/tissue_map.h"
#include "incise/scenarios/report.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

/// Stations about 1 mm apart along the planned path. At each, the lips (vertices on both a cut
/// wall and the skin) within half a station along the path, 2 cells across it and one cell
/// of the skin (rest coordinates) are split by the side of the cut their walls face; the gape
/// is the distance between the two sides' mean deformed positions along the direction across
/// the path (positive: open).
/// @param[in] surface   the boundary after the cut, rest coordinates, with face tags
/// @param[in] positions every particle's current position, mm
/// @param[in] cellSizeMm the lattice cell size, mm
/// @param[in] held      particles the pins and boundary conditions hold (left out of the sag)
WoundSection measureWound(const Target& target, const engine::SurfaceMesh& surface,
                          const std::vector<Eigen::Vector3d>& positions, double cellSizeMm,
                          const std::vector<std::uint32_t>& held);

} // namespace incise::scenarios
