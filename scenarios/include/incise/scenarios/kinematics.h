// Kinematics of the blade over a run: the measures trainers compare between novices and
// experts (path length, strokes, speed, idle time), from the instrument's trajectory and the
// tissue's skin surface in rest coordinates.
#pragma once

#include <functional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "incise/scenarios/trajectory.h"

namespace incise::scenarios {

/// How the trajectory is sampled and what counts as idle or inside.
struct KinematicsOptions {
  double sampleS = 0.002;       ///< tip sampled every this many seconds, s
  double windowS = 0.05;        ///< speeds are the tip's travel over windows of this length, s
  double idleSpeedMmS = 2.0;    ///< a window slower than this is idle, mm/s
  double entryDepthMm = 0.1;    ///< a stroke starts when the edge goes this deep into tissue, mm
  double exitDepthMm = 0.0;     ///< and ends when the whole edge is above this depth (hysteresis), mm
};

/// One instrument's kinematics over [startS, endS].
struct KinematicsSection {
  std::string instrument;       ///< instrument name
  double startS = 0, endS = 0;  ///< the span analysed: the trajectory within the simulated time, s
  double timeS = 0;             ///< endS - startS: time taken, s
  double timeInTissueS = 0;     ///< time with the edge inside tissue (during strokes), s
  double pathLengthMm = 0;      ///< blade tip path length, mm
  double pathInTissueMm = 0;    ///< of it, during strokes, mm
  int strokes = 0;              ///< blade entries into tissue
  double meanSpeedMmS = 0;      ///< pathLengthMm / timeS, mm/s
  double peakSpeedMmS = 0;      ///< fastest window, mm/s
  double idleS = 0;             ///< time in windows slower than idleSpeedMmS, s
};

/// Signed depth (mm) of a point below the skin: > 0 inside the tissue, < 0 outside.
using SkinDepth = std::function<double(const Eigen::Vector3d&)>;

/// Measures @p trajectory from its start to min(its end, @p runEndS). The edge's depth is the
/// deepest of heel, middle and tip.
KinematicsSection measureKinematics(const std::string& name, const Trajectory& trajectory, double runEndS,
                                    const SkinDepth& depth, const KinematicsOptions& options = {});

/// JSON: instrument, start_s, end_s, time_s, time_in_tissue_s, path_length_mm,
/// path_in_tissue_mm, strokes, mean_speed_mm_s, peak_speed_mm_s, idle_s.
nlohmann::json toJson(const KinematicsSection& k);

} // namespace incise::scenarios
