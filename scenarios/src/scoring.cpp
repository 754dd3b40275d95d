// Cut scoring: sampling, exact point-triangle distances, an AABB tree, surface distances,
// and the accuracy of an achieved cut against a planned incision. See scoring.h for the
// definitions; this file follows them literally.
#include "incise/scenarios/scoring.h"

#include "incise/engine/triangle_geometry.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <utility>

#include <Eigen/Geometry>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "incise/base/error.h"

namespace incise::scenarios {
namespace {

using Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Grain of the parallel loops over samples: large enough that scheduling costs little.
constexpr std::size_t kGrain = 512;

void validateSoup(const TriangleSoup& soup, const char* what) {
  const std::size_t nv = soup.vertices.size();
  for (std::size_t t = 0; t < soup.triangles.size(); ++t)
    for (std::uint32_t v : soup.triangles[t])
      if (v >= nv) {
        std::ostringstream msg;
        msg << what << ": triangle " << t << " refers to vertex " << v << " but the soup has "
            << nv << " vertices; fix the triangle indices";
        throw InputError(msg.str());
      }
  for (std::size_t v = 0; v < nv; ++v)
    if (!soup.vertices[v].allFinite()) {
      std::ostringstream msg;
      msg << what << ": vertex " << v << " is not finite; remove NaN/inf coordinates";
      throw InputError(msg.str());
    }
}

void requirePositive(double value, const char* key) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    std::ostringstream msg;
    msg << key << " = " << value << ": must be a finite number > 0";
    throw InputError(msg.str());
  }
}

double triangleArea(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  return 0.5 * (b - a).cross(c - a).norm();
}

// Squared distance from p to the box [lo, hi]; 0 inside.
double boxDistance2(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
  double d2 = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double e = std::max({lo[i] - p[i], 0.0, p[i] - hi[i]});
    d2 += e * e;
  }
  return d2;
}

// The samples of A, their distances to B and B's tree, kept for the accuracy pass.
struct ComparisonDetail {
  SurfaceSamples samplesA;
  std::vector<double> distA;
  TriangleBvh bvhB;
};

// Fills per-sample distances to the tree (parallel, fixed slots) and reduces them serially
// in sample order, so the sums do not depend on the thread count.
/// The smallest sample distance at which the cumulative weight of the samples sorted by
/// distance (ties by weight, so the order is fully determined) reaches @p fraction of the total.
double weightedPercentile(const std::vector<double>& dist, const std::vector<double>& weight,
                          double fraction) {
  std::vector<std::pair<double, double>> order;
  order.reserve(dist.size());
  double total = 0.0;
  for (std::size_t i = 0; i < dist.size(); ++i) {
    order.emplace_back(dist[i], weight[i]);
    total += weight[i];
  }
  if (order.empty())
    return 0.0;
  std::sort(order.begin(), order.end());
  const double target = fraction * total;
  double cum = 0.0;
  for (const auto& [d, w] : order) {
    cum += w;
    if (cum >= target)
      return d;
  }
  return order.back().first;
}

DirectedDistance measure(const SurfaceSamples& from, const std::vector<Vector3d>& corners,
                         const TriangleBvh& to, double tol, double fixedTol, double percentile,
                         std::vector<double>& dist) {
  const std::size_t n = from.points.size();
  dist.assign(n, kInf);
  DirectedDistance out;
  out.sampleCount = n;
  out.areaMm2 = std::accumulate(from.areas.begin(), from.areas.end(), 0.0);
  if (n == 0)
    return out;
  if (to.empty()) {
    out.maxMm = out.meanMm = out.rmsMm = kInf;
    return out;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      // Consecutive samples are close, so the last answer is a good hint;
                      // the distance does not depend on it.
                      std::uint32_t hint = TriangleBvh::Nearest::kNone;
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const auto hit = to.nearest(from.points[i], hint);
                        dist[i] = hit.distanceMm;
                        hint = hit.triangle;
                      }
                    });
  double sum = 0.0, sum2 = 0.0, wsum = 0.0, maxd = 0.0, within = 0.0, withinFixed = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = from.areas[i], d = dist[i];
    sum += w * d;
    sum2 += w * d * d;
    wsum += w;
    maxd = std::max(maxd, d);
    if (d <= tol)
      within += w;
    if (d <= fixedTol)
      withinFixed += w;
  }
  // Sample centroids sit inside their triangles; the corners complete the maximum (they have
  // no area, so the means and shares are unchanged).
  std::vector<double> cornerDist(corners.size(), 0.0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, corners.size(), kGrain),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      std::uint32_t hint = TriangleBvh::Nearest::kNone;
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const auto hit = to.nearest(corners[i], hint);
                        cornerDist[i] = hit.distanceMm;
                        hint = hit.triangle;
                      }
                    });
  for (double d : cornerDist)
    maxd = std::max(maxd, d);
  out.maxMm = maxd;
  out.meanMm = wsum > 0.0 ? sum / wsum : 0.0;
  out.rmsMm = wsum > 0.0 ? std::sqrt(sum2 / wsum) : 0.0;
  out.areaWithinMm2 = within;
  out.areaWithinFixedMm2 = withinFixed;
  out.p95Mm = weightedPercentile(dist, from.areas, percentile);
  return out;
}

