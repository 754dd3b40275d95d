// Blade kinematics: path length, strokes with a depth hysteresis, windowed speeds, idle time.
#include "incise/scenarios/kinematics.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace incise::scenarios {

KinematicsSection measureKinematics(const std::string& name, const Trajectory& trajectory, double runEndS,
                                    const SkinDepth& depth, const KinematicsOptions& o) {
  KinematicsSection k;
  k.instrument = name;
  k.startS = std::min(trajectory.startTime(), runEndS);
  k.endS = std::max(k.startS, std::min(trajectory.endTime(), runEndS));
  k.timeS = k.endS - k.startS;
  const int n = std::max(1, int(std::ceil(k.timeS / o.sampleS)));
  const double h = k.timeS / n;
  // The tip and the edge's depth at every sample.
  std::vector<Eigen::Vector3d> tip(std::size_t(n) + 1);
  std::vector<double> deepest(std::size_t(n) + 1);
  for (int i = 0; i <= n; ++i) {
    const BladePose p = trajectory.poseAt(k.startS + i * h);
    tip[std::size_t(i)] = p.tip;
    deepest[std::size_t(i)] = std::max({depth(p.tip), depth(p.heel), depth(0.5 * (p.tip + p.heel))});
  }
  // Strokes: an entry deeper than entryDepthMm after the edge was wholly above exitDepthMm, so
  // jitter at the skin does not count twice.
  bool inside = false;
  std::vector<double> cum(std::size_t(n) + 1, 0.0); // path length up to each sample
  for (int i = 0; i <= n; ++i) {
    const std::size_t s = std::size_t(i);
    if (!inside && deepest[s] > o.entryDepthMm) {
      inside = true;
      ++k.strokes;
    } else if (inside && deepest[s] < o.exitDepthMm) {
      inside = false;
    }
    if (i == 0)
      continue;
    const double step = (tip[s] - tip[s - 1]).norm();
    cum[s] = cum[s - 1] + step;
    if (inside) {
      k.pathInTissueMm += step;
      k.timeInTissueS += h;
    }
  }
  k.pathLengthMm = cum.back();
  k.meanSpeedMmS = k.timeS > 0 ? k.pathLengthMm / k.timeS : 0.0;
  // Speeds over consecutive windows (the last one shorter): tip travel / window length.
  const int w = std::max(1, int(std::lround(o.windowS / h)));
  for (int a = 0; a < n; a += w) {
    const int b = std::min(n, a + w);
    const double span = (b - a) * h;
    const double speed = (cum[std::size_t(b)] - cum[std::size_t(a)]) / span;
    k.peakSpeedMmS = std::max(k.peakSpeedMmS, speed);
    if (speed < o.idleSpeedMmS)
      k.idleS += span;
  }
  return k;
}

nlohmann::json toJson(const KinematicsSection& k) {
  return {{"instrument", k.instrument},       {"start_s", k.startS},
          {"end_s", k.endS},                  {"time_s", k.timeS},
          {"time_in_tissue_s", k.timeInTissueS}, {"path_length_mm", k.pathLengthMm},
          {"path_in_tissue_mm", k.pathInTissueMm}, {"strokes", k.strokes},
          {"mean_speed_mm_s", k.meanSpeedMmS}, {"peak_speed_mm_s", k.peakSpeedMmS},
          {"idle_s", k.idleS}};
}

} // namespace incise::scenarios
