// The kinematics of a run's instruments against its tissue's skin.
#pragma once

#include <vector>

#include "incise/engine/tissue_map.h"
#include "incise/scenarios/kinematics.h"
#include "incise/scenarios/scenario.h"
#include "incise/volumes/field.h"

namespace incise::scenarios {

/// Each instrument's kinematics up to @p runEndS (s). Depth below the skin is the distance to
/// the surface-tagged faces of @p surface (rest coordinates), positive where @p field is inside
/// the outer tissue.
std::vector<KinematicsSection> measureInstruments(const Scenario& sc, const engine::SurfaceMesh& surface,
                                                  const volumes::SampledField& field, double runEndS);

} // namespace incise::scenarios
