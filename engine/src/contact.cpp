#include "incise/engine/contact.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

namespace incise::engine {

namespace {

/// Where a particle's path meets a box, in the box's frame.
struct PathHit {
  bool hit = false;
  bool startedInside = false;
  int axis = 0;      ///< the face's axis
  double side = 1.0; ///< the face's side along it, +1 or -1
};

bool insideBox(const Eigen::Vector3d& q, const Eigen::Vector3d& h) { return (q.array().abs() < h.array()).all(); }

/// The face of the box (half extents @p h) through which the segment qs -> qe enters it.
PathHit firstFace(const Eigen::Vector3d& qs, const Eigen::Vector3d& qe, const Eigen::Vector3d& h) {
  PathHit r;
  if (insideBox(qs, h)) {
    // Already inside at the start (tissue placed in an instrument, or a particle left on a
    // face by rounding): it stays out by the face nearest to where it was, unless it left
    // the box by another face of its own accord.
    r.startedInside = true;
    (h - qs.cwiseAbs()).minCoeff(&r.axis);
    r.side = qs[r.axis] >= 0 ? 1.0 : -1.0;
    bool leftSideways = false;
    for (int b = 0; b < 3; ++b)
      leftSideways = leftSideways || (b != r.axis && std::abs(qe[b]) >= h[b]);
    r.hit = r.side * qe[r.axis] < h[r.axis] && !leftSideways;
    return r;
  }
  double tIn = -std::numeric_limits<double>::infinity(), tOut = std::numeric_limits<double>::infinity();
  const Eigen::Vector3d d = qe - qs;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-15) {
      if (std::abs(qs[a]) >= h[a])
        return r;
      continue;
    }
    double t0 = (-h[a] - qs[a]) / d[a], t1 = (h[a] - qs[a]) / d[a];
    if (t0 > t1)
      std::swap(t0, t1);
    if (t0 > tIn) {
      tIn = t0;
      r.axis = a;
      r.side = qs[a] > 0 ? 1.0 : -1.0;
    }
    tOut = std::min(tOut, t1);
  }
  r.hit = tIn < tOut && tIn <= 1.0 && tIn >= 0.0;
  return r;
}

} // namespace

double boxSignedDistance(const Eigen::Vector3d& p, const ObstaclePose& pose, const Eigen::Vector3d& halfExtents) {
  const Eigen::Vector3d q = (pose.axes.transpose() * (p - pose.centre)).cwiseAbs() - halfExtents;
  const double outside = q.cwiseMax(0.0).norm();
  return outside > 0 ? outside : q.maxCoeff();
}

namespace {

/// One particle's contact with one box, found before any is resolved.
struct Touch {
  std::uint32_t p = 0;
  Eigen::Vector3d qs, qe; ///< start and end places in the box's frames
  PathHit hit;
  bool swept = false;     ///< the path went beyond the opposite face: it would have tunnelled
};

/// Puts one touching particle on the box's face and takes the approach out of its
/// velocity; returns the velocity change.
Eigen::Vector3d settle(const Touch& t, const Obstacle& ob, double dt, Eigen::Vector3d& x, Eigen::Vector3d& v) {
  const Eigen::Vector3d& h = ob.halfExtents;
  const int a = t.hit.axis;
  const double side = t.hit.side;
  // A hair beyond the face, so that rounding cannot put it inside at the next step.
  Eigen::Vector3d q = t.qe;
  q[a] = side * (h[a] + 1e-9 * h.maxCoeff());
  // Coulomb friction on the slide along the face over the step: it sticks while the slide
  // is within mu times the normal correction.
  const double pushed = std::abs(q[a] - t.qe[a]);
  Eigen::Vector3d slide = q - t.qs;
  slide[a] = 0.0;
  const double len = slide.norm();
  if (len > 0.0)
    q -= slide * (std::min(len, ob.friction * pushed) / len);
  x = ob.end.centre + ob.end.axes * q;
  // The velocity: the box's where the particle is, along the normal; the tangential speed
  // relative to the box cut by mu times the normal speed change.
  const Eigen::Vector3d vBox = (x - (ob.start.centre + ob.start.axes * q)) / dt;
  const Eigen::Vector3d n = ob.end.axes.col(a) * side;
  Eigen::Vector3d rel = v - vBox;
  const double vn = rel.dot(n);
  const Eigen::Vector3d before = v;
  if (vn < 0.0) {
    rel -= vn * n;
    const Eigen::Vector3d vt = rel - rel.dot(n) * n;
    const double vtLen = vt.norm();
    if (vtLen > 0.0)
      rel -= vt * (std::min(vtLen, ob.friction * -vn) / vtLen);
  }
  v = vBox + rel;
  return v - before;
}

} // namespace