// The vertices that some triangle uses, in vertex order.
std::vector<Vector3d> usedVertices(const TriangleSoup& soup) {
  std::vector<std::uint8_t> used(soup.vertices.size(), 0);
  for (const auto& t : soup.triangles)
    for (std::uint32_t v : t)
      used[v] = 1;
  std::vector<Vector3d> out;
  for (std::size_t v = 0; v < used.size(); ++v)
    if (used[v])
      out.push_back(soup.vertices[v]);
  return out;
}

double share(double part, double whole) {
  return whole > 0.0 ? std::clamp(part / whole, 0.0, 1.0) : 0.0;
}

SurfaceDistance compareImpl(const TriangleSoup& a, const TriangleSoup& b,
                            const DistanceOptions& options, ComparisonDetail* detail) {
  requirePositive(options.toleranceMm, "scoring tolerance_mm");
  if (options.spacingMm != 0.0)
    requirePositive(options.spacingMm, "scoring spacing_mm");
  if (!(options.percentile > 0.0 && options.percentile <= 1.0))
    throw InputError("scoring percentile = " + std::to_string(options.percentile) +
                     ": must lie in (0, 1], e.g. 0.95 for HD95");
  requirePositive(options.fixedToleranceMm, "scoring fixed tolerance_mm");
  validateSoup(a, "achieved cut");
  validateSoup(b, "reference surface");

  SurfaceDistance out;
  out.toleranceMm = options.toleranceMm;
  out.fixedToleranceMm = options.fixedToleranceMm;
  out.spacingMm = options.spacingMm > 0.0 ? options.spacingMm : options.toleranceMm / 4.0;

  ComparisonDetail local;
  ComparisonDetail& d = detail ? *detail : local;
  d.samplesA = sampleSurface(a, out.spacingMm, options.maxSubdivisions);
  const SurfaceSamples samplesB = sampleSurface(b, out.spacingMm, options.maxSubdivisions);
  d.bvhB = TriangleBvh(b);
  const TriangleBvh bvhA(a);

  std::vector<double> distB;
  out.achievedToReference = measure(d.samplesA, usedVertices(a), d.bvhB, options.toleranceMm,
                                    options.fixedToleranceMm, options.percentile, d.distA);
  out.referenceToAchieved = measure(samplesB, usedVertices(b), bvhA, options.toleranceMm,
                                    options.fixedToleranceMm, options.percentile, distB);
  const DirectedDistance& ab = out.achievedToReference;
  const DirectedDistance& ba = out.referenceToAchieved;

  if (a.empty() && b.empty()) {
    out.hausdorffMm = out.hd95Mm = out.meanMm = out.rmsMm = 0.0;
    out.completeness = out.precision = out.completenessFixed = out.precisionFixed = 1.0;
    return out;
  }
  if (a.empty() || b.empty()) {
    out.hausdorffMm = out.hd95Mm = out.meanMm = out.rmsMm = kInf;
    out.completeness = out.precision = out.completenessFixed = out.precisionFixed = 0.0;
    return out;
  }
  out.hausdorffMm = std::max(ab.maxMm, ba.maxMm);
  const double area = ab.areaMm2 + ba.areaMm2;
  if (area > 0.0) {
    out.meanMm = (ab.meanMm * ab.areaMm2 + ba.meanMm * ba.areaMm2) / area;
    out.rmsMm = std::sqrt((ab.rmsMm * ab.rmsMm * ab.areaMm2 + ba.rmsMm * ba.rmsMm * ba.areaMm2) /
                          area);
  } else {
    out.meanMm = std::max(ab.meanMm, ba.meanMm);
    out.rmsMm = std::max(ab.rmsMm, ba.rmsMm);
  }
  out.completeness = share(ba.areaWithinMm2, ba.areaMm2);
  out.precision = share(ab.areaWithinMm2, ab.areaMm2);

  out.completenessFixed = share(ba.areaWithinFixedMm2, ba.areaMm2);
  out.precisionFixed = share(ab.areaWithinFixedMm2, ab.areaMm2);
  // HD95: the larger of the two directed percentiles.
  out.hd95Mm = std::max(ab.p95Mm, ba.p95Mm);
  return out;
}

// Sutherland-Hodgman clip of a convex polygon (in any linear coordinates) against
// f(v) = v[axis] * sign - bound <= 0.
void clipPolygon(std::vector<Vector3d>& poly, int axis, double sign, double bound) {
  if (poly.empty())
    return;
  std::vector<Vector3d> out;
  out.reserve(poly.size() + 2);
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vector3d& p = poly[i];
    const Vector3d& q = poly[(i + 1) % poly.size()];
    const double fp = sign * p[axis] - bound, fq = sign * q[axis] - bound;
    if (fp <= 0.0)
      out.push_back(p);
    if ((fp < 0.0 && fq > 0.0) || (fp > 0.0 && fq < 0.0)) {
      const double t = fp / (fp - fq);
      out.push_back(p + t * (q - p));
    }
  }
  poly.swap(out);
}

