// The parts of the scenario API that speak the volumes module's types. Kept apart because
// field.h brings in OpenVDB.
#include <cfloat>
#include <cstdio>

#include "incise/base/error.h"
#include "incise/scenarios/scenario.h"
#include "incise/volumes/field.h"

namespace incise::scenarios {

namespace {

std::string point(const Eigen::Vector3d& p) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "(%g, %g, %g)", p.x(), p.y(), p.z());
  return buf;
}

} // namespace

std::vector<volumes::TissueRange> tissueRanges(const Scenario& scenario) {
  std::vector<volumes::TissueRange> out;
  for (const Tissue& t : scenario.tissues)
    out.push_back({t.name, t.minValue, t.isIso ? FLT_MAX : t.maxValue});
  return out;
}

void checkTargetInside(const Scenario& scenario, const volumes::WorldBox& bounds) {
  if (!scenario.target)
    return;
  const Target& target = *scenario.target;
  Aabb box;
  box.min = Eigen::Vector3d(bounds.min[0], bounds.min[1], bounds.min[2]);
  box.max = Eigen::Vector3d(bounds.max[0], bounds.max[1], bounds.max[2]);
  std::string message;
  for (std::size_t i = 0; i < target.path.size(); ++i) {
    const bool topInside = box.contains(target.path[i], 1e-6);
    const bool bottomInside = box.contains(target.bottom(i), 1e-6);
    if (topInside && bottomInside)
      continue;
    const std::string where = i < target.pointWhere.size() ? target.pointWhere[i] : scenario.sourceName;
    message += (message.empty() ? "" : "\n") + where + ": target.path[" + std::to_string(i) + "] " +
               (topInside ? "planned bottom " + point(target.bottom(i)) : point(target.path[i])) +
               " mm lies outside the volume's bounds " + point(box.min) + " - " + point(box.max) +
               " mm; move the point or use a larger volume";
  }
  if (!message.empty())
    throw InputError(message);
}

} // namespace incise::scenarios
