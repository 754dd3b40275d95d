// Kinematics of a run: the skin depth from the boundary's skin faces and the field.
#include "kinematics_run.h"

#include "incise/scenarios/scoring.h"

namespace incise::scenarios {

std::vector<KinematicsSection> measureInstruments(const Scenario& sc, const engine::SurfaceMesh& surface,
                                                  const volumes::SampledField& field, double runEndS) {
  std::vector<KinematicsSection> out;
  if (sc.instruments.empty())
    return out;
  TriangleSoup skin;
  skin.vertices = surface.positions;
  for (std::size_t t = 0; t < surface.triangles.size(); ++t)
    if (surface.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface))
      skin.triangles.push_back(surface.triangles[t]);
  const TriangleBvh bvh(skin);
  const float iso = sc.surfaceIso();
  const SkinDepth depth = [&](const Eigen::Vector3d& p) {
    const double d = bvh.empty() ? 0.0 : bvh.nearest(p).distanceMm;
    return volumes::sampleAt(field, {p.x(), p.y(), p.z()}) > iso ? d : -d;
  };
  for (const Instrument& ins : sc.instruments)
    out.push_back(measureKinematics(ins.name, ins.trajectory, runEndS, depth));
  return out;
}

} // namespace incise::scenarios