ContactResult resolveContacts(std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>& v,
                              const std::vector<Eigen::Vector3d>& xStart, const std::vector<double>& masses,
                              const std::vector<std::uint8_t>& fixed, const std::vector<std::uint32_t>& candidates,
                              const std::vector<Obstacle>& obstacles, double dt,
                              const std::vector<Eigen::Vector3d>* normals) {
  ContactResult out;
  out.impulse.assign(obstacles.size(), Eigen::Vector3d::Zero());
  std::vector<Touch> touches;
  for (std::size_t o = 0; o < obstacles.size(); ++o) {
    const Obstacle& ob = obstacles[o];
    const Eigen::Vector3d& h = ob.halfExtents;
    touches.clear();
    for (std::uint32_t p : candidates) {
      if (masses[p] <= 0.0 || (p < fixed.size() && fixed[p]))
        continue;
      Touch t;
      t.p = p;
      t.qs = ob.start.axes.transpose() * (xStart[p] - ob.start.centre);
      t.qe = ob.end.axes.transpose() * (x[p] - ob.end.centre);
      t.hit = firstFace(t.qs, t.qe, h);
      if (!t.hit.hit)
        continue;
      t.swept = !insideBox(t.qe, h);
      // Only a surface that faces the box can touch it: a particle on the far side of the
      // tissue (its outward normal along the face's) is held off by the tissue in between.
      if (normals && (*normals)[p].dot(ob.end.axes.col(t.hit.axis) * t.hit.side) >= 0.0)
        continue;
      touches.push_back(t);
    }
    for (const Touch& t : touches) {
      ++out.contacts;
      out.startedInside += t.hit.startedInside;
      const int a = t.hit.axis;
      if (t.swept)
        ++out.crossings;
      else
        out.maxPenetrationMm = std::max(out.maxPenetrationMm, h[a] - t.hit.side * t.qe[a]);
      out.impulse[o] += masses[t.p] * settle(t, ob, dt, x[t.p], v[t.p]);
      out.touched.push_back(t.p);
    }
  }
  return out;
}

} // namespace incise::engine

namespace incise::engine {

namespace {

/// Overlap of the simplex @p pts (2: a segment, 3: a triangle; world mm) with a box along
/// the separating axis of least overlap; @p push receives the separating translation.
double simplexBoxOverlap(const Eigen::Vector3d* pts, int n, const ObstaclePose& pose, const Eigen::Vector3d& h,
                         Eigen::Vector3d* push) {
  // In the box's frame, where it is axis-aligned about the origin.
  std::array<Eigen::Vector3d, 3> t;
  for (int k = 0; k < n; ++k)
    t[std::size_t(k)] = pose.axes.transpose() * (pts[k] - pose.centre);
  std::array<Eigen::Vector3d, 3> edges;
  const int ne = n == 2 ? 1 : 3;
  for (int k = 0; k < ne; ++k)
    edges[std::size_t(k)] = t[std::size_t((k + 1) % n)] - t[std::size_t(k)];
  std::array<Eigen::Vector3d, 13> axes;
  std::size_t na = 0;
  for (int a = 0; a < 3; ++a)
    axes[na++] = Eigen::Vector3d::Unit(a);
  if (n == 3)
    axes[na++] = edges[0].cross(edges[1]);
  for (int a = 0; a < 3; ++a)
    for (int k = 0; k < ne; ++k)
      axes[na++] = Eigen::Vector3d::Unit(a).cross(edges[std::size_t(k)]);
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d bestMove = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < na; ++i) {
    const double len = axes[i].norm();
    if (len < 1e-12)
      continue;
    const Eigen::Vector3d L = axes[i] / len;
    const double r = h.dot(L.cwiseAbs());
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int k = 0; k < n; ++k) {
      const double d = L.dot(t[std::size_t(k)]);
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
    if (hi <= -r || lo >= r)
      return 0.0;
    // Moving the simplex by -(hi + r) L or by (r - lo) L separates them along L.
    const double down = hi + r, up = r - lo;
    if (std::min(down, up) < best) {
      best = std::min(down, up);
      bestMove = down < up ? Eigen::Vector3d(-down * L) : Eigen::Vector3d(up * L);
    }
  }
  if (push)
    *push = pose.axes * bestMove;
  return best;
}

/// Moves the particles @p ids (a segment or a triangle) off a box by @p push; their
/// velocity along it, relative to the box, stops approaching.
template <std::size_t N>
void pushOff(const std::array<std::uint32_t, N>& ids, const Eigen::Vector3d& push, const Obstacle& ob,
             const std::vector<double>& masses, const std::vector<std::uint8_t>& fixed, double dt,
             std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>& v, Eigen::Vector3d& impulse) {
  const Eigen::Vector3d n = push.normalized();
  // Each corner goes just beyond the box's supporting plane across n (a hair further, so
  // the next test finds them apart); corners already beyond it, as one lying on the face,
  // stay, so a shape that wraps a box's edge is not ratcheted ahead of it step after step.
  const Eigen::Vector3d& h = ob.halfExtents;
  const double support = n.dot(ob.end.centre) + h.dot((ob.end.axes.transpose() * n).cwiseAbs()) + 1e-9 * h.maxCoeff();
  for (std::uint32_t p : ids) {
    if (masses[p] <= 0.0 || (p < fixed.size() && fixed[p]))
      continue;
    const double short_ = support - n.dot(x[p]);
    if (short_ <= 0.0)
      continue;
    // The box's velocity at the particle's place in the box's frame.
    const Eigen::Vector3d local = ob.end.axes.transpose() * (x[p] - ob.end.centre);
    const Eigen::Vector3d vBox = (x[p] - (ob.start.centre + ob.start.axes * local)) / dt;
    x[p] += short_ * n;
    const double vn = (v[p] - vBox).dot(n);
    if (vn < 0.0) {
      impulse -= masses[p] * vn * n;
      v[p] -= vn * n;
    }
  }
}

/// The translation that takes the shape @p pts (end positions) off the box by the nearest of
/// the faces whose outer side its centroid @p c0 was on at the step's start (in the start
/// pose's frame), so a shape is never pushed through to the other side; the least push
/// among them. A centroid that started inside leaves by the shortest separating translation.
template <std::size_t N>
Eigen::Vector3d separation(const std::array<Eigen::Vector3d, N>& pts, const Eigen::Vector3d& c0, const Obstacle& ob) {
  const Eigen::Vector3d& h = ob.halfExtents;
  const Eigen::Vector3d qs = ob.start.axes.transpose() * (c0 - ob.start.centre);
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d push = Eigen::Vector3d::Zero();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(qs[a]) < h[a])
      continue; // not outside this pair of faces
    const double side = qs[a] >= 0.0 ? 1.0 : -1.0;
    double depth = 0.0; // how far the shape's farthest point is past the face, inwards
    for (const Eigen::Vector3d& p : pts)
      depth = std::max(depth, h[a] - side * ob.end.axes.col(a).dot(p - ob.end.centre));
    if (depth < best) {
      best = depth;
      push = ob.end.axes.col(a) * (side * depth);
    }
  }
  if (!std::isfinite(best))
    simplexBoxOverlap(pts.data(), int(N), ob.end, h, &push);
  return push;
}

