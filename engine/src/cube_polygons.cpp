#include "cube_polygons.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <mutex>
#include <numeric>
#include <stdexcept>

namespace incise::engine::mc {
namespace {

constexpr std::array<std::array<int, 4>, 6> kFaceCorners{{
    {0, 4, 6, 2}, // x = 0, seen from -x
    {1, 3, 7, 5}, // x = 1
    {0, 1, 5, 4}, // y = 0
    {2, 6, 7, 3}, // y = 1
    {0, 2, 3, 1}, // z = 0
    {4, 5, 7, 6}, // z = 1
}};

Eigen::Vector3d midpointOf(int ref) {
  if (ref < 8)
    return Eigen::Vector3d(ref & 1, ref >> 1 & 1, ref >> 2 & 1);
  const auto c = edgeCorners(ref - 8);
  return 0.5 * (midpointOf(c[0]) + midpointOf(c[1]));
}

/// Smallest angle of triangle (a, b, c) in the midpoint geometry: the ear score.
double minAngle(int a, int b, int c) {
  const Eigen::Vector3d p[3] = {midpointOf(a), midpointOf(b), midpointOf(c)};
  double best = M_PI;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d u = p[(k + 1) % 3] - p[k], v = p[(k + 2) % 3] - p[k];
    const double nu = u.norm(), nv = v.norm();
    if (nu < 1e-12 || nv < 1e-12)
      return 0;
    best = std::min(best, std::acos(std::clamp(u.dot(v) / (nu * nv), -1.0, 1.0)));
  }
  return best;
}

/// Ear clipping with backtracking: best ear first, never a diagonal on a shared lower face.
bool triangulateCap(std::vector<int> loop, std::vector<std::array<int, 3>>& out) {
  const int n = int(loop.size());
  if (n == 3) {
    out.push_back({loop[0], loop[1], loop[2]});
    return true;
  }
  std::vector<std::pair<double, int>> ears;
  for (int i = 0; i < n; ++i) {
    const int a = loop[(i + n - 1) % n], c = loop[(i + 1) % n];
    if (faceMaskOf(a) & faceMaskOf(c) & 0x15)
      continue;
    ears.push_back({-minAngle(a, loop[i], c), i});
  }
  std::sort(ears.begin(), ears.end());
  for (const auto& [score, i] : ears) {
    const std::size_t mark = out.size();
    out.push_back({loop[(i + n - 1) % n], loop[i], loop[(i + 1) % n]});
    std::vector<int> rest = loop;
    rest.erase(rest.begin() + i);
    if (triangulateCap(rest, out))
      return true;
    out.resize(mark);
  }
  return false;
}

int findRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

} // namespace

std::array<int, 2> edgeCorners(int e) {
  const int axis = e / 4, j = e % 4;
  int low = 0;
  if (axis == 0)
    low = 2 * (j & 1) + 4 * (j >> 1);
  else if (axis == 1)
    low = (j & 1) + 4 * (j >> 1);
  else
    low = (j & 1) + 2 * (j >> 1);
  return {low, low + (1 << axis)};
}

std::array<int, 4> faceCorners(int f) { return kFaceCorners[f]; }

int faceMaskOf(int ref) {
  if (ref >= kCapCentreRef)
    return 0;
  int b = ref, skipAxis = -1;
  if (ref >= 8) {
    b = edgeCorners(ref - 8)[0];
    skipAxis = (ref - 8) / 4;
  }
  int mask = 0;
  for (int a = 0; a < 3; ++a)
    if (a != skipAxis)
      mask |= 1 << (2 * a + (b >> a & 1));
  return mask;
}

int edgeBetween(int a, int b) {
  const int diff = a ^ b;
  if (diff != 1 && diff != 2 && diff != 4)
    return -1;
  const int axis = diff == 1 ? 0 : diff == 2 ? 1 : 2;
  const int low = a < b ? a : b;
  const int x = low & 1, y = (low >> 1) & 1, z = (low >> 2) & 1;
  const int j = axis == 0 ? y + 2 * z : axis == 1 ? x + 2 * z : x + 2 * y;
  return 4 * axis + j;
}