// Local frame of one path segment: arc length along the segment, depth along the plan's depth
// direction (not orthogonalised against the segment, so a point of the planned surface, the
// path swept along that direction, has exactly its planned depth on a sloping path) and the
// sideways offset from the segment's plane. All three are linear in x.
struct SegmentFrame {
  Vector3d origin, tangent, inward, side;
  double arc0 = 0.0;
  double tt = 1.0, tw = 0.0, ww = 1.0, det = 1.0; // Gram matrix of (tangent, inward)
  void finish() {
    side = tangent.cross(inward).normalized();
    tt = tangent.dot(tangent);
    tw = tangent.dot(inward);
    ww = inward.dot(inward);
    det = tt * ww - tw * tw;
  }
  Vector3d local(const Vector3d& x) const {
    const Vector3d r = x - origin;
    const double rs = r.dot(side);
    const Vector3d q = r - rs * side; // in the span of tangent and inward
    const double qt = q.dot(tangent), qw = q.dot(inward);
    const double a = (ww * qt - tw * qw) / det;
    const double d = (tt * qw - tw * qt) / det;
    return {arc0 + a, d, rs};
  }
};

std::vector<Vector3d> inwardDirections(const PlannedIncision& plan) {
  const std::size_t n = plan.path.size();
  if (!plan.inward.empty() && plan.inward.size() != n)
    throw InputError("incision inward: " + std::to_string(plan.inward.size()) +
                     " directions for " + std::to_string(n) +
                     " path points; give one per point or none (then default_inward is used)");
  std::vector<Vector3d> dirs(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vector3d d = plan.inward.empty() ? plan.defaultInward : plan.inward[i];
    if (!d.allFinite() || d.norm() <= 1e-12)
      throw InputError("incision inward direction at point " + std::to_string(i) +
                       " is zero or not finite; give a unit vector into the tissue");
    dirs[i] = d.normalized();
  }
  return dirs;
}

std::vector<double> depths(const PlannedIncision& plan) {
  const std::size_t n = plan.path.size();
  if (plan.depthMm.size() != 1 && plan.depthMm.size() != n)
    throw InputError("incision depth_mm: " + std::to_string(plan.depthMm.size()) +
                     " values for " + std::to_string(n) +
                     " path points; give one value, or one per path point");
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = plan.depthMm.size() == 1 ? plan.depthMm[0] : plan.depthMm[i];
    requirePositive(out[i], "incision depth_mm");
  }
  return out;
}

void validatePath(const PlannedIncision& plan) {
  if (plan.path.size() < 2)
    throw InputError("incision path: needs at least 2 points, got " +
                     std::to_string(plan.path.size()));
  for (std::size_t i = 0; i < plan.path.size(); ++i) {
    if (!plan.path[i].allFinite())
      throw InputError("incision path point " + std::to_string(i) + " is not finite");
    if (i > 0 && (plan.path[i] - plan.path[i - 1]).norm() <= 1e-9)
      throw InputError("incision path points " + std::to_string(i - 1) + " and " +
                       std::to_string(i) + " coincide; remove repeated points");
  }
  requirePositive(plan.toleranceMm, "incision tolerance_mm");
}

} // namespace

double soupArea(const TriangleSoup& soup) {
  validateSoup(soup, "triangle soup");
  double area = 0.0;
  for (const auto& t : soup.triangles)
    area += triangleArea(soup.vertices[t[0]], soup.vertices[t[1]], soup.vertices[t[2]]);
  return area;
}

SurfaceSamples sampleSurface(const TriangleSoup& soup, double spacingMm, int maxSubdivisions) {
  requirePositive(spacingMm, "sampling spacing_mm");
  if (maxSubdivisions < 1)
    throw InputError("sampling max_subdivisions = " + std::to_string(maxSubdivisions) +
                     ": must be >= 1");
  validateSoup(soup, "triangle soup");
  const std::size_t nt = soup.triangles.size();
  std::vector<std::size_t> offsets(nt + 1, 0);
  std::vector<int> ks(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& tri = soup.triangles[t];
    const Vector3d &a = soup.vertices[tri[0]], &b = soup.vertices[tri[1]],
                   &c = soup.vertices[tri[2]];
    const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const double k = std::ceil(longest / spacingMm);
    ks[t] = static_cast<int>(std::clamp(k, 1.0, static_cast<double>(maxSubdivisions)));
    offsets[t + 1] = offsets[t] + static_cast<std::size_t>(ks[t]) * ks[t];
  }
  SurfaceSamples out;
  out.points.resize(offsets[nt]);
  out.areas.resize(offsets[nt]);
  out.triangles.resize(offsets[nt]);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nt, 256),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t t = r.begin(); t != r.end(); ++t) {
      const auto& tri = soup.triangles[t];
      const Vector3d& a = soup.vertices[tri[0]];
      const Vector3d e1 = soup.vertices[tri[1]] - a, e2 = soup.vertices[tri[2]] - a;
      const int k = ks[t];
      const double w = 0.5 * e1.cross(e2).norm() / (double(k) * k);
      std::size_t s = offsets[t];
      auto emit = [&](double u, double v) {
        out.points[s] = a + (u / k) * e1 + (v / k) * e2;
        out.areas[s] = w;
        out.triangles[s] = static_cast<std::uint32_t>(t);
        ++s;
      };
      // Upright sub-triangles (i, j) with i + j <= k - 1, then inverted ones with i + j <= k - 2.
      for (int i = 0; i < k; ++i)
        for (int j = 0; i + j <= k - 1; ++j)
          emit(i + 1.0 / 3.0, j + 1.0 / 3.0);
      for (int i = 0; i < k; ++i)
        for (int j = 0; i + j <= k - 2; ++j)
          emit(i + 2.0 / 3.0, j + 2.0 / 3.0);
    }
  });
  return out;
}