template <std::size_t N>
std::size_t pushShapesOff(const std::vector<std::array<std::uint32_t, N>>& shapes, const Obstacle& ob,
                          const std::vector<Eigen::Vector3d>& xStart, const std::vector<double>& masses,
                          const std::vector<std::uint8_t>& fixed, double dt, std::vector<Eigen::Vector3d>& x,
                          std::vector<Eigen::Vector3d>& v, Eigen::Vector3d& impulse) {
  std::size_t count = 0;
  for (const auto& ids : shapes) {
    std::array<Eigen::Vector3d, N> pts;
    Eigen::Vector3d c0 = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < N; ++k) {
      pts[k] = x[ids[k]];
      c0 += xStart[ids[k]] / double(N);
    }
    if (simplexBoxOverlap(pts.data(), int(N), ob.end, ob.halfExtents, nullptr) <= 0.0)
      continue;
    pushOff(ids, separation(pts, c0, ob), ob, masses, fixed, dt, x, v, impulse);
    ++count;
  }
  return count;
}

} // namespace

double triangleBoxOverlap(const std::array<Eigen::Vector3d, 3>& tri, const ObstaclePose& pose,
                          const Eigen::Vector3d& h, Eigen::Vector3d* push) {
  return simplexBoxOverlap(tri.data(), 3, pose, h, push);
}

double segmentBoxOverlap(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const ObstaclePose& pose,
                         const Eigen::Vector3d& h, Eigen::Vector3d* push) {
  const Eigen::Vector3d pts[2] = {a, b};
  return simplexBoxOverlap(pts, 2, pose, h, push);
}

constexpr int kPasses = 4;

void resolveShapeContacts(std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>& v,
                          const std::vector<Eigen::Vector3d>& xStart, const std::vector<double>& masses,
                          const std::vector<std::uint8_t>& fixed,
                          const std::vector<std::array<std::uint32_t, 2>>& edges,
                          const std::vector<std::array<std::uint32_t, 3>>& triangles,
                          const std::vector<Obstacle>& obstacles, double dt, ContactResult& result) {
  if (result.impulse.size() < obstacles.size())
    result.impulse.resize(obstacles.size(), Eigen::Vector3d::Zero());
  for (int pass = 0; pass < kPasses; ++pass)
    for (std::size_t o = 0; o < obstacles.size(); ++o) {
      result.edgeContacts += pushShapesOff(edges, obstacles[o], xStart, masses, fixed, dt, x, v, result.impulse[o]);
      result.triangleContacts +=
          pushShapesOff(triangles, obstacles[o], xStart, masses, fixed, dt, x, v, result.impulse[o]);
    }
}

} // namespace incise::engine