std::uint8_t ambiguousFaces(std::uint8_t mask) {
  std::uint8_t out = 0;
  for (int f = 0; f < 6; ++f) {
    const auto& q = kFaceCorners[f];
    const bool i0 = mask >> q[0] & 1, i1 = mask >> q[1] & 1, i2 = mask >> q[2] & 1,
               i3 = mask >> q[3] & 1;
    if (i0 == i2 && i1 == i3 && i0 != i1)
      out |= std::uint8_t(1u << f);
  }
  return out;
}

CubeTemplate buildTemplate(std::uint8_t mask, std::uint8_t joined) {
  std::vector<Polygon> polys;
  auto addPolygon = [&](int face, const std::vector<int>& refs) {
    Polygon p;
    p.face = std::int8_t(face);
    p.count = std::uint8_t(refs.size());
    for (std::size_t k = 0; k < refs.size(); ++k)
      p.refs[k] = std::uint8_t(refs[k]);
    polys.push_back(p);
  };
  const std::uint8_t ambiguous = ambiguousFaces(mask);

  // Face polygons by marching squares: walk the face counter-clockwise, emitting inside
  // corners and crossing points; ambiguous faces split into two corner triangles unless the
  // asymptotic decider joined them.
  for (int f = 0; f < 6; ++f) {
    const auto& q = kFaceCorners[f];
    bool in[4];
    int insideCount = 0;
    for (int k = 0; k < 4; ++k) {
      in[k] = mask >> q[k] & 1;
      insideCount += in[k];
    }
    if (insideCount == 0)
      continue;
    auto crossing = [&](int k) { return 8 + edgeBetween(q[k], q[(k + 1) % 4]); };
    if ((ambiguous >> f & 1) && !(joined >> f & 1)) {
      for (int k = 0; k < 4; ++k)
        if (in[k])
          addPolygon(f, {crossing((k + 3) % 4), q[k], crossing(k)});
      continue;
    }
    std::vector<int> refs;
    for (int k = 0; k < 4; ++k) {
      if (in[k])
        refs.push_back(q[k]);
      if (in[k] != in[(k + 1) % 4])
        refs.push_back(crossing(k));
    }
    addPolygon(f, refs);
  }

  // Caps: each contour segment a->b of a face polygon is an edge b->a of a cap, so the caps
  // close the cells with the same orientation. Every crossing point starts one cap edge.
  std::array<int, kRefCount> capNext;
  capNext.fill(-1);
  for (const Polygon& p : polys)
    for (int k = 0; k < p.count; ++k) {
      const int a = p.refs[k], b = p.refs[(k + 1) % p.count];
      if (a >= 8 && b >= 8) {
        if (capNext[b] != -1)
          throw std::logic_error("marching cubes: crossing point starts two cap edges");
        capNext[b] = a;
      }
    }
  std::array<bool, kRefCount> used{};
  std::vector<std::vector<std::uint8_t>> capCentres;
  for (int start = 8; start < kCapCentreRef; ++start) {
    if (capNext[start] == -1 || used[start])
      continue;
    std::vector<int> loop;
    for (int r = start; !used[r]; r = capNext[r]) {
      if (capNext[r] == -1)
        throw std::logic_error("marching cubes: open contour loop");
      used[r] = true;
      loop.push_back(r);
    }
    std::vector<std::array<int, 3>> triangles;
    if (!triangulateCap(loop, triangles)) {
      triangles.clear();
      const int centre = kCapCentreRef + int(capCentres.size());
      capCentres.emplace_back(loop.begin(), loop.end());
      for (std::size_t k = 0; k < loop.size(); ++k)
        triangles.push_back({centre, loop[k], loop[(k + 1) % loop.size()]});
    }
    for (const auto& tri : triangles)
      addPolygon(-1, {tri[0], tri[1], tri[2]});
  }
  // Face polygons fan from their first corner, so their diagonals never join two crossing
  // points (the caps' diagonals do).
  for (Polygon& p : polys)
    if (p.face >= 0)
      for (int k = 0; k < p.count; ++k)
        if (p.refs[k] < 8) {
          p.apex = std::uint8_t(k);
          break;
        }

  // Pair every directed edge with its reverse: those pairs are alpha2, and the polygons they
  // join form the cells.
  std::map<std::pair<int, int>, std::pair<int, int>> edgeOwner; // (u, v) -> (polygon, k)
  for (int pi = 0; pi < int(polys.size()); ++pi)
    for (int k = 0; k < polys[pi].count; ++k) {
      const int u = polys[pi].refs[k], v = polys[pi].refs[(k + 1) % polys[pi].count];
      if (!edgeOwner.emplace(std::make_pair(u, v), std::make_pair(pi, k)).second)
        throw std::logic_error("marching cubes: directed edge used twice");
    }
  std::vector<int> parent(polys.size());
  std::iota(parent.begin(), parent.end(), 0);
  for (const auto& [uv, owner] : edgeOwner) {
    auto it = edgeOwner.find({uv.second, uv.first});
    if (it == edgeOwner.end())
      throw std::logic_error("marching cubes: edge without its reverse");
    parent[findRoot(parent, owner.first)] = findRoot(parent, it->second.first);
  }

  // Order polygons cell by cell (cells in order of their first polygon) and lay out darts.
  CubeTemplate t;
  t.capCentres = capCentres;
  std::vector<int> cellOf(polys.size(), -1), order;
  std::vector<int> rootCell(polys.size(), -1);
  for (int pi = 0; pi < int(polys.size()); ++pi) {
    const int r = findRoot(parent, pi);
    if (rootCell[r] == -1) {
      rootCell[r] = int(t.cells.size());
      t.cells.emplace_back();
    }
    cellOf[pi] = rootCell[r];
  }
  std::vector<int> newIndex(polys.size());
  std::uint16_t dart = 0;
  for (int c = 0; c < int(t.cells.size()); ++c) {
    Cell& cell = t.cells[c];
    cell.firstPolygon = std::uint16_t(t.polygons.size());
    cell.firstDart = dart;
    for (int pi = 0; pi < int(polys.size()); ++pi) {
      if (cellOf[pi] != c)
        continue;
      newIndex[pi] = int(t.polygons.size());
      Polygon p = polys[pi];
      p.firstDart = dart;
      for (int k = 0; k < p.count; ++k) {
        t.dartRef.push_back(p.refs[k]);
        t.dartRef.push_back(p.refs[(k + 1) % p.count]);
        if (p.refs[k] < 8)
          cell.cornerMask |= std::uint8_t(1u << p.refs[k]);
      }
      dart = std::uint16_t(dart + 2 * p.count);
      t.polygons.push_back(p);
    }
    cell.polygonCount = std::uint16_t(t.polygons.size() - cell.firstPolygon);
    cell.dartCount = std::uint16_t(dart - cell.firstDart);
  }
  t.dartCount = dart;
  t.alpha2.assign(dart, 0);
  for (const auto& [uv, owner] : edgeOwner) {
    const auto& rev = edgeOwner.at({uv.second, uv.first});
    const Polygon& p = t.polygons[newIndex[owner.first]];
    const Polygon& q = t.polygons[newIndex[rev.first]];
    // p's dart 2k sits at u, q's edge (v, u) has its dart 2m+1 at u.
    t.alpha2[p.firstDart + 2 * owner.second] = std::uint16_t(q.firstDart + 2 * rev.second + 1);
    t.alpha2[p.firstDart + 2 * owner.second + 1] = std::uint16_t(q.firstDart + 2 * rev.second);
  }
  return t;
}

const CubeTemplate& cubeTemplate(std::uint8_t mask, std::uint8_t joined) {
  static std::vector<CubeTemplate> table;
  static std::once_flag once;
  std::call_once(once, [] {
    table.resize(256 * 64);
    for (int m = 0; m < 256; ++m) {
      const std::uint8_t amb = ambiguousFaces(std::uint8_t(m));
      // Enumerate every subset of the ambiguous faces.
      for (int s = amb;; s = (s - 1) & amb) {
        table[m * 64 + s] = buildTemplate(std::uint8_t(m), std::uint8_t(s));
        if (s == 0)
          break;
      }
    }
  });
  return table[mask * 64 + (joined & ambiguousFaces(mask))];
}

} // namespace incise::engine::mc