Vector3d closestPointOnTriangle(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                                const Vector3d& c) {
  return engine::closestPointOnTriangle(p, a, b, c);
}

double pointTriangleDistance(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                             const Vector3d& c) {
  return (closestPointOnTriangle(p, a, b, c) - p).norm();
}

TriangleBvh::TriangleBvh(const TriangleSoup& soup) {
  validateSoup(soup, "triangle soup");
  const std::size_t nt = soup.triangles.size();
  if (nt == 0)
    return;
  std::vector<std::uint32_t> ids(nt);
  std::iota(ids.begin(), ids.end(), 0u);
  std::vector<Vector3d> centroid(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& tri = soup.triangles[t];
    centroid[t] = (soup.vertices[tri[0]] + soup.vertices[tri[1]] + soup.vertices[tri[2]]) / 3.0;
  }
  nodes_.reserve(nt / 2 + 1);
  constexpr std::size_t kLeaf = 4;
  // Recursive median split; a balanced tree, so the depth stays near log2(n / 4).
  struct Builder {
    const TriangleSoup& soup;
    std::vector<std::uint32_t>& ids;
    const std::vector<Vector3d>& centroid;
    std::vector<Node>& nodes;
    std::uint32_t build(std::size_t begin, std::size_t end) {
      const auto index = static_cast<std::uint32_t>(nodes.size());
      nodes.emplace_back();
      Vector3d lo = Vector3d::Constant(kInf), hi = Vector3d::Constant(-kInf);
      Vector3d clo = lo, chi = hi;
      for (std::size_t i = begin; i < end; ++i) {
        for (std::uint32_t v : soup.triangles[ids[i]]) {
          lo = lo.cwiseMin(soup.vertices[v]);
          hi = hi.cwiseMax(soup.vertices[v]);
        }
        clo = clo.cwiseMin(centroid[ids[i]]);
        chi = chi.cwiseMax(centroid[ids[i]]);
      }
      nodes[index].lo = lo;
      nodes[index].hi = hi;
      if (end - begin <= kLeaf) {
        nodes[index].first = static_cast<std::uint32_t>(begin);
        nodes[index].count = static_cast<std::uint32_t>(end - begin);
        return index;
      }
      int axis = 0;
      (chi - clo).maxCoeff(&axis);
      const std::size_t mid = begin + (end - begin) / 2;
      // Ties are broken by triangle id so the split does not depend on the sort's whims.
      std::nth_element(ids.begin() + begin, ids.begin() + mid, ids.begin() + end,
                       [&](std::uint32_t x, std::uint32_t y) {
                         const double cx = centroid[x][axis], cy = centroid[y][axis];
                         return cx < cy || (cx == cy && x < y);
                       });
      build(begin, mid);
      const std::uint32_t right = build(mid, end);
      nodes[index].first = right;
      nodes[index].count = 0;
      return index;
    }
  };
  Builder{soup, ids, centroid, nodes_}.build(0, nt);
  triIds_ = ids;
  slotOf_.resize(nt);
  for (std::size_t i = 0; i < nt; ++i)
    slotOf_[ids[i]] = static_cast<std::uint32_t>(i);
  corners_.resize(nt);
  for (std::size_t i = 0; i < nt; ++i) {
    const auto& tri = soup.triangles[ids[i]];
    corners_[i] = {soup.vertices[tri[0]], soup.vertices[tri[1]], soup.vertices[tri[2]]};
  }
}

TriangleBvh::Nearest TriangleBvh::nearest(const Vector3d& p, double maxDistanceMm) const {
  if (nodes_.empty())
    return {};
  return search(p, std::isfinite(maxDistanceMm) ? maxDistanceMm * maxDistanceMm : kInf,
                Nearest::kNone);
}

TriangleBvh::Nearest TriangleBvh::nearest(const Vector3d& p, std::uint32_t hintTriangle) const {
  if (nodes_.empty())
    return {};
  if (hintTriangle >= slotOf_.size())
    return search(p, kInf, Nearest::kNone);
  const std::uint32_t slot = slotOf_[hintTriangle];
  const auto& c = corners_[slot];
  // Slightly above the hint's own distance, so the hint itself is found again by the search
  // and the returned point comes from the same code path.
  const double d2 = (closestPointOnTriangle(p, c[0], c[1], c[2]) - p).squaredNorm();
  return search(p, std::nextafter(d2, kInf), Nearest::kNone);
}

