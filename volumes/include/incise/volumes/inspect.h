// Statistics of a volume for `incise inspect`.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "incise/volumes/volume.h"

namespace incise::volumes {

/// Value statistics and suggested iso values of a volume.
struct VolumeStats {
  float minValue = 0, maxValue = 0;
  double mean = 0;
  std::vector<std::pair<double, float>> percentiles; ///< (percent, value) for 1, 5, 25, 50, 75, 95, 99
  std::vector<std::pair<std::string, float>> suggestedIso; ///< ("skin", -500), ("bone", 300), ...
  bool looksLikeHU = false; ///< range and air peak consistent with Hounsfield units
};

/// Computes the statistics over every voxel of the volume (background included).
VolumeStats computeStats(const Volume& volume);

/// The inspect output as JSON: VolumeInfo fields, stats, units and suggestions.
nlohmann::json inspectJson(const Volume& volume, const VolumeStats& stats);

/// The inspect output as human-readable text.
std::string inspectText(const Volume& volume, const VolumeStats& stats);

} // namespace incise::volumes
