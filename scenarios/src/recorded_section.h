// The scenario's `trajectory: {file: ...}` section: reads the keys of a recorded trajectory,
// the registration (a 4x4 matrix or fiducial pairs) and the file itself.
#pragma once

#include <string>
#include <vector>

#include "incise/scenarios/scenario.h"
#include "scenario_tree.h"

namespace incise::scenarios::detail {

/// The keys a recorded trajectory section takes.
const std::vector<std::string>& recordedTrajectoryKeys();

/// Reads @p traj (a map with `file`) at key path @p path into @p inst (trajectory, file and
/// rows), relative paths against @p baseDir. Problems go to @p errors ("file:line:col: ..."
/// for keys, "file:row: ..." for the recording) and @p warnings; returns false on an error.
bool readRecordedSection(const TreeNode& traj, const std::string& path, const std::string& baseDir,
                         const BladeEdge& edge, Instrument& inst, std::vector<std::string>& errors,
                         std::vector<std::string>& warnings);

} // namespace incise::scenarios::detail