TriangleBvh::Nearest TriangleBvh::search(const Vector3d& p, double best2,
                                         std::uint32_t slot) const {
  Nearest best;
  // A balanced tree is at most ~log2(n) deep and the stack holds one pending node a level.
  std::array<std::uint32_t, 128> stack;
  std::size_t top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (boxDistance2(p, node.lo, node.hi) >= best2)
      continue;
    if (node.count > 0) {
      for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
        const auto& c = corners_[i];
        const Vector3d q = closestPointOnTriangle(p, c[0], c[1], c[2]);
        const double d2 = (q - p).squaredNorm();
        if (d2 < best2) {
          best2 = d2;
          slot = i;
          best.point = q;
        }
      }
      continue;
    }
    const std::uint32_t left = static_cast<std::uint32_t>(&node - nodes_.data()) + 1;
    const std::uint32_t right = node.first;
    const double dl = boxDistance2(p, nodes_[left].lo, nodes_[left].hi);
    const double dr = boxDistance2(p, nodes_[right].lo, nodes_[right].hi);
    // Visit the nearer child first (pushed last); the farther one is often pruned.
    if (dl <= dr) {
      if (dr < best2) stack[top++] = right;
      if (dl < best2) stack[top++] = left;
    } else {
      if (dl < best2) stack[top++] = left;
      if (dr < best2) stack[top++] = right;
    }
  }
  if (slot != Nearest::kNone) {
    best.triangle = triIds_[slot];
    best.distanceMm = std::sqrt(best2);
  }
  return best;
}

SurfaceDistance compareSurfaces(const TriangleSoup& achieved, const TriangleSoup& reference,
                                const DistanceOptions& options) {
  return compareImpl(achieved, reference, options, nullptr);
}

SurfaceDistance scoreFidelity(const TriangleSoup& achieved, const TriangleSoup& swept,
                              const DistanceOptions& options) {
  return compareImpl(achieved, swept, options, nullptr);
}

bool depthDirectionCrosses(const Vector3d& segment, const Vector3d& direction) {
  return segment.cross(direction).norm() >= std::sin(10.0 * M_PI / 180.0) * segment.norm() * direction.norm();
}

double pathLengthMm(const std::vector<Vector3d>& path) {
  double len = 0.0;
  for (std::size_t i = 1; i < path.size(); ++i)
    len += (path[i] - path[i - 1]).norm();
  return len;
}

TriangleSoup buildPlannedSurface(const PlannedIncision& plan) {
  validatePath(plan);
  const std::vector<Vector3d> dirs = inwardDirections(plan);
  const std::vector<double> depth = depths(plan);
  TriangleSoup soup;
  const std::size_t n = plan.path.size();
  soup.vertices.reserve(2 * n);
  for (std::size_t i = 0; i < n; ++i) {
    soup.vertices.push_back(plan.path[i]);
    soup.vertices.push_back(plan.path[i] + depth[i] * dirs[i]);
  }
  for (std::uint32_t i = 0; i + 1 < n; ++i) {
    const std::uint32_t top0 = 2 * i, bot0 = 2 * i + 1, top1 = 2 * i + 2, bot1 = 2 * i + 3;
    soup.triangles.push_back({top0, bot0, top1});
    soup.triangles.push_back({top1, bot0, bot1});
  }
  return soup;
}

