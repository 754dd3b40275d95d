#include "wound.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "incise/engine/triangle_geometry.h"

namespace incise::scenarios {
namespace {

/// A vertex on the lip of the wound: its rest position, its particle and the summed normal of
/// the cut walls around it (pointing out of its side of the cut).
struct Lip {
  Eigen::Vector3d rest;
  std::uint32_t particle = 0;
  Eigen::Vector3d wallNormal = Eigen::Vector3d::Zero();
};

std::vector<Lip> lips(const engine::SurfaceMesh& s) {
  std::vector<std::uint8_t> kind(s.positions.size(), 0); // bit 1: skin, bit 2: cut wall
  std::vector<Eigen::Vector3d> wallNormal(s.positions.size(), Eigen::Vector3d::Zero());
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const bool wall = engine::isCutWall(s.triangleTag[t]);
    const bool skin = s.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface);
    if (!wall && !skin)
      continue;
    const auto& tri = s.triangles[t];
    const Eigen::Vector3d n = (s.positions[tri[1]] - s.positions[tri[0]]).cross(s.positions[tri[2]] - s.positions[tri[0]]);
    for (std::uint32_t v : tri) {
      kind[v] |= wall ? 2 : 1;
      if (wall)
        wallNormal[v] += n;
    }
  }
  std::vector<Lip> out;
  for (std::size_t v = 0; v < s.positions.size(); ++v)
    if (kind[v] == 3)
      out.push_back({s.positions[v], s.vertexParticle[v], wallNormal[v]});
  return out;
}

double distanceToPath(const Eigen::Vector3d& x, const std::vector<Eigen::Vector3d>& path) {
  double best = INFINITY;
  for (std::size_t i = 0; i + 1 < path.size(); ++i)
    best = std::min(best, (x - engine::closestPointOnSegment(x, path[i], path[i + 1])).norm());
  return best;
}

/// The sag of the free skin 5 to 20 mm from the planned path (see WoundSection).
void measureSag(const Target& target, const engine::SurfaceMesh& s, const std::vector<Eigen::Vector3d>& positions,
                const std::vector<std::uint32_t>& held, WoundSection& w) {
  std::vector<std::uint8_t> skin(s.positions.size(), 0);
  for (std::size_t t = 0; t < s.triangles.size(); ++t)
    if (s.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface))
      for (std::uint32_t v : s.triangles[t]) skin[v] = 1;
  std::vector<std::uint8_t> isHeld(positions.size(), 0);
  for (std::uint32_t p : held)
    if (p < isHeld.size()) isHeld[p] = 1;
  std::vector<double> sag;
  for (std::size_t v = 0; v < s.positions.size(); ++v) {
    if (!skin[v] || s.vertexParticle[v] >= positions.size() || isHeld[s.vertexParticle[v]]) continue;
    const double d = distanceToPath(s.positions[v], target.path);
    if (d < 5.0 || d > 20.0) continue;
    sag.push_back((positions[s.vertexParticle[v]] - s.positions[v]).dot(target.depthDirection));
  }
  w.sagVertices = sag.size();
  if (sag.empty()) {
    w.sagP95Mm = w.sagMaxMm = NAN;
    return;
  }
  std::sort(sag.begin(), sag.end());
  w.sagMaxMm = sag.back();
  w.sagP95Mm = sag[std::min(sag.size() - 1, std::size_t(std::ceil(0.95 * double(sag.size()))) - 1)];
}

} // namespace

WoundSection measureWound(const Target& target, const engine::SurfaceMesh& surface,
                          const std::vector<Eigen::Vector3d>& positions, double cellSizeMm,
                          const std::vector<std::uint32_t>& held) {
  WoundSection w;
  const std::vector<Lip> lip = lips(surface);
  const std::vector<Eigen::Vector3d>& path = target.path;
  const Eigen::Vector3d down = target.depthDirection;
  double length = 0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i)
    length += (path[i + 1] - path[i]).norm();
  const int n = std::max(1, int(std::lround(length)));
  const double step = length / n;
  std::size_t segment = 0;
  double segmentStart = 0;
  for (int k = 0; k <= n && path.size() >= 2; ++k) {
    const double arc = k * step;
    while (segment + 2 < path.size() && arc > segmentStart + (path[segment + 1] - path[segment]).norm()) {
      segmentStart += (path[segment + 1] - path[segment]).norm();
      ++segment;
    }
    const Eigen::Vector3d d = path[segment + 1] - path[segment];
    const Eigen::Vector3d along = d.normalized();
    const Eigen::Vector3d p = path[segment] + std::min(arc - segmentStart, d.norm()) * along;
    const Eigen::Vector3d across = along.cross(down).normalized();
    Eigen::Vector3d sum[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    int count[2] = {0, 0};
    for (const Lip& l : lip) {
      const Eigen::Vector3d r = l.rest - p;
      if (std::abs(r.dot(along)) > 0.5 * step || std::abs(r.dot(across)) > 2 * cellSizeMm ||
          std::abs(r.dot(down)) > cellSizeMm || l.wallNormal.dot(across) == 0)
        continue;
      const int side = l.wallNormal.dot(across) < 0 ? 1 : 0; // walls face away from their own side
      sum[side] += positions[l.particle];
      ++count[side];
    }
    w.arcMm.push_back(arc);
    w.gapeMm.push_back(count[0] && count[1] ? (sum[1] / count[1] - sum[0] / count[0]).dot(across) : NAN);
  }
  double total = 0, best = -INFINITY;
  for (double g : w.gapeMm)
    if (std::isfinite(g)) {
      total += g;
      best = std::max(best, g);
      ++w.stations;
    }
  w.meanMm = w.stations ? total / double(w.stations) : NAN;
  w.maxMm = w.stations ? best : NAN;
  w.midMm = w.gapeMm.empty() ? NAN : w.gapeMm[w.gapeMm.size() / 2];
  measureSag(target, surface, positions, held, w);
  return w;
}

} // namespace incise::scenarios
