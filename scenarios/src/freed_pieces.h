// Pieces that a cut frees from everything that holds the body would fall for ever under
// gravity: they are removed as excised, the moment they come free.
#pragma once

#include <functional>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/simulation.h"
#include "incise/scenarios/report.h"

namespace incise::scenarios {

/// Removes every piece of @p sim (cells joined through sewn faces) that holds no pinned
/// particle, unless it holds half the body's volume or more; a piece most of whose volume lies
/// where @p reserved says (rest mm: the planned excision) is marked inExcision. Does nothing
/// without a solver or without pins. Returns the pieces removed, at time @p timeS.
std::vector<FreedPiece> removeFreedPieces(engine::Simulation& sim, double timeS,
                                          const std::function<bool(const Eigen::Vector3d&)>& reserved);

} // namespace incise::scenarios