AccuracyResult scoreAccuracy(const TriangleSoup& achieved, const PlannedIncision& plan,
                             const std::vector<NoGoFaces>& noGo, const AccuracyOptions& options) {
  const TriangleSoup planned = buildPlannedSurface(plan); // validates the plan
  requirePositive(options.stationSpacingMm, "scoring station_spacing_mm");
  if (!std::isfinite(options.lengthDepthMm))
    throw InputError("scoring length_depth_mm must be finite");
  if (options.lateralWindowMm != 0.0)
    requirePositive(options.lateralWindowMm, "scoring lateral_window_mm");
  const double tol = plan.toleranceMm;
  const double window = options.lateralWindowMm > 0.0 ? options.lateralWindowMm : 3.0 * tol;

  AccuracyResult out;
  DistanceOptions dopt;
  dopt.toleranceMm = tol;
  dopt.spacingMm = options.spacingMm;
  dopt.percentile = options.percentile;
  dopt.maxSubdivisions = options.maxSubdivisions;
  ComparisonDetail detail;
  out.distance = compareImpl(achieved, planned, dopt, &detail);
  out.plannedAreaMm2 = out.distance.referenceToAchieved.areaMm2;
  out.achievedAreaMm2 = out.distance.achievedToReference.areaMm2;
  for (std::size_t i = 0; i < detail.distA.size(); ++i)
    if (!(detail.distA[i] <= tol))
      out.damageAreaMm2 += detail.samplesA.areas[i];

  // Path frames per segment.
  const std::vector<Vector3d> dirs = inwardDirections(plan);
  const std::vector<double> depth = depths(plan);
  const std::size_t nseg = plan.path.size() - 1;
  std::vector<SegmentFrame> frames(nseg);
  std::vector<double> arcs(plan.path.size(), 0.0);
  for (std::size_t j = 0; j < nseg; ++j) {
    SegmentFrame& f = frames[j];
    f.origin = plan.path[j];
    f.tangent = (plan.path[j + 1] - plan.path[j]).normalized();
    const Vector3d mean = dirs[j] + dirs[j + 1];
    if (!depthDirectionCrosses(f.tangent, mean))
      throw InputError("incision inward direction near path segment " + std::to_string(j) +
                       " is within 10 degrees of the path; give a depth direction across the "
                       "path");
    f.inward = mean.normalized();
    f.finish();
    f.arc0 = arcs[j];
    arcs[j + 1] = arcs[j] + (plan.path[j + 1] - plan.path[j]).norm();
  }
  const double length = arcs.back();
  out.plannedLengthMm = length;

  // Stations: centres of equal slabs that partition [0, length].
  const auto nst = static_cast<std::size_t>(
      std::max(1.0, std::round(length / options.stationSpacingMm)));
  const double slab = length / static_cast<double>(nst);
  DepthProfile& prof = out.profile;
  prof.arcMm.resize(nst);
  prof.plannedDepthMm.resize(nst);
  prof.achievedDepthMm.assign(nst, -kInf);
  prof.depthErrorMm.resize(nst);
  prof.lateralDeviationMm.assign(nst, 0.0);
  prof.hasCut.assign(nst, 0);
  prof.hasSamples.assign(nst, 0);
  for (std::size_t k = 0; k < nst; ++k) {
    const double s = (static_cast<double>(k) + 0.5) * slab;
    prof.arcMm[k] = s;
    const auto it = std::upper_bound(arcs.begin(), arcs.end(), s);
    const std::size_t j = std::min<std::size_t>(
        nseg - 1, static_cast<std::size_t>(std::max<std::ptrdiff_t>(0, (it - arcs.begin()) - 1)));
    const double u = std::clamp((s - arcs[j]) / (arcs[j + 1] - arcs[j]), 0.0, 1.0);
    prof.plannedDepthMm[k] = (1.0 - u) * depth[j] + u * depth[j + 1];
  }

  // Local coordinates (arc, depth, side) of every achieved triangle's corners, in the frame of
  // the segment nearest to its centroid. Parallel over triangles into fixed slots.
  const std::size_t nt = achieved.triangles.size();
  std::vector<std::array<Vector3d, 3>> local(nt);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nt, kGrain),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t t = r.begin(); t != r.end(); ++t) {
      const auto& tri = achieved.triangles[t];
      const Vector3d c = (achieved.vertices[tri[0]] + achieved.vertices[tri[1]] +
                          achieved.vertices[tri[2]]) / 3.0;
      const std::uint32_t ptri = detail.bvhB.nearest(c).triangle;
      const SegmentFrame& f = frames[std::min<std::size_t>(ptri / 2, nseg - 1)];
      for (int v = 0; v < 3; ++v)
        local[t][v] = f.local(achieved.vertices[tri[v]]);
    }
  });

  // Deepest cut per station and the achieved extent, by exact clipping (serial; max and min
  // do not depend on order anyway).
  double extentLo = kInf, extentHi = -kInf;
  std::vector<Vector3d> poly;
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& L = local[t];
    poly.assign(L.begin(), L.end());
    clipPolygon(poly, 2, 1.0, window);
    clipPolygon(poly, 2, -1.0, window);
    if (poly.empty())
      continue;
    const std::vector<Vector3d> inWindow = poly;
    clipPolygon(poly, 1, -1.0, -options.lengthDepthMm); // depth >= lengthDepthMm
    for (const Vector3d& v : poly) {
      extentLo = std::min(extentLo, v[0]);
      extentHi = std::max(extentHi, v[0]);
    }
    double slo = kInf, shi = -kInf;
    for (const Vector3d& v : inWindow) {
      slo = std::min(slo, v[0]);
      shi = std::max(shi, v[0]);
    }
    if (shi < 0.0 || slo > length)
      continue;
    const auto k0 = static_cast<std::size_t>(std::clamp(std::floor(slo / slab), 0.0, nst - 1.0));
    const auto k1 = static_cast<std::size_t>(std::clamp(std::floor(shi / slab), 0.0, nst - 1.0));
    for (std::size_t k = k0; k <= k1; ++k) {
      poly = inWindow;
      clipPolygon(poly, 0, -1.0, -(static_cast<double>(k) * slab));
      clipPolygon(poly, 0, 1.0, static_cast<double>(k + 1) * slab);
      if (poly.empty())
        continue;
      // A piece of zero extent along the path is a triangle that only touches this slab's
      // boundary: it belongs to the neighbour (so a cut ending exactly on a boundary does not
      // count in the next slab). A triangle across the path (zero extent itself) belongs to
      // the slab that holds it half-open, [lo, hi).
      double plo = kInf, phi = -kInf;
      for (const Vector3d& v : poly) {
        plo = std::min(plo, v[0]);
        phi = std::max(phi, v[0]);
      }
      const double flat = 1e-9 * slab;
      if (phi - plo <= flat &&
          (shi - slo > flat ||
           static_cast<std::size_t>(std::clamp(std::floor(plo / slab), 0.0, nst - 1.0)) != k))
        continue;
      for (const Vector3d& v : poly) {
        prof.hasCut[k] = 1;
        prof.achievedDepthMm[k] = std::max(prof.achievedDepthMm[k], v[1]);
      }
    }
  }
  out.achievedLengthMm = extentHi >= extentLo ? extentHi - extentLo : 0.0;

  // Sideways deviation per station from the samples, in sample order.
  std::vector<double> latSum(nst, 0.0), latW(nst, 0.0), latPlain(nst, 0.0);
  std::vector<std::size_t> latN(nst, 0);
  const SurfaceSamples& sa = detail.samplesA;
  for (std::size_t i = 0; i < sa.points.size(); ++i) {
    const std::uint32_t t = sa.triangles[i];
    const auto& tri = achieved.triangles[t];
    // The sample's local coordinates by linear interpolation of its triangle's corner frame.
    const Vector3d e1 = achieved.vertices[tri[1]] - achieved.vertices[tri[0]];
    const Vector3d e2 = achieved.vertices[tri[2]] - achieved.vertices[tri[0]];
    const Vector3d r = sa.points[i] - achieved.vertices[tri[0]];
    // Solve r = u e1 + v e2 in the least-squares sense (exact for points of the triangle).
    const double a11 = e1.dot(e1), a12 = e1.dot(e2), a22 = e2.dot(e2);
    const double det = a11 * a22 - a12 * a12;
    double u = 1.0 / 3.0, v = 1.0 / 3.0;
    if (det > 1e-300) {
      u = (a22 * e1.dot(r) - a12 * e2.dot(r)) / det;
      v = (a11 * e2.dot(r) - a12 * e1.dot(r)) / det;
    }
    const Vector3d q = local[t][0] + u * (local[t][1] - local[t][0]) +
                       v * (local[t][2] - local[t][0]);
    if (q[0] < 0.0 || q[0] > length)
      continue;
    const auto k = static_cast<std::size_t>(std::clamp(std::floor(q[0] / slab), 0.0, nst - 1.0));
    latSum[k] += sa.areas[i] * std::abs(q[2]);
    latW[k] += sa.areas[i];
    latPlain[k] += std::abs(q[2]);
    ++latN[k];
  }
  double errSum = 0.0, errAbsSum = 0.0, deepSum = 0.0, shallowSum = 0.0;
  out.depthError.maxMm = -kInf;
  out.depthError.minMm = kInf;
  for (std::size_t k = 0; k < nst; ++k) {
    if (latN[k] > 0) {
      prof.hasSamples[k] = 1;
      prof.lateralDeviationMm[k] = latW[k] > 0.0 ? latSum[k] / latW[k] : latPlain[k] / latN[k];
    }
    if (!prof.hasCut[k])
      prof.achievedDepthMm[k] = 0.0;
    const double e = prof.achievedDepthMm[k] - prof.plannedDepthMm[k];
    prof.depthErrorMm[k] = e;
    errSum += e;
    errAbsSum += std::abs(e);
    out.depthError.maxMm = std::max(out.depthError.maxMm, e);
    out.depthError.minMm = std::min(out.depthError.minMm, e);
    out.depthError.maxAbsMm = std::max(out.depthError.maxAbsMm, std::abs(e));
    if (e > kDepthDeadbandMm) {
      deepSum += e;
      ++out.depthError.tooDeepStations;
    } else if (e < -kDepthDeadbandMm) {
      shallowSum += e;
      ++out.depthError.tooShallowStations;
    }
  }
  out.depthError.stations = nst;
  const DepthError& de = out.depthError;
  out.depthError.tooDeepMm = de.tooDeepStations ? deepSum / double(de.tooDeepStations) : 0.0;
  out.depthError.tooShallowMm = de.tooShallowStations ? shallowSum / double(de.tooShallowStations) : 0.0;
  out.depthError.meanMm = errSum / static_cast<double>(nst);
  out.depthError.meanAbsMm = errAbsSum / static_cast<double>(nst);

  // No-go structures: the cutter tags the cut faces that lie in one.
  for (const NoGoFaces& s : noGo) {
    validateSoup(s.faces, ("no-go structure '" + s.name + "'").c_str());
    if (!s.creationTimesS.empty() && s.creationTimesS.size() != s.faces.triangles.size())
      throw InputError("no-go structure '" + s.name + "': " +
                       std::to_string(s.creationTimesS.size()) + " creation times for " +
                       std::to_string(s.faces.triangles.size()) +
                       " faces; give one per face or none");
    NoGoResult r;
    r.name = s.name;
    r.touched = !s.faces.empty();
    r.areaMm2 = soupArea(s.faces);
    for (double time : s.creationTimesS)
      if (std::isfinite(time))
        r.firstTimeS = std::min(r.firstTimeS, time);
    out.noGo.touched = out.noGo.touched || r.touched;
    out.noGo.areaMm2 += r.areaMm2;
    out.noGo.firstTimeS = std::min(out.noGo.firstTimeS, r.firstTimeS);
    out.noGoStructures.push_back(std::move(r));
  }
  out.score = cutScore(out);
  return out;
}

