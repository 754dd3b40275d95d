// The default view of a run with a target: the cut seen straight on.
#pragma once

#include <optional>

#include <Eigen/Core>

#include "incise/engine/tissue_map.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

struct TargetView {
  Eigen::Vector3d eye{0, 0, 0}, target{0, 0, 0}, up{0, 0, 1}; ///< mm; up is unit
  Eigen::Vector3d skinNormal{0, 0, 1};                          ///< outward, unit
};

/// Looks at the target's centre (the point of the skin nearest the middle of the path's
/// bounding box) along the outward skin normal there (the area-weighted normal of the skin
/// triangles within a few mm), tilted 30 degrees about the path so that an upright blade's
/// handle does not hide the wound, from the side the first instrument starts on, far enough that
/// the path and a margin (a quarter of its length and 3 mm) fill the image's width; the path
/// runs across the image, with world +z up in the image where the view is from the side.
/// Nothing without a target or skin triangles.
/// @param[in] fovDeg vertical field of view, degrees
/// @param[in] aspect image width over height
/// @param[in] surface the body's boundary, rest coordinates, with its face tags
std::optional<TargetView> targetView(const Scenario& scenario, const engine::SurfaceMesh& surface, double fovDeg,
                                     double aspect);

} // namespace incise::scenarios
