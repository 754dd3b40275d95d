// Cut walls kept apart (self_contact.h).
#include "incise/engine/self_contact.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <Eigen/Geometry>

#include "incise/engine/tissue_map.h"

namespace incise::engine {

namespace {

/// Where point @p p is against triangle @p tri: its outward unit normal, the signed distance
/// along it and the barycentric coordinates of the projection. False for a degenerate one.
bool project(const Eigen::Vector3d& p, const std::array<std::uint32_t, 3>& tri, const std::vector<Eigen::Vector3d>& x,
             Eigen::Vector3d& n, double& d, Eigen::Vector3d& bary) {
  const Eigen::Vector3d &a = x[tri[0]], &b = x[tri[1]], &q = x[tri[2]];
  n = (b - a).cross(q - a);
  const double area2 = n.squaredNorm();
  if (!(area2 > 0.0))
    return false;
  const double u = (b - p).cross(q - p).dot(n) / area2;
  const double w = (q - p).cross(a - p).dot(n) / area2;
  bary = {u, w, 1.0 - u - w};
  n /= std::sqrt(area2);
  d = n.dot(p - a);
  return true;
}

/// Where vertex @p c.p is against its triangle: the outward unit normal, the signed distance
/// along it and the barycentric coordinates of its projection. False for a degenerate
/// triangle or a projection outside it, the triangle grown by a tenth on each side: a vertex
/// on a wall's border (the skin, the wound's floor) sliding off the border of the other wall
/// is still held.
bool locate(const WallContact& c, const std::vector<Eigen::Vector3d>& x, Eigen::Vector3d& n, double& d,
            Eigen::Vector3d& bary) {
  if (!project(x[c.p], c.tri, x, n, d, bary))
    return false;
  const double slack = -0.1;
  if (bary.minCoeff() < slack)
    return false;
  // Push along the nearest point of the triangle, not outside it.
  bary = bary.cwiseMax(0.0);
  bary /= bary.sum();
  return true;
}

/// One contact's inverse-mass weights: the vertex's and its triangle corners' times their
/// barycentric coordinates; the sum of the squares (0: nothing can move).
struct Weights {
  double p = 0;
  std::array<double, 3> t{};
  double sum = 0;
};

Weights weightsOf(const WallContact& c, const Eigen::Vector3d& b, const std::vector<double>& masses,
                  const std::vector<std::uint8_t>& fixed) {
  const auto inverseMass = [&](std::uint32_t p) {
    return masses[p] > 0.0 && (p >= fixed.size() || !fixed[p]) ? 1.0 / masses[p] : 0.0;
  };
  Weights w;
  w.p = inverseMass(c.p);
  w.sum = w.p;
  for (int i = 0; i < 3; ++i) {
    w.t[std::size_t(i)] = inverseMass(c.tri[std::size_t(i)]) * b[i];
    w.sum += w.t[std::size_t(i)] * b[i];
  }
  return w;
}

/// Whether a vertex at signed distance @p d behind its triangle, whose outward normal is
/// @p n, is a penetration.
bool penetrates(const WallContact& c, const Eigen::Vector3d& n, double d, double depthMm) {
  const double front = -0.05 * depthMm; // a residual of the last projection still counts as in front
  return d < 0.0 && n.dot(c.facing) < 0.0 && (d >= -depthMm || (c.startSide >= front));
}

} // namespace

std::vector<WallContact> cutWallContacts(const SurfaceBvh& bvh, const std::vector<Eigen::Vector3d>& x,
                                         double reachMm, std::size_t* pairs) {
  std::vector<WallContact> contacts;
  std::size_t n = 0;
  const auto opposite = [](const BoundaryTriangle& a, const BoundaryTriangle& b) {
    return isCutWall(a.tag) && isCutWall(b.tag) && a.tag != b.tag;
  };
  for (const auto& [ra, rb] : bvh.selfCandidates(x, reachMm, opposite, true)) {
    const BoundaryTriangle &ta = bvh.triangle(ra), &tb = bvh.triangle(rb);
    ++n;
    // Only the vertices that can reach the other triangle within the step: nearer its plane
    // than the reach, and over it or beside it (within a triangle's size of it).
    const auto add = [&](std::uint32_t p, const BoundaryTriangle& t) {
      const std::array<std::uint32_t, 3>& k = t.particles;
      if (p == k[0] || p == k[1] || p == k[2])
        return;
      Eigen::Vector3d normal, bary;
      double side = 0;
      if (project(x[p], k, x, normal, side, bary) && std::abs(side) <= reachMm && bary.minCoeff() >= -1.0)
        contacts.push_back({p, k, side});
    };
    for (std::uint32_t p : ta.particles)
      add(p, tb);
    for (std::uint32_t p : tb.particles)
      add(p, ta);
  }
  std::sort(contacts.begin(), contacts.end());
  contacts.erase(std::unique(contacts.begin(), contacts.end()), contacts.end());
  // Each vertex's wall normal: the area-weighted sum of its own wall triangles' normals.
  std::vector<std::uint32_t> vertices;
  for (const WallContact& c : contacts)
    vertices.push_back(c.p);
  vertices.erase(std::unique(vertices.begin(), vertices.end()), vertices.end()); // contacts are sorted by p
  std::vector<Eigen::Vector3d> normal(vertices.size(), Eigen::Vector3d::Zero());
  for (const BoundaryTriangle& t : bvh.triangles()) {
    if (!isCutWall(t.tag))
      continue;
    const Eigen::Vector3d n = (x[t.particles[1]] - x[t.particles[0]]).cross(x[t.particles[2]] - x[t.particles[0]]);
    for (std::uint32_t p : t.particles) {
      const auto it = std::lower_bound(vertices.begin(), vertices.end(), p);
      if (it != vertices.end() && *it == p)
        normal[std::size_t(it - vertices.begin())] += n;
    }
  }
  for (WallContact& c : contacts)
    c.facing = normal[std::size_t(std::lower_bound(vertices.begin(), vertices.end(), c.p) - vertices.begin())].normalized();
  if (pairs)
    *pairs = n;
  return contacts;
}

void projectWallContacts(const std::vector<WallContact>& contacts, std::vector<Eigen::Vector3d>& x,
                         const std::vector<double>& masses, const std::vector<std::uint8_t>& fixed, double depthMm,
                         int passes, SelfContactResult& result, std::vector<std::uint32_t>* held) {
  if (contacts.empty())
    return;
  std::size_t found = 0;
  const double settled = 1e-3 * depthMm; // a pass whose deepest vertex is this close ends them
  // After the first pass, only the contacts whose vertex or corners the last pass moved.
  std::vector<std::uint8_t> moved(x.size(), 1), next(x.size(), 0);
  for (int pass = 0; pass < std::max(1, passes); ++pass) {
    double deepest = 0;
    for (const WallContact& c : contacts) {
      if (!moved[c.p] && !moved[c.tri[0]] && !moved[c.tri[1]] && !moved[c.tri[2]])
        continue;
      Eigen::Vector3d n, b;
      double d = 0;
      if (!locate(c, x, n, d, b) || !penetrates(c, n, d, depthMm))
        continue;
      deepest = std::max(deepest, -d);
      if (pass == 0) {
        ++found;
        result.maxPenetrationMm = std::max(result.maxPenetrationMm, -d);
      }
      const Weights w = weightsOf(c, b, masses, fixed);
      if (!(w.sum > 0.0))
        continue;
      const double lambda = -d / w.sum;
      x[c.p] += lambda * w.p * n;
      for (int i = 0; i < 3; ++i)
        x[c.tri[std::size_t(i)]] -= lambda * w.t[std::size_t(i)] * n;
      next[c.p] = next[c.tri[0]] = next[c.tri[1]] = next[c.tri[2]] = 1;
      if (held) {
        held->push_back(c.p);
        held->insert(held->end(), c.tri.begin(), c.tri.end());
      }
    }
    if (deepest < settled)
      break;
    moved.swap(next);
    std::fill(next.begin(), next.end(), 0);
  }
  result.contacts = std::max(result.contacts, found);
}

void settleWallContacts(const std::vector<WallContact>& contacts, const std::vector<Eigen::Vector3d>& x,
                        std::vector<Eigen::Vector3d>& v, const std::vector<double>& masses,
                        const std::vector<std::uint8_t>& fixed, double depthMm) {
  const double onWall = 1e-6 * depthMm;
  for (const WallContact& c : contacts) {
    Eigen::Vector3d n, b;
    double d = 0;
    if (!locate(c, x, n, d, b) || d > onWall || (d < 0.0 && !penetrates(c, n, d, depthMm)) || n.dot(c.facing) >= 0.0)
      continue;
    const Eigen::Vector3d vt = b[0] * v[c.tri[0]] + b[1] * v[c.tri[1]] + b[2] * v[c.tri[2]];
    const double approach = n.dot(v[c.p] - vt);
    const Weights w = weightsOf(c, b, masses, fixed);
    if (approach >= 0.0 || !(w.sum > 0.0))
      continue;
    const double lambda = -approach / w.sum;
    v[c.p] += lambda * w.p * n;
    for (int i = 0; i < 3; ++i)
      v[c.tri[std::size_t(i)]] -= lambda * w.t[std::size_t(i)] * n;
  }
}

} // namespace incise::engine
