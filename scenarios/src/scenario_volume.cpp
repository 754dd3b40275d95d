// The parts of the scenario API that speak the volumes module's types. Kept apart because
// field.h brings in OpenVDB.
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>

#include "incise/base/error.h"
#include "incise/base/format.h"
#include "incise/scenarios/scenario.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"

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

volumes::FieldOptions fieldOptions(const Scenario& sc) {
  volumes::FieldOptions fo;
  fo.spacingMm = sc.simulation.spacingMm;
  if (const std::optional<Aabb> crop = cropRegion(sc)) {
    volumes::WorldBox box;
    for (int a = 0; a < 3; ++a) {
      box.min[a] = crop->min[a];
      box.max[a] = crop->max[a];
    }
    fo.roi = box;
  }
  fo.tissues = tissueRanges(sc);
  return fo;
}

SampledFieldRange checkIsoInRange(const Scenario& sc, const std::vector<float>& values,
                                  const std::array<int, 3>& dims) {
  SampledFieldRange r{FLT_MAX, -FLT_MAX};
  // The field has a one-sample border of the outside value; the data is what lies within.
  for (int z = 1; z + 1 < dims[2]; ++z)
    for (int y = 1; y + 1 < dims[1]; ++y)
      for (int x = 1; x + 1 < dims[0]; ++x) {
        const float v = values[std::size_t(x) + std::size_t(dims[0]) * (std::size_t(y) + std::size_t(dims[1]) * std::size_t(z))];
        if (std::isfinite(v)) {
          r.min = std::min(r.min, v);
          r.max = std::max(r.max, v);
        }
      }
  if (r.min > r.max)
    return r; // no interior sample: sampleField already refuses such crops
  const Tissue& outer = sc.tissues.at(sc.outerTissue);
  const float iso = sc.surfaceIso();
  const std::string key = "tissues[" + std::to_string(sc.outerTissue) + "] (" + outer.name + ") " +
                          (outer.isIso ? "iso" : "range lower bound");
  char range[160];
  std::snprintf(range, sizeof range, "the data in the cropped volume spans %g to %g %s", double(r.min),
                double(r.max), "(volume units)");
  if (!(iso < r.max))
    throw InputError(sc.sourceName + ": " + key + " = " + fmt(iso) + " leaves no sample inside the tissue: " +
                     range + "; choose a value inside that range (incise inspect suggests iso values)");
  if (!(iso >= r.min))
    throw InputError(sc.sourceName + ": " + key + " = " + fmt(iso) + " puts every sample inside the tissue, "
                     "so the whole crop box would become tissue: " + range +
                     "; choose a value inside that range (incise inspect suggests iso values)");
  return r;
}

SampledFieldRange validateAgainstVolume(const Scenario& sc) {
  volumes::ReadOptions ro;
  ro.maxVoxels = sc.volume.maxVoxels;
  const volumes::Volume volume = volumes::readVolume(sc.volume.source, ro);
  checkTargetInside(sc, volumes::worldBounds(volume));
  const volumes::SampledField field = volumes::sampleField(volume, fieldOptions(sc));
  return checkIsoInRange(sc, field.values, field.dims);
}

} // namespace incise::scenarios
