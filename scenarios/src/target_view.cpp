#include "target_view.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace incise::scenarios {
namespace {

bool isSkin(const engine::SurfaceMesh& s, std::size_t t) {
  return s.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface);
}

/// The skin vertex nearest @p p.
std::optional<Eigen::Vector3d> nearestSkinPoint(const engine::SurfaceMesh& s, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  std::optional<Eigen::Vector3d> out;
  for (std::size_t t = 0; t < s.triangles.size(); ++t)
    if (isSkin(s, t))
      for (std::uint32_t v : s.triangles[t]) {
        const double d = (s.positions[v] - p).squaredNorm();
        if (d < best) {
          best = d;
          out = s.positions[v];
        }
      }
  return out;
}

/// Area-weighted outward normal of the skin triangles within @p radius of @p centre that face
/// out of the tissue (against @p inward); zero when there are none.
Eigen::Vector3d skinNormal(const engine::SurfaceMesh& s, const Eigen::Vector3d& centre, double radius,
                           const Eigen::Vector3d& inward) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    if (!isSkin(s, t))
      continue;
    const Eigen::Vector3d& a = s.positions[s.triangles[t][0]];
    const Eigen::Vector3d& b = s.positions[s.triangles[t][1]];
    const Eigen::Vector3d& c = s.positions[s.triangles[t][2]];
    if (((a + b + c) / 3.0 - centre).norm() > radius)
      continue;
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.dot(inward) < 0)
      sum += n;
  }
  return sum;
}

} // namespace

std::optional<TargetView> targetView(const Scenario& sc, const engine::SurfaceMesh& surface, double fovDeg,
                                     double aspect) {
  if (!sc.target || sc.target->path.empty())
    return std::nullopt;
  const Target& target = *sc.target;
  Eigen::Vector3d lo = target.path.front(), hi = lo;
  for (const Eigen::Vector3d& p : target.path) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const std::optional<Eigen::Vector3d> skin = nearestSkinPoint(surface, 0.5 * (lo + hi));
  if (!skin)
    return std::nullopt;
  TargetView v;
  v.target = *skin;
  const double extent = 0.5 * (hi - lo).norm();
  Eigen::Vector3d n = skinNormal(surface, v.target, std::max(3.0, 0.25 * extent), target.depthDirection);
  n = n.norm() > 1e-12 ? n.normalized() : Eigen::Vector3d(-target.depthDirection);
  if (!sc.instruments.empty()) {
    const BladePose start = sc.instruments.front().trajectory.poseAt(0.0);
    if ((0.5 * (start.heel + start.tip) - v.target).dot(n) < 0)
      n = -n;
  }
  v.skinNormal = n;
  // The path across the image: up is the normal crossed with the path's direction.
  Eigen::Vector3d along = target.path.back() - target.path.front();
  along -= along.dot(n) * n;
  if (along.norm() < 1e-9)
    along = n.unitOrthogonal();
  v.up = n.cross(along.normalized()).normalized();
  // Seen from the side (up more than about 15 degrees off the horizontal), the sign that
  // points towards world +z (a head's top); seen from above or below, as the path's order
  // gives it (the path runs left to right).
  if (v.up.z() < -0.25)
    v.up = -v.up;
  double half = 0;
  for (const Eigen::Vector3d& p : target.path) {
    Eigen::Vector3d d = p - v.target;
    half = std::max(half, (d - d.dot(n) * n).norm());
  }
  // The path runs across the image: its half length, 25 % and 3 mm more, is half the width.
  const double framed = (1.25 * half + 3.0) / std::max(aspect, 0.1); // half the height, mm
  const double distance = framed / std::tan(0.5 * fovDeg * M_PI / 180.0);
  // Tilted 30 degrees about the path, the eye leaves the blade's plane: the handle, which
  // rises from the wound along the normal, shows above the wound instead of in front of it.
  const double tilt = 30.0 * M_PI / 180.0;
  const Eigen::Vector3d view = std::cos(tilt) * n - std::sin(tilt) * v.up;
  v.up = (std::sin(tilt) * n + std::cos(tilt) * v.up).normalized();
  v.eye = v.target + distance * view;
  return v;
}

} // namespace incise::scenarios