double cutScore(const AccuracyResult& r) {
  if (r.achievedAreaMm2 <= 0.0 && r.distance.achievedToReference.sampleCount == 0)
    return 0.0;
  const double tau = r.distance.toleranceMm;
  const double c = r.distance.completeness, p = r.distance.precision;
  const double eDev = std::min(1.0, r.distance.meanMm / tau); // inf -> 1
  const double eDep = std::min(1.0, r.depthError.meanAbsMm / tau);
  const double eDmg =
      r.plannedAreaMm2 > 0.0 ? std::min(1.0, r.damageAreaMm2 / r.plannedAreaMm2) : 1.0;
  double score = 100.0 * (0.30 * c + 0.20 * p + 0.20 * (1.0 - eDev) + 0.20 * (1.0 - eDep) +
                          0.10 * (1.0 - eDmg));
  if (r.noGo.touched)
    score = std::min(score, 40.0);
  return std::clamp(score, 0.0, 100.0);
}

namespace {
nlohmann::json finiteOrNull(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}
nlohmann::json toJson(const NoGoResult& r) {
  nlohmann::json j;
  if (!r.name.empty())
    j["name"] = r.name;
  j["touched"] = r.touched;
  j["area_mm2"] = r.areaMm2;
  j["first_time_s"] = finiteOrNull(r.firstTimeS);
  return j;
}
} // namespace

nlohmann::json toJson(const SurfaceDistance& d) {
  nlohmann::json j;
  j["hausdorff_mm"] = finiteOrNull(d.hausdorffMm);
  j["hd95_mm"] = finiteOrNull(d.hd95Mm);
  j["mean_mm"] = finiteOrNull(d.meanMm);
  j["rms_mm"] = finiteOrNull(d.rmsMm);
  j["completeness"] = d.completeness;
  j["precision"] = d.precision;
  j["completeness_fixed"] = d.completenessFixed;
  j["precision_fixed"] = d.precisionFixed;
  j["fixed_tolerance_mm"] = d.fixedToleranceMm;
  j["tolerance_mm"] = d.toleranceMm;
  j["spacing_mm"] = d.spacingMm;
  j["area_achieved_mm2"] = d.achievedToReference.areaMm2;
  j["area_reference_mm2"] = d.referenceToAchieved.areaMm2;
  return j;
}

nlohmann::json toJson(const AccuracyResult& r) {
  nlohmann::json j = toJson(r.distance);
  j["depth_error_mm"] = {{"mean", finiteOrNull(r.depthError.meanMm)},
                         {"max", finiteOrNull(r.depthError.maxMm)},
                         {"min", finiteOrNull(r.depthError.minMm)},
                         {"mean_abs", finiteOrNull(r.depthError.meanAbsMm)},
                         {"max_abs", finiteOrNull(r.depthError.maxAbsMm)},
                         {"too_deep", r.depthError.tooDeepMm},
                         {"too_shallow", r.depthError.tooShallowMm},
                         {"too_deep_stations", r.depthError.tooDeepStations},
                         {"too_shallow_stations", r.depthError.tooShallowStations},
                         {"stations", r.depthError.stations}};
  j["length_mm"] = {{"planned", r.plannedLengthMm}, {"achieved", r.achievedLengthMm}};
  j["damage_area_mm2"] = r.damageAreaMm2;
  j["planned_area_mm2"] = r.plannedAreaMm2;
  nlohmann::json noGo = toJson(r.noGo);
  noGo["structures"] = nlohmann::json::array();
  for (const NoGoResult& s : r.noGoStructures)
    noGo["structures"].push_back(toJson(s));
  j["no_go"] = noGo;
  j["score"] = r.score;
  const DepthProfile& p = r.profile;
  nlohmann::json prof;
  prof["arc_mm"] = p.arcMm;
  prof["planned_depth_mm"] = p.plannedDepthMm;
  nlohmann::json achieved = nlohmann::json::array(), error = nlohmann::json::array(),
                 lateral = nlohmann::json::array();
  for (std::size_t k = 0; k < p.arcMm.size(); ++k) {
    achieved.push_back(p.hasCut[k] ? finiteOrNull(p.achievedDepthMm[k]) : nlohmann::json(0.0));
    error.push_back(finiteOrNull(p.depthErrorMm[k]));
    lateral.push_back(p.hasSamples[k] ? finiteOrNull(p.lateralDeviationMm[k])
                                      : nlohmann::json(nullptr));
  }
  prof["achieved_depth_mm"] = achieved;
  prof["depth_error_mm"] = error;
  prof["lateral_deviation_mm"] = lateral;
  j["profile"] = prof;
  return j;
}

} // namespace incise::scenarios
