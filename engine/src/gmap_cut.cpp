// The cutter: face dissociation on the tissue map, with vertex, edge and face splits done by
// explicit dart surgery so every embedding (marks, attributes, flat arrays) stays in step.
// One of the few translation units that include CGAL.

#include "incise/engine/cutter.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>
#include <unordered_map>

#include <Eigen/Dense>

#include "csr_patch.h"
#include "incise/engine/triangle_geometry.h"
#include "tissue_map_impl.h"

namespace incise::engine {
namespace {

using gm::Dart;

/// Bucket key of a point in a uniform grid of step @p step.
std::int64_t bucketKey(int x, int y, int z) {
  return (std::int64_t(x & 0x1fffff) << 42) | (std::int64_t(y & 0x1fffff) << 21) | std::int64_t(z & 0x1fffff);
}

/// Segment p + t (q - p), t in [0, 1], against a triangle; returns t or a negative value.
double segmentTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const SweptTriangle& tri) {
  const Eigen::Vector3d d = q - p, e1 = tri[1] - tri[0], e2 = tri[2] - tri[0];
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-14 * d.norm() * e1.norm() * e2.norm())
    return -1;
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = p - tri[0];
  const double u = inv * s.dot(h);
  if (u < -1e-9 || u > 1 + 1e-9)
    return -1;
  const Eigen::Vector3d qv = s.cross(e1);
  const double v = inv * d.dot(qv);
  if (v < -1e-9 || u + v > 1 + 1e-9)
    return -1;
  const double t = inv * e2.dot(qv);
  return (t >= 0 && t <= 1) ? t : -1;
}

/// The runs of zeros (cut points) in the cyclic sequence of sides @p seq that lie between a
/// '+' and a '-' entry, as first and last positions. False when a '+' and a '-' entry are
/// neighbours (an edge crossing the cut without a point on it).
bool separatingRuns(const std::vector<int>& seq, std::vector<std::pair<std::size_t, std::size_t>>& runs) {
  runs.clear();
  const std::size_t n = seq.size();
  std::size_t start = n;
  for (std::size_t k = 0; k < n && start == n; ++k)
    if (seq[k] != 0)
      start = k;
  if (start == n)
    return true;
  int last = seq[start];
  std::size_t runFirst = n;
  for (std::size_t step = 1; step <= n; ++step) {
    const std::size_t k = (start + step) % n;
    if (seq[k] == 0) {
      if (runFirst == n)
        runFirst = k;
      continue;
    }
    if (seq[k] != last) {
      if (runFirst == n)
        return false;
      runs.push_back({runFirst, (k + n - 1) % n});
    }
    runFirst = n;
    last = seq[k];
  }
  return true;
}

/// The two cut points of a face that split it into a '+' and a '-' part: one in each of the
/// two runs of cut points between its '+' and '-' vertices (cyclic sides @p seq; @p across[k]
/// is the side of the face across the edge from position k to k + 1). Where a run holds
/// several cut points its edges lie on the cut, and each must go to the part on the side
/// opposite to the face across it (the cut leaves the cell's surface there), so the point is
/// where those faces change side. False when there are not two such runs, or a run's edges
/// do not say where (a face across on the cut or on both sides, or sides out of order).
bool pickCutPoints(const std::vector<int>& seq, const std::vector<int>& across, std::array<std::size_t, 2>& at) {
  std::vector<std::pair<std::size_t, std::size_t>> runs;
  if (!separatingRuns(seq, runs) || runs.size() != 2)
    return false;
  const std::size_t n = seq.size();
  for (std::size_t r = 0; r < 2; ++r) {
    const auto [first, last] = runs[r];
    const std::size_t len = (last + n - first) % n + 1;
    const int before = seq[(first + n - 1) % n];
    std::size_t pick = 0;
    while (pick + 1 < len && across[(first + pick) % n] == -before)
      ++pick;
    for (std::size_t e = pick; e + 1 < len; ++e)
      if (across[(first + e) % n] != before)
        return false;
    at[r] = (first + pick) % n;
  }
  return true;
}

} // namespace

/// Cells below this volume (in units of the lattice cell's) are not split again.
constexpr double kSliverVolume = 1e-4;

struct Cutter::Impl {
  TissueMap::Impl& m;
  gm::LCC& lcc;
  CutSettings settings;
  double h = 1;       ///< cell size
  double bucket = 2;  ///< grid step of both spatial indices

  std::vector<SweptTriangle> swept;
  std::vector<Eigen::Vector3d> sweptNormal; ///< unit normals, oriented consistently
  std::vector<std::uint32_t> sweptStep;     ///< the cut() call that added each triangle
  std::vector<Eigen::Vector3d> sweptLo, sweptHi; ///< bounding box of each triangle
  std::uint32_t stepCounter = 0;
  /// Only swept triangles from steps in [activeLo, activeHi] take part in side and crossing
  /// tests: one pass of the blade at a time (a later pass near an earlier cut is a new sheet).
  std::uint32_t activeLo = 0, activeHi = 0xffffffffu;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> sweptGrid;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> cellGrid;
  std::set<std::uint32_t> pending; ///< cells the front entered but did not cross
  /// Cells whose cut pattern was not supported at least once (counted once each, though a
  /// later step near them tries again).
  std::unordered_set<std::uint32_t> skippedOnce;

  std::vector<std::uint8_t> onCut;       ///< per particle: created on a cut surface
  /// Particle lists of the cells this step re-derived, not yet written into the body's CSR
  /// arrays (flushBody does that once per step; until then the body keeps the old lists,
  /// which the step's TopologyChange needs).
  std::unordered_map<std::uint32_t, std::vector<std::uint32_t>> rowEdits;
  /// Edges whose ends may have changed this step (ends re-read from the darts at flush).
  std::vector<std::uint32_t> dirtyEdges;
  /// Sizes of the body when the step began.
  std::uint32_t stepParticles = 0, stepCells = 0;

  /// Face neighbours of every cell (through sewn faces), for the pieces: read from the darts
  /// once, then only the rows of cells whose faces a cut changed, and of their former
  /// neighbours, are read again (a whole-map traversal per cut step would cost more than the
  /// physics step).
  struct Adjacency {
    bool built = false;
    std::vector<std::uint32_t> offsets{0}, data;
    detail::CsrSpare<std::uint32_t> spare;
    std::vector<std::uint32_t> stale; ///< cells whose alpha3 links changed since the last read
  };
  mutable Adjacency adjacency;
  /// Cells whose alpha3 links changed this step (their boundary faces did).
  std::vector<std::uint32_t> stepLinkCells;
  void faceLinksChanged(std::uint32_t c) {
    if (adjacency.built)
      adjacency.stale.push_back(c);
    stepLinkCells.push_back(c);
  }

  /// The distinct cells sewn to cell @p c, read from its darts.
  std::vector<std::uint32_t> neighboursFromDarts(std::uint32_t c) const {
    std::vector<std::uint32_t> out;
    if (!m.cellAlive[c])
      return out;
    for (Dart d : cellDarts(c))
      if (!lcc.is_free<3>(d))
        out.push_back(m.cellOf(lcc.alpha<3>(d)));
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  /// Brings the neighbour rows up to date.
  void refreshAdjacency() const {
    Adjacency& a = adjacency;
    const std::uint32_t n = std::uint32_t(m.cellAlive.size());
    std::vector<std::uint32_t> rows;
    if (!a.built) {
      rows.resize(n);
      for (std::uint32_t c = 0; c < n; ++c)
        rows[c] = c;
      a.built = true;
    } else {
      rows = a.stale;
      const std::uint32_t oldRows = std::uint32_t(a.offsets.size() - 1);
      for (std::uint32_t c : a.stale)
        if (c < oldRows)
          rows.insert(rows.end(), a.data.begin() + a.offsets[c], a.data.begin() + a.offsets[c + 1]);
      std::sort(rows.begin(), rows.end());
      rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
    }
    a.stale.clear();
    if (rows.empty() && a.offsets.size() == std::size_t(n) + 1)
      return;
    std::vector<std::vector<std::uint32_t>> fresh(rows.size());
    for (std::size_t k = 0; k < rows.size(); ++k)
      fresh[k] = neighboursFromDarts(rows[k]);
    detail::patchCsr(n, rows, fresh, a.offsets, a.data, a.spare.offsets, a.spare.data);
  }

  /// The distinct particles of cell c, sorted: this step's edit if any, else the body's row.
  struct Verts {
    const std::uint32_t* b = nullptr;
    const std::uint32_t* e = nullptr;
    const std::uint32_t* begin() const { return b; }
    const std::uint32_t* end() const { return e; }
    std::size_t size() const { return std::size_t(e - b); }
    bool empty() const { return b == e; }
  };
  Verts cellVertices(std::uint32_t c) const {
    const auto it = rowEdits.find(c);
    if (it != rowEdits.end())
      return {it->second.data(), it->second.data() + it->second.size()};
    if (c + 1 < m.body.cellOffsets.size())
      return {m.cellBegin(c), m.cellEnd(c)};
    return {};
  }

  Impl(TissueMap::Impl& map, const CutSettings& s) : m(map), lcc(map.lcc), settings(s) {
    h = m.cellSize;
    bucket = 2 * h;
    onCut.assign(m.rest.size(), 0);
    for (std::uint32_t c = 0; c < m.cellVolume.size(); ++c)
      if (m.cellAlive[c])
        addCellToGrid(c);
    beginStep();
  }

  void beginStep() {
    stepLinkCells.clear();
    stepParticles = std::uint32_t(m.rest.size());
    stepCells = std::uint32_t(m.cellVolume.size());
  }

  /// Writes this step's cell lists and edge ends into the body and fills the change's
  /// TopologyChange: sources resolved to ids from before the step, and every particle whose
  /// cells or edges changed (old and new lists of the edited cells, new particles).
  void flushBody(CutChange& change) {
    TopologyChange& t = change.topology;
    t = TopologyChange{};
    t.oldParticleCount = stepParticles;
    t.oldCellCount = stepCells;
    for (std::uint32_t src : change.newParticleSource) {
      while (src >= stepParticles)
        src = t.newParticleSources[src - stepParticles];
      t.newParticleSources.push_back(src);
    }
    t.newParticleStarts = change.newParticleStart;
    std::vector<std::uint32_t> cellSource(change.newCells.size());
    for (std::size_t k = 0; k < change.newCells.size(); ++k) {
      std::uint32_t src = change.newCellSource[k];
      while (src >= stepCells)
        src = cellSource[src - stepCells];
      cellSource[k] = src;
      t.newCells.push_back({change.newCells[k], src});
    }
    t.changedCells = change.changedCells;
    t.removedCells = change.removedCells;
    t.dissociatedFaces = change.dissociatedFaces;
    std::vector<std::uint32_t> cells;
    cells.reserve(rowEdits.size());
    for (const auto& [c, list] : rowEdits)
      cells.push_back(c);
    std::sort(cells.begin(), cells.end());
    std::vector<std::vector<std::uint32_t>> rows(cells.size());
    std::vector<std::uint32_t>& touched = t.touchedParticles;
    for (std::size_t k = 0; k < cells.size(); ++k) {
      const std::uint32_t c = cells[k];
      rows[k] = std::move(rowEdits[c]);
      touched.insert(touched.end(), rows[k].begin(), rows[k].end());
      if (c < stepCells)
        touched.insert(touched.end(), m.cellBegin(c), m.cellEnd(c));
    }
    for (std::uint32_t p = stepParticles; p < m.rest.size(); ++p)
      touched.push_back(p);
    std::sort(touched.begin(), touched.end());
    touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    m.replaceCellRows(cells, rows);
    rowEdits.clear();
    std::vector<std::uint32_t>& boundary = t.boundaryCells;
    boundary = stepLinkCells;
    for (const auto* list : {&cells, &change.changedCells, &change.newCells, &change.removedCells})
      boundary.insert(boundary.end(), list->begin(), list->end());
    std::sort(boundary.begin(), boundary.end());
    boundary.erase(std::unique(boundary.begin(), boundary.end()), boundary.end());
    m.body.edges.resize(m.edgeAttr.size(), {0, 0});
    for (std::uint32_t e : dirtyEdges)
      m.body.edges[e] = m.edgeEndsOf(e);
    dirtyEdges.clear();
    beginStep();
  }

  // ---- traversal --------------------------------------------------------------------------

  /// Darts reachable from @p d through the listed involutions.
  template <int... Is>
  std::vector<Dart> orbit(Dart d) const {
    std::vector<Dart> out{d};
    const auto mark = lcc.get_new_mark();
    lcc.mark(d, mark);
    for (std::size_t i = 0; i < out.size(); ++i) {
      const Dart cur = out[i];
      for (int a : {Is...}) {
        if (lcc.is_free(cur, a))
          continue;
        const Dart n = lcc.alpha(cur, a);
        if (!lcc.is_marked(n, mark)) {
          lcc.mark(n, mark);
          out.push_back(n);
        }
      }
    }
    for (Dart e : out)
      lcc.unmark(e, mark);
    lcc.free_mark(mark);
    return out;
  }

  std::vector<Dart> cellDarts(std::uint32_t c) const { return orbit<0, 1, 2>(m.cellAttr[c]->dart()); }

  std::vector<std::uint32_t> verticesOfCell(std::uint32_t c, std::vector<std::uint32_t>* ioEdges = nullptr) const {
    std::vector<std::uint32_t> v;
    for (Dart d : cellDarts(c)) {
      v.push_back(m.particleOf(d));
      if (ioEdges)
        ioEdges->push_back(m.edgeOf(d));
    }
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  }

  /// Forward darts of the cell's faces, one per face, each face's vertex cycle in order.
  std::vector<std::vector<Dart>> facesOfCell(std::uint32_t c) const {
    std::vector<std::vector<Dart>> faces;
    const auto mark = lcc.get_new_mark();
    std::vector<Dart> touched;
    for (Dart d : cellDarts(c)) {
      if (!lcc.is_marked(d, m.forwardMark) || lcc.is_marked(d, mark))
        continue;
      std::vector<Dart> cycle;
      Dart cur = d;
      do {
        lcc.mark(cur, mark);
        touched.push_back(cur);
        cycle.push_back(cur);
        cur = lcc.alpha<0, 1>(cur);
      } while (cur != d);
      faces.push_back(std::move(cycle));
    }
    for (Dart e : touched)
      lcc.unmark(e, mark);
    lcc.free_mark(mark);
    return faces;
  }

  /// Volume by the divergence theorem. A face that may not be flat (its vertices moved onto a
  /// cut or a front) must be split into the same triangles from both its cells, and before
  /// and after it became a cut wall, or the cells' volumes would not add up: such a face fans
  /// from its centroid, which does not depend on where its cycle starts. A face of the
  /// tissue's outer surface fans from its apex, as when the map was built.
  double cellVolumeOf(std::uint32_t c) const {
    double v = 0;
    for (const auto& face : facesOfCell(c)) {
      std::size_t apex = face.size();
      if (lcc.is_free<3>(face[0]) && !lcc.is_marked(face[0], m.cutMark))
        for (std::size_t k = 0; k < face.size() && apex == face.size(); ++k)
          if (lcc.is_marked(face[k], m.apexMark))
            apex = k;
      auto at = [&](std::size_t k) -> const Eigen::Vector3d& { return m.rest[m.particleOf(face[k % face.size()])]; };
      if (face.size() == 3 || apex < face.size()) {
        const std::size_t a = apex < face.size() ? apex : 0;
        for (std::size_t k = 1; k + 1 < face.size(); ++k)
          v += at(a).dot(at(a + k).cross(at(a + k + 1)));
        continue;
      }
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      for (std::size_t k = 0; k < face.size(); ++k)
        centre += at(k);
      centre /= double(face.size());
      for (std::size_t k = 0; k < face.size(); ++k)
        v += centre.dot(at(k).cross(at(k + 1)));
    }
    return v / 6.0;
  }

  Eigen::Vector3d centroidOf(std::uint32_t c) const {
    Eigen::Vector3d s = Eigen::Vector3d::Zero();
    for (std::uint32_t p : cellVertices(c))
      s += m.rest[p];
    return s / double(std::max<std::size_t>(1, cellVertices(c).size()));
  }

  // ---- spatial indices --------------------------------------------------------------------

  std::array<int, 3> bucketOf(const Eigen::Vector3d& p) const {
    return {int(std::floor(p.x() / bucket)), int(std::floor(p.y() / bucket)), int(std::floor(p.z() / bucket))};
  }

  void addCellToGrid(std::uint32_t c) {
    const auto b = bucketOf(centroidOf(c));
    cellGrid[bucketKey(b[0], b[1], b[2])].push_back(c);
  }

  template <class F>
  void forBuckets(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, F&& f) const {
    const auto a = bucketOf(lo), b = bucketOf(hi);
    for (int z = a[2]; z <= b[2]; ++z)
      for (int y = a[1]; y <= b[1]; ++y)
        for (int x = a[0]; x <= b[0]; ++x)
          f(bucketKey(x, y, z));
  }

  /// Key of a swept-surface vertex, quantised so that shared corners compare equal.
  std::array<std::int64_t, 3> pointKey(const Eigen::Vector3d& p) const {
    const double q = 1e-7 * h;
    return {std::llround(p.x() / q), std::llround(p.y() / q), std::llround(p.z() / q)};
  }
  std::map<std::pair<std::array<std::int64_t, 3>, std::array<std::int64_t, 3>>, bool> sweptEdges;

  /// Orients a batch of new triangles like their neighbours on the swept surface (a shared
  /// edge runs the other way in each), so the surface keeps its sides wherever the blade goes:
  /// breadth first over shared edges, starting from triangles that touch the surface so far.
  std::vector<SweptTriangle> orientBatch(std::vector<SweptTriangle> tris) const {
    using Key = std::array<std::int64_t, 3>;
    std::map<std::pair<Key, Key>, std::vector<std::size_t>> byEdge; // undirected
    auto undirected = [](Key a, Key b) { return a < b ? std::make_pair(a, b) : std::make_pair(b, a); };
    for (std::size_t i = 0; i < tris.size(); ++i)
      for (int k = 0; k < 3; ++k)
        byEdge[undirected(pointKey(tris[i][k]), pointKey(tris[i][(k + 1) % 3]))].push_back(i);
    std::vector<int> state(tris.size(), 0); // 0 unvisited, 1 placed
    std::vector<std::size_t> queue;
    auto flipIfRunsWith = [&](SweptTriangle& t, const Key& a, const Key& b) {
      for (int k = 0; k < 3; ++k)
        if (pointKey(t[k]) == a && pointKey(t[(k + 1) % 3]) == b) {
          std::swap(t[1], t[2]);
          return;
        }
    };
    auto placeFromExisting = [&](std::size_t i) {
      for (int k = 0; k < 3; ++k) {
        const Key a = pointKey(tris[i][k]), b = pointKey(tris[i][(k + 1) % 3]);
        if (sweptEdges.count({a, b})) {
          std::swap(tris[i][1], tris[i][2]);
          return true;
        }
        if (sweptEdges.count({b, a}))
          return true;
      }
      return false;
    };
    auto spread = [&]() {
      for (std::size_t q = 0; q < queue.size(); ++q) {
        const SweptTriangle& t = tris[queue[q]];
        for (int k = 0; k < 3; ++k) {
          const Key a = pointKey(t[k]), b = pointKey(t[(k + 1) % 3]);
          for (std::size_t j : byEdge[undirected(a, b)])
            if (state[j] == 0) {
              flipIfRunsWith(tris[j], a, b);
              state[j] = 1;
              queue.push_back(j);
            }
        }
      }
    };
    for (std::size_t i = 0; i < tris.size(); ++i)
      if (state[i] == 0 && placeFromExisting(i)) {
        state[i] = 1;
        queue.push_back(i);
        spread();
      }
    for (std::size_t i = 0; i < tris.size(); ++i)
      if (state[i] == 0) {
        state[i] = 1;
        queue.push_back(i);
        spread();
      }
    return tris;
  }

  void addSwept(SweptTriangle t) {
    Eigen::Vector3d n = (t[1] - t[0]).cross(t[2] - t[0]);
    if (n.norm() < 1e-12 * h * h)
      return; // degenerate (blade not moving)
    for (int k = 0; k < 3; ++k)
      sweptEdges[{pointKey(t[k]), pointKey(t[(k + 1) % 3])}] = true;
    n = (t[1] - t[0]).cross(t[2] - t[0]).normalized();
    const std::uint32_t id = std::uint32_t(swept.size());
    swept.push_back(t);
    sweptNormal.push_back(n);
    sweptStep.push_back(stepCounter);
    Eigen::Vector3d lo = t[0].cwiseMin(t[1]).cwiseMin(t[2]), hi = t[0].cwiseMax(t[1]).cwiseMax(t[2]);
    sweptLo.push_back(lo);
    sweptHi.push_back(hi);
    forBuckets(lo, hi, [&](std::int64_t k) { sweptGrid[k].push_back(id); });
  }

  /// Swept triangles whose bucket is near p (within one bucket).
  /// Calls f once for each swept triangle of the active pass in the buckets that the box
  /// [lo, hi] covers; with @p overlapOnly, only for those whose own box overlaps [lo, hi].
  template <class F>
  void forSweptNear(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, F&& f, bool overlapOnly = false) const {
    ++visit;
    sweptVisit.resize(swept.size(), 0);
    forBuckets(lo, hi, [&](std::int64_t k) {
      auto it = sweptGrid.find(k);
      if (it == sweptGrid.end())
        return;
      for (std::uint32_t id : it->second) {
        if (sweptVisit[id] == visit)
          continue;
        sweptVisit[id] = visit;
        if (sweptStep[id] < activeLo || sweptStep[id] > activeHi)
          continue;
        if (!overlapOnly || ((sweptLo[id].array() <= hi.array()).all() && (sweptHi[id].array() >= lo.array()).all()))
          f(id);
      }
    });
  }
  mutable std::vector<std::uint64_t> sweptVisit; ///< per swept triangle: the last search that met it
  mutable std::uint64_t visit = 0;

  /// Signed distance to the swept surface (nearest triangle's oriented plane side), and
  /// whether any swept triangle is within reach.
  double signedDistance(const Eigen::Vector3d& p, bool* near = nullptr, double* toPlane = nullptr) const {
    double best = INFINITY, sign = 1;
    std::uint32_t bestId = 0;
    const Eigen::Vector3d r = Eigen::Vector3d::Constant(bucket);
    forSweptNear(p - r, p + r, [&](std::uint32_t id) {
      // A triangle whose box is farther than the best so far cannot be nearer.
      const Eigen::Vector3d gap = (sweptLo[id] - p).cwiseMax(p - sweptHi[id]).cwiseMax(0.0);
      if (gap.squaredNorm() > best * best)
        return;
      const SweptTriangle& t = swept[id];
      const Eigen::Vector3d q = closestPointOnTriangle(p, t[0], t[1], t[2]);
      const double d = (p - q).norm();
      if (d < best || (d == best && id < bestId)) { // ties to the oldest triangle
        best = d;
        bestId = id;
        sign = (p - t[0]).dot(sweptNormal[id]) >= 0 ? 1 : -1;
        if (toPlane)
          *toPlane = (p - t[0]).dot(sweptNormal[id]);
      }
    });
    if (near)
      *near = std::isfinite(best);
    return std::isfinite(best) ? sign * best : INFINITY;
  }

  /// signedDistance of particle p's rest position, kept for the rest of the step (the swept
  /// surface is complete before any cell is cut, and a particle never moves at rest) while
  /// every pass of the blade takes part.
  double particleDistance(std::uint32_t p, bool& near, double& toPlane) const {
    const bool allPasses = activeLo == 0 && activeHi == 0xffffffffu;
    if (allPasses) {
      const auto it = distanceCache.find(p);
      if (it != distanceCache.end()) {
        near = it->second[2] != 0;
        toPlane = it->second[1];
        return it->second[0];
      }
    }
    const double d = signedDistance(m.rest[p], &near, &toPlane);
    if (allPasses)
      distanceCache[p] = {d, toPlane, near ? 1.0 : 0.0};
    return d;
  }
  mutable std::unordered_map<std::uint32_t, std::array<double, 3>> distanceCache; ///< this step's

  /// First crossing parameter of segment p-q with the swept surface, or negative.
  double crossing(const Eigen::Vector3d& p, const Eigen::Vector3d& q) const {
    double best = -1;
    forSweptNear(
        p.cwiseMin(q), p.cwiseMax(q),
        [&](std::uint32_t id) {
          const double t = segmentTriangle(p, q, swept[id]);
          if (t >= 0 && (best < 0 || t < best))
            best = t;
        },
        true);
    return best;
  }

  // ---- embeddings -------------------------------------------------------------------------

  void subtractContribution(std::uint32_t c) {
    const auto& vs = cellVertices(c);
    const double share = m.materials[m.cellTissue[c]].density * m.cellVolume[c] / double(vs.size());
    for (std::uint32_t p : vs)
      m.mass[p] -= share;
  }
  void addContribution(std::uint32_t c) {
    const auto& vs = cellVertices(c);
    const double share = m.materials[m.cellTissue[c]].density * m.cellVolume[c] / double(vs.size());
    for (std::uint32_t p : vs)
      m.mass[p] += share;
  }

  std::uint32_t newParticle(const Eigen::Vector3d& rest) {
    const std::uint32_t id = std::uint32_t(m.rest.size());
    gm::VertexAttr a = lcc.create_vertex_attribute(gm::Point(rest.x(), rest.y(), rest.z()));
    a->info() = id;
    m.rest.push_back(rest);
    m.mass.push_back(0);
    m.vertexAttr.push_back(a);
    m.particleAlive.push_back(1);
    onCut.push_back(0);
    return id;
  }

  std::uint32_t newEdge(double stiffness) {
    const std::uint32_t id = std::uint32_t(m.edgeStiffness.size());
    gm::EdgeAttr a = lcc.create_attribute<1>();
    a->info() = id;
    m.edgeStiffness.push_back(stiffness);
    dirtyEdges.push_back(id);
    m.edgeAttr.push_back(a);
    m.edgeAlive.push_back(1);
    return id;
  }

  void setFlags(Dart d, bool forward, bool cut, bool back = false) {
    if (forward)
      lcc.mark(d, m.forwardMark);
    if (cut)
      lcc.mark(d, m.cutMark);
    if (back)
      lcc.mark(d, m.backMark);
  }

  // ---- dart surgery -----------------------------------------------------------------------

  /// Inserts vertex @p p (a new particle) on the edge of dart @p d, in every face and cell
  /// around it. The half towards d's vertex keeps the edge; the other half is a new edge.
  /// Returns the new particle. Stiffness is shared by length.
  std::uint32_t splitEdge(Dart d, const Eigen::Vector3d& p, bool onCutSurface, CutChange& change,
                          std::vector<std::uint32_t>& touchedCells) {
    const std::uint32_t u = m.particleOf(d), v = m.particleOf(lcc.alpha<0>(d));
    const std::uint32_t w = newParticle(p);
    onCut[w] = onCutSurface ? 1 : 0;
    change.newParticles.push_back(w);
    // The new vertex copies the state of the edge's nearer end and starts between the ends,
    // at its place along the edge.
    const double du = (p - m.rest[u]).norm(), dv = (p - m.rest[v]).norm();
    change.newParticleSource.push_back(du <= dv ? u : v);
    change.newParticleStart.push_back({{u, v}, du + dv > 0 ? du / (du + dv) : 0.0});
    const std::uint32_t oldEdge = m.edgeOf(d);
    const double len = (m.rest[v] - m.rest[u]).norm();
    const double kU = len > 0 ? m.edgeStiffness[oldEdge] * du / len : 0;
    const double kV = m.edgeStiffness[oldEdge] - kU;
    m.edgeStiffness[oldEdge] = kU;
    const std::uint32_t farEdge = newEdge(kV);

    // Darts of the edge at u: each gets a twin at w (alpha0), and its old alpha0 partner
    // at v gets a twin at w too; the two twins are alpha1-linked.
    const std::vector<Dart> ring = orbit<0, 2, 3>(d);
    std::vector<Dart> atU;
    for (Dart e : ring)
      if (m.particleOf(e) == u)
        atU.push_back(e);
    std::unordered_map<const void*, std::pair<Dart, Dart>> twin; // dart at u -> (new at w near u, new at w near v)
    for (Dart a : atU) {
      const Dart b = lcc.alpha<0>(a);
      const Dart aw = lcc.create_dart(), bw = lcc.create_dart();
      const bool fwd = lcc.is_marked(a, m.forwardMark), cut = lcc.is_marked(a, m.cutMark),
                 back = lcc.is_marked(a, m.backMark);
      lcc.unlink_alpha<0>(a);
      lcc.basic_link_alpha<0>(a, aw);
      lcc.basic_link_alpha<0>(bw, b);
      lcc.basic_link_alpha<1>(aw, bw);
      setFlags(aw, !fwd, cut, back);
      setFlags(bw, fwd, cut, back);
      lcc.set_dart_attribute<0>(aw, m.vertexAttr[w]);
      lcc.set_dart_attribute<0>(bw, m.vertexAttr[w]);
      lcc.set_dart_attribute<3>(aw, lcc.attribute<3>(a));
      lcc.set_dart_attribute<3>(bw, lcc.attribute<3>(a));
      lcc.set_dart_attribute<1>(aw, m.edgeAttr[oldEdge]);
      lcc.set_dart_attribute<1>(bw, m.edgeAttr[farEdge]);
      lcc.set_dart_attribute<1>(b, m.edgeAttr[farEdge]);
      twin[&*a] = {aw, bw};
    }
    for (Dart a : atU) {
      const auto [aw, bw] = twin[&*a];
      for (int i : {2, 3}) {
        if (lcc.is_free(a, i))
          continue;
        const auto& o = twin.at(&*lcc.alpha(a, i));
        if (&*aw < &*o.first) {
          lcc.basic_link_alpha(aw, o.first, i);
          lcc.basic_link_alpha(bw, o.second, i);
        }
      }
      const std::uint32_t c = m.cellOf(a);
      touchedCells.push_back(c);
    }
    return w;
  }

  /// Splits the face of forward dart cycle @p face (in one cell) between positions i and j of
  /// its vertex cycle (not adjacent), and its alpha3 twin the same way. The new edge has no
  /// stiffness of its own.
  void splitFace(const std::vector<Dart>& face, std::size_t i, std::size_t j) {
    const std::uint32_t edge = newEdge(0.0);
    auto splitSide = [&](const std::vector<Dart>& cyc, std::size_t a, std::size_t b) {
      // cyc: forward darts f_k at v_k. Sub-face 1 = v_a..v_b, sub-face 2 = v_b..v_a.
      const Dart fa = cyc[a], fb = cyc[b];
      const Dart ba = lcc.alpha<1>(fa), bb = lcc.alpha<1>(fb); // backward darts at v_a, v_b
      const bool fwd = lcc.is_marked(fa, m.forwardMark), cut = lcc.is_marked(fa, m.cutMark),
                 back = lcc.is_marked(fa, m.backMark);
      const Dart c1 = lcc.create_dart(), c1b = lcc.create_dart(); // sub-face 1: v_b -> v_a
      const Dart c2 = lcc.create_dart(), c2b = lcc.create_dart(); // sub-face 2: v_a -> v_b
      lcc.unlink_alpha<1>(fa);
      lcc.unlink_alpha<1>(fb);
      lcc.basic_link_alpha<0>(c1, c1b);
      lcc.basic_link_alpha<0>(c2, c2b);
      lcc.basic_link_alpha<1>(bb, c1);  // at v_b, sub-face 1
      lcc.basic_link_alpha<1>(c1b, fa); // at v_a, sub-face 1
      lcc.basic_link_alpha<1>(ba, c2);  // at v_a, sub-face 2
      lcc.basic_link_alpha<1>(c2b, fb); // at v_b, sub-face 2
      lcc.basic_link_alpha<2>(c1, c2b); // at v_b
      lcc.basic_link_alpha<2>(c1b, c2); // at v_a
      setFlags(c1, fwd, cut, back);
      setFlags(c2, fwd, cut, back);
      setFlags(c1b, !fwd, cut, back);
      setFlags(c2b, !fwd, cut, back);
      const auto va = lcc.attribute<0>(fa), vb = lcc.attribute<0>(fb);
      for (Dart x : {c1, c2b})
        lcc.set_dart_attribute<0>(x, vb);
      for (Dart x : {c1b, c2})
        lcc.set_dart_attribute<0>(x, va);
      for (Dart x : {c1, c1b, c2, c2b}) {
        lcc.set_dart_attribute<1>(x, m.edgeAttr[edge]);
        lcc.set_dart_attribute<3>(x, lcc.attribute<3>(fa));
      }
      return std::array<Dart, 4>{c1, c1b, c2, c2b};
    };
    const std::array<Dart, 4> mine = splitSide(face, i, j);
    const Dart f0 = face[0];
    if (lcc.is_free<3>(f0))
      return;
    // The twin: walk it from the alpha3 image of each of our forward darts (a backward dart
    // there, at the same vertex); its forward cycle runs the other way.
    // Twin forward darts: alpha3 of our backward darts. Our backward dart at v_{k+1} is
    // alpha0(f_k); its twin is forward at v_{k+1} going to v_k.
    std::vector<Dart> tw;
    Dart t0 = lcc.alpha<3>(lcc.alpha<0>(face[0])); // forward at v_1 towards v_0
    Dart cur = t0;
    do {
      tw.push_back(cur);
      cur = lcc.alpha<0, 1>(cur);
    } while (cur != t0 && tw.size() <= face.size() + 2);
    // tw[k] sits at v_{1-k mod n}.
    const std::size_t n = face.size();
    auto posOf = [&](std::size_t v) { return (1 + n - v) % n; };
    const std::size_t ti = posOf(i), tj = posOf(j);
    // In the twin, going forward from v_b reaches v_a: sub-face "v_b..v_a" there is our 1.
    const std::array<Dart, 4> theirs = splitSide(tw, tj, ti);
    // theirs: c1 (sub-face v_a..v_b seen from there, from v_a: their "1" is v_tj..v_ti i.e.
    // from v_b to v_a in their order = our sub-face 1) at v_ti=v_a; c1b at v_b; c2 at v_b; c2b at v_a.
    // Our sub-face 1 darts: c1 at v_b, c1b at v_a. Theirs for our sub-face 1: c1 at v_a, c1b at v_b.
    lcc.basic_link_alpha<3>(mine[0], theirs[1]); // v_b, sub-face 1
    lcc.basic_link_alpha<3>(mine[1], theirs[0]); // v_a, sub-face 1
    lcc.basic_link_alpha<3>(mine[2], theirs[3]); // v_a, sub-face 2
    lcc.basic_link_alpha<3>(mine[3], theirs[2]); // v_b, sub-face 2
  }

  /// Vertex orbit of dart @p d after a dissociation: if @p other (a dart that shared the vertex
  /// before) is no longer in it, the orbit of @p other gets a new particle. Returns it or -1.
  std::int64_t splitVertexIfApart(Dart d, Dart other, CutChange& change) {
    const std::vector<Dart> mine = orbit<1, 2, 3>(d);
    for (Dart e : mine)
      if (e == other)
        return -1;
    const std::uint32_t old = m.particleOf(d);
    const std::uint32_t p = newParticle(m.rest[old]);
    onCut[p] = onCut[old];
    for (Dart e : orbit<1, 2, 3>(other)) {
      lcc.set_dart_attribute<0>(e, m.vertexAttr[p]);
      orbitTouched.push_back(m.cellOf(e));
    }
    // Keep the vertex attribute's designated dart on its own side.
    m.vertexAttr[old]->set_dart(d);
    change.newParticles.push_back(p);
    change.newParticleSource.push_back(old);
    change.newParticleStart.push_back({{old, old}, 0.0});
    return p;
  }

  /// Edge orbit likewise; the stiffness is shared by the volume of the cells on each side.
  void splitEdgeIfApart(Dart d, Dart other) {
    const std::vector<Dart> mine = orbit<0, 2, 3>(d);
    for (Dart e : mine)
      if (e == other)
        return;
    const std::vector<Dart> theirs = orbit<0, 2, 3>(other);
    auto volumeAround = [&](const std::vector<Dart>& ds) {
      std::set<std::uint32_t> cells;
      for (Dart e : ds)
        cells.insert(m.cellOf(e));
      double v = 0;
      for (auto c : cells)
        v += m.cellVolume[c];
      return v;
    };
    const double va = volumeAround(mine), vb = volumeAround(theirs);
    const std::uint32_t old = m.edgeOf(d);
    const double k = m.edgeStiffness[old];
    const double kb = va + vb > 0 ? k * vb / (va + vb) : 0.5 * k;
    m.edgeStiffness[old] = k - kb;
    const std::uint32_t e = newEdge(kb);
    for (Dart x : theirs)
      lcc.set_dart_attribute<1>(x, m.edgeAttr[e]);
    m.edgeAttr[old]->set_dart(d);
  }

  /// Unlinks alpha3 across the face of @p face (forward cycle, one side), marks both sides as
  /// cut walls and splits the vertex and edge orbits that fell apart.
  void dissociateFace(const std::vector<Dart>& face, CutChange& change) {
    std::vector<std::pair<Dart, Dart>> pairs;
    for (Dart f : face)
      for (Dart x : {f, lcc.alpha<0>(f)}) {
        if (lcc.is_free<3>(x))
          continue;
        pairs.push_back({x, lcc.alpha<3>(x)});
      }
    if (pairs.empty())
      return;
    faceLinksChanged(m.cellOf(pairs.front().first));
    faceLinksChanged(m.cellOf(pairs.front().second));
    for (auto& [a, b] : pairs) {
      lcc.unlink_alpha<3>(a);
      lcc.mark(a, m.cutMark);
      lcc.mark(b, m.cutMark);
      if (!lcc.is_marked(b, m.backMark))
        lcc.mark(b, m.backMark);
    }
    ++change.dissociatedFaces;
    // Each vertex and edge of the face once: forward dart f_k holds vertex k and edge k.
    for (std::size_t k = 0; k < face.size(); ++k) {
      const Dart f = face[k];
      auto it = std::find_if(pairs.begin(), pairs.end(), [&](const auto& pr) { return pr.first == f; });
      if (it == pairs.end())
        continue;
      splitVertexIfApart(f, it->second, change);
      splitEdgeIfApart(f, it->second);
    }
  }

  // ---- the cut ----------------------------------------------------------------------------

  enum class CellState { Untouched, Waiting, Split, Skipped };

  /// Tries the passes of the blade near cell c one at a time, oldest first: the steps of the
  /// swept triangles near the cell, split where two consecutive steps are more than one apart.
  CellState trySplitPasses(std::uint32_t c, CutChange& change, std::vector<std::uint32_t>& touched) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
    for (std::uint32_t p : cellVertices(c)) {
      lo = lo.cwiseMin(m.rest[p]);
      hi = hi.cwiseMax(m.rest[p]);
    }
    std::vector<std::uint32_t> steps;
    forSweptNear(lo, hi, [&](std::uint32_t id) { steps.push_back(sweptStep[id]); });
    std::sort(steps.begin(), steps.end());
    steps.erase(std::unique(steps.begin(), steps.end()), steps.end());
    std::vector<std::pair<std::uint32_t, std::uint32_t>> passes;
    for (std::uint32_t st : steps) {
      if (passes.empty() || st > passes.back().second + 1)
        passes.push_back({st, st});
      else
        passes.back().second = st;
    }
    if (passes.size() <= 1)
      return trySplit(c, change, touched);
    CellState result = CellState::Untouched;
    for (const auto& [a, b] : passes) {
      activeLo = a;
      activeHi = b;
      const CellState s = trySplit(c, change, touched);
      activeLo = 0;
      activeHi = 0xffffffffu;
      if (s != CellState::Untouched) {
        result = s;
        break;
      }
    }
    return result;
  }

  /// Where an edge crosses a cutting surface: a dart of the edge at its '+' end, and the
  /// crossing's parameter from that end.
  struct Crossing {
    Dart dart;
    double t;
  };
  using Crossings = std::map<std::uint32_t, Crossing>; // by edge id
  using Sides = std::unordered_map<std::uint32_t, int>; // particle -> +1, -1, 0 = on the surface

  /// A front surface: the plane through a boundary edge of the swept sheet, perpendicular to
  /// the sheet. The sheet lies on its negative side ("behind"); ahead of it the sheet has not
  /// reached yet.
  struct Front {
    Eigen::Vector3d o, n;
  };
  enum class FrontPlace { Straddles, Behind, Ahead };

  /// The front for the sheet's boundary edge nearest to @p x, searched among the swept
  /// triangles near the box [lo, hi]. False when no boundary edge is near.
  bool frontNear(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Front& out) const {
    double best = INFINITY;
    const Eigen::Vector3d r = Eigen::Vector3d::Constant(h);
    forSweptNear(lo - r, hi + r, [&](std::uint32_t id) {
      const SweptTriangle& t = swept[id];
      if (((sweptLo[id] - x).cwiseMax(x - sweptHi[id]).cwiseMax(0.0)).squaredNorm() > best * best)
        return;
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d &a = t[k], &b = t[(k + 1) % 3];
        if (sweptEdges.count({pointKey(b), pointKey(a)}))
          continue; // an inner edge: its neighbour runs the other way
        const Eigen::Vector3d e = b - a;
        const double s = std::clamp((x - a).dot(e) / e.squaredNorm(), 0.0, 1.0);
        const double d = (x - (a + s * e)).norm();
        Eigen::Vector3d n = e.cross(sweptNormal[id]);
        if (d >= best || n.norm() < 1e-12 * h)
          continue;
        n.normalize();
        if (n.dot(t[(k + 2) % 3] - a) > 0)
          n = -n;
        best = d;
        out = {a, n};
      }
    });
    return std::isfinite(best);
  }

  /// Sides of cell c's vertices against front @p f; a vertex within the sliver tolerance of
  /// it lies on it. Returns where the cell is.
  FrontPlace frontSides(std::uint32_t c, const Front& f, Sides& side, std::size_t& snapped) const {
    const double onTol = settings.minEdgeFraction * h;
    bool plus = false, minus = false;
    snapped = 0;
    for (std::uint32_t p : cellVertices(c)) {
      const double d = (m.rest[p] - f.o).dot(f.n);
      const int s = std::abs(d) < onTol ? 0 : d > 0 ? 1 : -1;
      snapped += s == 0 && std::abs(d) > 1e-9 * h;
      side[p] = s;
      plus |= s > 0;
      minus |= s < 0;
    }
    return plus && minus ? FrontPlace::Straddles : plus ? FrontPlace::Ahead : FrontPlace::Behind;
  }

  /// Crossings of cell c's edges whose ends lie on opposite sides, by the signed distances
  /// @p dist of their ends (the surface taken as flat along the edge).
  template <class Dist>
  Crossings crossingsBySides(const std::vector<std::vector<Dart>>& faces, const Sides& side, Dist&& dist) const {
    Crossings out;
    for (const auto& face : faces)
      for (Dart f : face) {
        const std::uint32_t a = m.particleOf(f), b = m.particleOf(lcc.alpha<0>(f));
        if (side.at(a) == 0 || side.at(b) == 0 || side.at(a) == side.at(b) || out.count(m.edgeOf(f)))
          continue;
        const Dart plusDart = side.at(a) > 0 ? f : lcc.alpha<0>(f);
        const double dp = dist(m.particleOf(plusDart)), dq = dist(m.particleOf(lcc.alpha<0>(plusDart)));
        const double t = dp - dq > 0 ? dp / (dp - dq) : 0.5;
        out[m.edgeOf(f)] = {plusDart, std::clamp(t, settings.minEdgeFraction, 1.0 - settings.minEdgeFraction)};
      }
    return out;
  }

  /// Cells a front split left waiting for the sheet (filled by trySplit, drained by cutStep).
  std::vector<std::uint32_t> waitingParts;

  /// Cell c straddles front @p f: splits it there (the new face stays sewn), then cuts each
  /// part by the sheet as far as the sheet reaches.
  CellState splitAtFront(std::uint32_t c, const Front& f, Sides& fside, CutChange& change,
                         std::vector<std::uint32_t>& touched, int depth) {
    Crossings cross = crossingsBySides(facesOfCell(c), fside, [&](std::uint32_t p) { return (m.rest[p] - f.o).dot(f.n); });
    // A front vertex within the sliver tolerance of the sheet would pull the cut onto it: put
    // it where the sheet's plane crosses that edge instead (the front face need not be flat).
    const double near = (settings.minEdgeFraction * 1.01 + 1e-6) * h;
    for (auto& [e, x] : cross) {
      const std::uint32_t a = m.particleOf(x.dart), b = m.particleOf(lcc.alpha<0>(x.dart));
      const Eigen::Vector3d &p = m.rest[a], &q = m.rest[b];
      const double d = std::abs(signedDistance(p + x.t * (q - p)));
      if (!(d < near && d > 1e-9 * h))
        continue;
      bool reached = false;
      double da = 0, db = 0;
      particleDistance(a, reached, da);
      particleDistance(b, reached, db);
      if ((da > 0) == (db > 0) || !(std::abs(da - db) > 0))
        continue;
      // Only a small move: the new place must stay as close to the front as to the sheet, and
      // must not be a sliver away from an end of the edge (an end on the sheet already takes
      // the cut).
      const double t = da / (da - db);
      if (t >= settings.minEdgeFraction && t <= 1.0 - settings.minEdgeFraction &&
          std::abs((p + t * (q - p) - f.o).dot(f.n)) < near) {
        x.t = t;
        ++change.frontSnaps;
      }
    }
    const std::int64_t behind = splitBySides(c, fside, cross, false, change, touched);
    if (behind < 0)
      return CellState::Waiting;
    ++change.frontCells;
    refresh(touched, change);
    touched.clear();
    for (const std::uint32_t part : {std::uint32_t(behind), c}) {
      const CellState s = trySplit(part, change, touched, depth + 1);
      if (s == CellState::Waiting)
        waitingParts.push_back(part);
      if (s == CellState::Skipped) {
        change.skippedCells += skippedOnce.insert(part).second;
        snapCell(part, change, touched);
      }
      refresh(touched, change);
      touched.clear();
    }
    return CellState::Split;
  }

  /// Cuts cell c by the swept sheet: across it where the sheet crosses it, up to the front
  /// (the sheet's boundary edge) where the sheet ends inside it.
  CellState trySplit(std::uint32_t c, CutChange& change, std::vector<std::uint32_t>& touched, int depth = 0) {
    const auto faces = facesOfCell(c);
    // A vertex within minEdgeFraction of the swept surface is taken to lie on it (the cut
    // passes through the vertex instead of leaving a sliver); so is a vertex an earlier split
    // put on the surface.
    const double onTol = settings.minEdgeFraction * h;
    const double cutTol = (settings.minEdgeFraction * 1.01 + 1e-6) * h;
    Sides side;
    std::unordered_map<std::uint32_t, double> dist;
    bool anyPlus = false, anyMinus = false, anyNear = false;
    for (std::uint32_t p : cellVertices(c)) {
      bool near = false;
      double plane = 0;
      const double d = particleDistance(p, near, plane);
      anyNear |= near;
      dist[p] = plane; // to the plane of the nearest swept triangle: the sheet continued
      int s = d >= 0 ? 1 : -1;
      if (std::abs(d) < onTol || (onCut[p] && std::abs(d) < cutTol))
        s = 0;
      side[p] = s;
      anyPlus |= s > 0;
      anyMinus |= s < 0;
    }
    if (!anyNear)
      return CellState::Untouched;
    if (!(anyPlus && anyMinus))
      return dissociateFacesOnSheet(c, faces, side, cutTol, change, touched);

    // Edges whose ends lie on opposite sides must be crossed by the swept surface; otherwise
    // the sheet ends inside this cell, at a front.
    Crossings crossings;
    std::vector<Dart> missing; // '+' end darts of edges the sheet does not reach
    for (const auto& face : faces)
      for (Dart f : face) {
        const std::uint32_t a = m.particleOf(f), b = m.particleOf(lcc.alpha<0>(f));
        const std::uint32_t e = m.edgeOf(f);
        if (side[a] == 0 || side[b] == 0 || side[a] == side[b] || crossings.count(e))
          continue;
        const Dart plusDart = side[a] > 0 ? f : lcc.alpha<0>(f);
        const Eigen::Vector3d& p = m.rest[m.particleOf(plusDart)];
        const Eigen::Vector3d& q = m.rest[m.particleOf(lcc.alpha<0>(plusDart))];
        const double t = crossing(p, q);
        if (t < 0) {
          missing.push_back(plusDart);
          crossings[e] = {plusDart, -1};
          continue;
        }
        crossings[e] = {plusDart, std::clamp(t, settings.minEdgeFraction, 1.0 - settings.minEdgeFraction)};
      }
    if (!missing.empty()) {
      bool entered = missing.size() < crossings.size();
      for (const auto& [p, sd] : side)
        entered |= sd == 0;
      if (!entered || depth >= 3)
        return entered ? CellState::Waiting : CellState::Untouched;
      // Each uncrossed edge points at the front nearest to where the sheet's plane meets it.
      // The cell is split at the first front it straddles; a cell ahead of a front holds no
      // sheet; a cell behind every front is cut by the sheet continued to the fronts.
      Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
      for (std::uint32_t p : cellVertices(c)) {
        lo = lo.cwiseMin(m.rest[p]);
        hi = hi.cwiseMax(m.rest[p]);
      }
      for (Dart d : missing) {
        const std::uint32_t a = m.particleOf(d), b = m.particleOf(lcc.alpha<0>(d));
        const double t = dist[a] / (dist[a] - dist[b]);
        Front f;
        if (!frontNear(m.rest[a] + t * (m.rest[b] - m.rest[a]), lo, hi, f))
          return CellState::Waiting;
        Sides fside;
        std::size_t snapped = 0;
        const FrontPlace place = frontSides(c, f, fside, snapped);
        change.frontSnaps += snapped;
        if (place == FrontPlace::Ahead)
          return CellState::Untouched;
        if (place == FrontPlace::Straddles)
          return splitAtFront(c, f, fside, change, touched, depth);
      }
      // The sheet continued to the fronts: where its plane passes within a sliver of an end
      // of an uncrossed edge, that end lies on the cut (the end is beyond the sheet's edge, so
      // its distance to the sheet did not say so).
      bool moved = false;
      for (Dart d : missing) {
        const std::uint32_t a = m.particleOf(d), b = m.particleOf(lcc.alpha<0>(d));
        const double t = dist[a] - dist[b] > 0 ? dist[a] / (dist[a] - dist[b]) : 0.5;
        if (t >= settings.minEdgeFraction && t <= 1.0 - settings.minEdgeFraction)
          continue;
        const std::uint32_t end = t < settings.minEdgeFraction ? a : b;
        moved |= side[end] != 0;
        side[end] = 0;
      }
      if (moved)
        for (auto it = crossings.begin(); it != crossings.end();) {
          const Dart d = it->second.dart;
          if (side[m.particleOf(d)] == 0 || side[m.particleOf(lcc.alpha<0>(d))] == 0)
            it = crossings.erase(it);
          else
            ++it;
        }
      const Crossings extended = crossingsBySides(faces, side, [&](std::uint32_t p) { return dist.at(p); });
      for (auto& [e, x] : crossings)
        if (x.t < 0)
          x = extended.at(e);
      bool plus = false, minus = false;
      for (const auto& [p, sd] : side) {
        plus |= sd > 0;
        minus |= sd < 0;
      }
      if (!(plus && minus))
        return dissociateFacesOnSheet(c, faces, side, cutTol, change, touched);
    }
    return splitBySides(c, side, crossings, true, change, touched) >= 0 ? CellState::Split : CellState::Skipped;
  }

  /// The sheet runs along faces of cell c (no vertex on its '-' side, or none on its '+'
  /// side): dissociates the sewn faces that lie on it.
  CellState dissociateFacesOnSheet(std::uint32_t c, const std::vector<std::vector<Dart>>& faces, const Sides& side,
                                   double cutTol, CutChange& change, std::vector<std::uint32_t>& touched) {
    // A cell with every vertex on the sheet is a sliver along it: cutting its faces would cut
    // it loose.
    if (std::all_of(side.begin(), side.end(), [](const auto& ps) { return ps.second == 0; }))
      return CellState::Untouched;
    bool any = false;
    for (const auto& face : faces) {
      if (lcc.is_free<3>(face[0]))
        continue;
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      bool allOn = true;
      for (Dart f : face) {
        allOn &= side.at(m.particleOf(f)) == 0;
        centre += m.rest[m.particleOf(f)];
      }
      if (!allOn || std::abs(signedDistance(centre / double(face.size()))) > cutTol)
        continue;
      const std::uint32_t other = m.cellOf(lcc.alpha<3>(face[0]));
      dissociateFace(face, change);
      touched.push_back(c);
      touched.push_back(other);
      any = true;
    }
    return any ? CellState::Split : CellState::Untouched;
  }

  /// +1 or -1 when the vertices of the face of dart @p d that are off the cut all lie on that
  /// side; 0 when none is off the cut or they lie on both sides.
  int faceSideOf(Dart d, const Sides& side) const {
    bool plus = false, minus = false;
    Dart cur = d;
    do {
      const int s = side.at(m.particleOf(cur));
      plus |= s > 0;
      minus |= s < 0;
      cur = lcc.alpha<0, 1>(cur);
    } while (cur != d);
    return plus == minus ? 0 : plus ? 1 : -1;
  }

  /// The two positions of face @p face (a forward cycle) to join by a new edge so that each
  /// part lies on one side (see pickCutPoints). False when the face needs no split.
  bool faceCutPositions(const std::vector<Dart>& face, const Sides& side, std::size_t& i, std::size_t& j) const {
    std::vector<int> seq(face.size()), across(face.size());
    for (std::size_t k = 0; k < face.size(); ++k) {
      seq[k] = side.at(m.particleOf(face[k]));
      across[k] = faceSideOf(lcc.alpha<2>(face[k]), side);
    }
    std::array<std::size_t, 2> at{};
    if (!pickCutPoints(seq, across, at))
      return false;
    i = at[0];
    j = at[1];
    return true;
  }

  /// Splits cell c between its '+' and '-' vertices (@p side), through the crossings of the
  /// edges between them. A @p wall split dissociates the new face (two cut walls); otherwise
  /// the two parts stay sewn. Returns the new cell (the '-' part), or -1 when the cell's cut
  /// pattern is not supported (nothing changed then).
  std::int64_t splitBySides(std::uint32_t c, Sides& side, const Crossings& crossings, bool wall, CutChange& change,
                            std::vector<std::uint32_t>& touched) {
    // Each face with both sides needs one '+' and one '-' run between its points on the cut
    // (vertices on it, crossed edges).
    for (const auto& face : facesOfCell(c)) {
      std::vector<int> seq, across;
      bool allOn = true;
      for (Dart f : face) {
        seq.push_back(side[m.particleOf(f)]);
        across.push_back(faceSideOf(lcc.alpha<2>(f), side));
        allOn &= seq.back() == 0;
        if (crossings.count(m.edgeOf(f))) {
          seq.push_back(0);
          across.push_back(0);
        }
      }
      // A face that lies on the cut (the cell is cut along it already) leaves no single loop.
      std::vector<std::pair<std::size_t, std::size_t>> runs;
      std::array<std::size_t, 2> at{};
      if (allOn || !separatingRuns(seq, runs) || !(runs.empty() || pickCutPoints(seq, across, at)))
        return -1;
    }

    // 1) Vertices on crossed edges (every cell around the edge gains the vertex).
    subtractAround(c, crossings, touched);
    for (auto& [e, x] : crossings) {
      const Eigen::Vector3d& p = m.rest[m.particleOf(x.dart)];
      const Eigen::Vector3d& q = m.rest[m.particleOf(lcc.alpha<0>(x.dart))];
      const std::uint32_t w = splitEdge(x.dart, p + x.t * (q - p), wall, change, touched);
      side[w] = 0;
    }
    // 2) Faces with both sides get an edge between their two cut points.
    for (const auto& face : facesOfCell(c)) {
      std::size_t i = 0, j = 0;
      if (!faceCutPositions(face, side, i, j))
        continue;
      if (i > j)
        std::swap(i, j);
      if (j - i == 1 || (i == 0 && j == face.size() - 1))
        continue;
      // A face that is not flat splits into triangles other than its own: the cell across it
      // changes volume too.
      if (!lcc.is_free<3>(face[0]))
        touched.push_back(m.cellOf(lcc.alpha<3>(face[0])));
      splitFace(face, i, j);
    }
    // 3) The loop, then 4) the split: two new polygons along it.
    std::vector<Dart> ordered;
    if (!loopBetweenSides(c, side, ordered))
      return -1;
    const std::uint32_t newCell = splitVolume(c, ordered, wall, change);
    // 5) Embeddings of both parts and of every cell that gained a vertex.
    touched.push_back(c);
    touched.push_back(newCell);
    return newCell;
  }

  /// The loop of cell c's edges that join two cut points between a '+' and a '-' face, as
  /// darts in the '+' faces, in order. False when they do not form a single loop.
  bool loopBetweenSides(std::uint32_t c, const Sides& side, std::vector<Dart>& ordered) const {
    const auto faces2 = facesOfCell(c);
    std::unordered_map<const void*, int> faceSide; // forward dart -> side of its face
    for (const auto& face : faces2) {
      int s = 0;
      for (Dart f : face)
        if (side.at(m.particleOf(f)) != 0)
          s = side.at(m.particleOf(f));
      for (Dart f : face) {
        faceSide[&*f] = s;
        faceSide[&*lcc.alpha<0>(f)] = s;
      }
    }
    // Loop darts on the '+' side: a dart x in a '+' face whose edge joins two cut points and
    // whose alpha2 neighbour lies in a '-' face.
    std::vector<Dart> loop;
    for (const auto& face : faces2)
      for (Dart f : face) {
        if (faceSide[&*f] <= 0)
          continue;
        const Dart g = lcc.alpha<0>(f);
        if (side.at(m.particleOf(f)) != 0 || side.at(m.particleOf(g)) != 0)
          continue;
        if (faceSide[&*lcc.alpha<2>(f)] >= 0)
          continue;
        loop.push_back(f);
      }
    if (loop.size() < 3)
      return false;
    // Order the loop: from dart f (at a, edge a-b in a '+' face) the next loop edge starts at b.
    ordered = {loop[0]};
    std::vector<bool> used(loop.size(), false);
    used[0] = true;
    while (ordered.size() < loop.size()) {
      const std::uint32_t b = m.particleOf(lcc.alpha<0>(ordered.back()));
      bool found = false;
      for (std::size_t k = 0; k < loop.size() && !found; ++k)
        if (!used[k] && m.particleOf(loop[k]) == b) {
          used[k] = true;
          ordered.push_back(loop[k]);
          found = true;
        }
      if (!found)
        return false; // not a single loop
    }
    return m.particleOf(lcc.alpha<0>(ordered.back())) == m.particleOf(ordered.front());
  }

  /// Removes the mass contributions of every cell that the coming edge splits will touch.
  template <class Map>
  void subtractAround(std::uint32_t c, const Map& crossings, std::vector<std::uint32_t>& touched) {
    std::set<std::uint32_t> cells{c};
    for (const auto& [e, x] : crossings)
      for (Dart d : orbit<0, 2, 3>(x.dart))
        cells.insert(m.cellOf(d));
    for (std::uint32_t k : cells) {
      if (std::find(subtracted.begin(), subtracted.end(), k) != subtracted.end())
        continue;
      subtractContribution(k);
      subtracted.push_back(k);
      touched.push_back(k);
    }
  }
  std::vector<std::uint32_t> subtracted; ///< cells whose mass share is out until re-added
  std::vector<std::uint32_t> orbitTouched; ///< cells that now hold a newly split-off particle

  /// Splits cell c along the ordered loop (darts in '+' faces). The '-' part becomes a new
  /// cell. For a @p wall split both new faces are cut walls; otherwise they are sewn to each
  /// other (an inner face). Returns the new cell id.
  std::uint32_t splitVolume(std::uint32_t c, const std::vector<Dart>& loop, bool wall, CutChange& change) {
    const std::size_t n = loop.size();
    // Polygon A closes the '+' part, polygon B the '-' part. For loop edge k (x = loop[k] at
    // w_k, y = alpha2(x) in the '-' face): A gets darts aK (at w_k) and aK' (at w_k+1)
    // alpha2-linked to x and alpha0(x); B likewise to y and alpha0(y).
    std::vector<Dart> a0(n), a1(n), b0(n), b1(n);
    std::vector<Dart> xs(loop), ys(n);
    for (std::size_t k = 0; k < n; ++k)
      ys[k] = lcc.alpha<2>(xs[k]);
    const bool cut = wall;
    for (std::size_t k = 0; k < n; ++k) {
      a0[k] = lcc.create_dart();
      a1[k] = lcc.create_dart();
      b0[k] = lcc.create_dart();
      b1[k] = lcc.create_dart();
      const Dart x = xs[k], x0 = lcc.alpha<0>(x), y = ys[k], y0 = lcc.alpha<0>(y);
      lcc.unlink_alpha<2>(x);
      lcc.unlink_alpha<2>(x0);
      lcc.basic_link_alpha<2>(x, a0[k]);
      lcc.basic_link_alpha<2>(x0, a1[k]);
      lcc.basic_link_alpha<2>(y, b0[k]);
      lcc.basic_link_alpha<2>(y0, b1[k]);
      lcc.basic_link_alpha<0>(a0[k], a1[k]);
      lcc.basic_link_alpha<0>(b0[k], b1[k]);
      setFlags(a0[k], !lcc.is_marked(x, m.forwardMark), cut);
      setFlags(a1[k], !lcc.is_marked(x0, m.forwardMark), cut);
      setFlags(b0[k], !lcc.is_marked(y, m.forwardMark), cut, wall);
      setFlags(b1[k], !lcc.is_marked(y0, m.forwardMark), cut, wall);
      for (auto [nd, od] : {std::pair{a0[k], x}, {a1[k], x0}, {b0[k], y}, {b1[k], y0}}) {
        lcc.set_dart_attribute<0>(nd, lcc.attribute<0>(od));
        lcc.set_dart_attribute<1>(nd, lcc.attribute<1>(od));
        lcc.set_dart_attribute<3>(nd, lcc.attribute<3>(od));
      }
    }
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t next = (k + 1) % n;
      lcc.basic_link_alpha<1>(a1[k], a0[next]);
      lcc.basic_link_alpha<1>(b1[k], b0[next]);
      if (!wall) {
        lcc.basic_link_alpha<3>(a0[k], b0[k]);
        lcc.basic_link_alpha<3>(a1[k], b1[k]);
      }
    }
    // The '-' part gets a new volume attribute.
    const std::uint32_t nc = std::uint32_t(m.cellVolume.size());
    gm::VolumeAttr va = lcc.create_attribute<3>();
    va->info() = nc;
    m.cellVolume.push_back(0);
    m.cellTissue.push_back(m.cellTissue[c]);
    m.cellAttr.push_back(va);
    m.cellAlive.push_back(1);
    for (Dart d : orbit<0, 1, 2>(b0[0]))
      lcc.set_dart_attribute<3>(d, va);
    m.cellAttr[c]->set_dart(a0[0]);
    change.newCells.push_back(nc);
    change.newCellSource.push_back(c);
    faceLinksChanged(c);
    faceLinksChanged(nc);
    if (!wall)
      return nc; // the parts stay sewn: no orbit falls apart
    ++change.splitCells;
    ++change.dissociatedFaces;
    // Orbits of the loop's vertices and edges: each may have fallen apart.
    for (std::size_t k = 0; k < n; ++k) {
      splitVertexIfApart(a0[k], b0[k], change);
      splitEdgeIfApart(a0[k], b0[k]);
    }
    return nc;
  }

  /// Re-derives volumes, vertex lists and masses of the touched cells.
  void refresh(std::vector<std::uint32_t>& touched, CutChange& change) {
    touched.insert(touched.end(), orbitTouched.begin(), orbitTouched.end());
    orbitTouched.clear();
    std::sort(touched.begin(), touched.end());
    touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    for (std::uint32_t c : touched) {
      const bool wasOut = std::find(subtracted.begin(), subtracted.end(), c) != subtracted.end();
      if (!wasOut && !cellVertices(c).empty())
        subtractContribution(c);
      m.cellVolume[c] = cellVolumeOf(c);
      rowEdits[c] = verticesOfCell(c, &dirtyEdges);
      addContribution(c);
      if (std::find(change.newCells.begin(), change.newCells.end(), c) == change.newCells.end())
        change.changedCells.push_back(c);
      else
        addCellToGrid(c);
    }
    // Subtracting and re-adding shares can leave a particle whose only cell is a sliver a
    // round-off below zero: it weighs nothing.
    for (std::uint32_t c : touched)
      for (std::uint32_t p : cellVertices(c))
        if (m.mass[p] < 0 && m.mass[p] > -1e-12 * m.materials[m.cellTissue[c]].density * h * h * h) m.mass[p] = 0;
    subtracted.clear();
  }

  CutChange cutStep(const std::vector<SweptTriangle>& tris) {
    CutChange change;
    ++stepCounter;
    std::set<std::uint32_t> candidates(pending.begin(), pending.end());
    for (const auto& t : orientBatch(tris)) {
      const std::size_t before = swept.size();
      addSwept(t);
      if (swept.size() == before)
        continue;
      const Eigen::Vector3d r = Eigen::Vector3d::Constant(1.5 * h);
      const Eigen::Vector3d lo = t[0].cwiseMin(t[1]).cwiseMin(t[2]) - r;
      const Eigen::Vector3d hi = t[0].cwiseMax(t[1]).cwiseMax(t[2]) + r;
      forBuckets(lo, hi, [&](std::int64_t k) {
        auto it = cellGrid.find(k);
        if (it != cellGrid.end())
          candidates.insert(it->second.begin(), it->second.end());
      });
    }
    pending.clear();
    distanceCache.clear();
    std::vector<std::uint32_t> touched;
    if (settings.mode == CutMode::Snap) {
      for (std::uint32_t c : candidates)
        if (m.cellAlive[c])
          snapCell(c, change, touched);
    } else {
      for (std::uint32_t c : candidates) {
        if (!m.cellAlive[c])
          continue;
        if (std::abs(m.cellVolume[c]) < kSliverVolume * h * h * h) {
          // A sliver left by earlier splits: splitting it again only makes thinner ones (a
          // sheet that folds back over it, or round-off, crosses it at every step), so it is
          // cut along its faces instead.
          const std::size_t before = change.dissociatedFaces;
          snapCell(c, change, touched);
          change.sliverCells += change.dissociatedFaces > before;
          refresh(touched, change);
          touched.clear();
          continue;
        }
        const CellState s = trySplitPasses(c, change, touched);
        for (std::uint32_t part : waitingParts)
          pending.insert(part);
        change.waitingCells += waitingParts.size();
        waitingParts.clear();
        if (s == CellState::Waiting) {
          pending.insert(c);
          ++change.waitingCells;
        } else if (s == CellState::Skipped) {
          change.skippedCells += skippedOnce.insert(c).second;
          snapCell(c, change, touched); // fall back to the faces we have
        }
        refresh(touched, change);
        touched.clear();
      }
    }
    refresh(touched, change);
    std::sort(change.changedCells.begin(), change.changedCells.end());
    change.changedCells.erase(std::unique(change.changedCells.begin(), change.changedCells.end()),
                              change.changedCells.end());
    flushBody(change);
    return change;
  }

  /// Snap mode: dissociate the sewn faces of cell c whose dual segment crosses the surface.
  void snapCell(std::uint32_t c, CutChange& change, std::vector<std::uint32_t>& touched) {
    const Eigen::Vector3d mine = centroidOf(c);
    for (const auto& face : facesOfCell(c)) {
      if (lcc.is_free<3>(face[0]))
        continue;
      const std::uint32_t other = m.cellOf(lcc.alpha<3>(face[0]));
      const Eigen::Vector3d theirs = centroidOf(other);
      // Sides by the sign of the distance, a centroid on the surface counting as '+', so a
      // face between a cell centred on the surface and its neighbours is decided once.
      if ((signedDistance(mine) >= 0) == (signedDistance(theirs) >= 0) || crossing(mine, theirs) < 0)
        continue;
      dissociateFace(face, change);
      touched.push_back(c);
      touched.push_back(other);
    }
  }
};

Cutter::Cutter(TissueMap& map, const CutSettings& settings)
    : impl_(std::make_unique<Impl>(map.impl(), settings)) {}
Cutter::~Cutter() = default;

CutChange Cutter::cut(const std::vector<SweptTriangle>& swept) { return impl_->cutStep(swept); }

const std::vector<SweptTriangle>& Cutter::sweptSurface() const { return impl_->swept; }
std::size_t Cutter::cellCount() const { return impl_->m.cellAlive.size(); }
bool Cutter::cellAlive(std::uint32_t c) const { return impl_->m.cellAlive[c] != 0; }
Eigen::Vector3d Cutter::cellCentroid(std::uint32_t c) const { return impl_->centroidOf(c); }

std::vector<int> Cutter::pieceOfCells() const {
  const Impl& I = *impl_;
  I.refreshAdjacency();
  const auto& adj = I.adjacency;
  const std::size_t n = I.m.cellAlive.size();
  std::vector<int> piece(n, -1);
  int pieces = 0;
  for (std::uint32_t s = 0; s < n; ++s) {
    if (!I.m.cellAlive[s] || piece[s] >= 0)
      continue;
    std::vector<std::uint32_t> stack{s};
    piece[s] = pieces;
    while (!stack.empty()) {
      const std::uint32_t c = stack.back();
      stack.pop_back();
      for (std::uint32_t k = adj.offsets[c]; k < adj.offsets[c + 1]; ++k) {
        const std::uint32_t o = adj.data[k];
        if (piece[o] < 0) {
          piece[o] = pieces;
          stack.push_back(o);
        }
      }
    }
    ++pieces;
  }
  return piece;
}

std::size_t Cutter::countPieces() const {
  const std::vector<int> piece = pieceOfCells();
  int most = -1;
  for (int p : piece)
    most = std::max(most, p);
  return std::size_t(most + 1);
}

CutChange Cutter::exciseCells(const std::vector<std::uint32_t>& cells) {
  Impl& I = *impl_;
  CutChange change;
  std::set<std::uint32_t> removed;
  for (std::uint32_t c : cells)
    if (c < I.m.cellAlive.size() && I.m.cellAlive[c])
      removed.insert(c);
  std::vector<std::uint32_t> touched;
  // 1) Isolate: dissociate every face between a removed and a kept cell.
  for (std::uint32_t c : removed)
    for (const auto& face : I.facesOfCell(c)) {
      if (I.lcc.is_free<3>(face[0]))
        continue;
      const std::uint32_t other = I.m.cellOf(I.lcc.alpha<3>(face[0]));
      if (removed.count(other))
        continue;
      I.dissociateFace(face, change);
      touched.push_back(other);
    }
  I.refresh(touched, change);
  // 2) Delete: the particles and edges of the isolated region belong to it alone now.
  std::vector<gm::Dart> doomed;
  for (std::uint32_t c : removed) {
    I.subtractContribution(c);
    const std::vector<gm::Dart> darts = I.cellDarts(c);
    doomed.insert(doomed.end(), darts.begin(), darts.end());
    I.m.cellAlive[c] = 0;
    I.faceLinksChanged(c);
    I.m.cellVolume[c] = 0;
    I.rowEdits[c].clear();
    change.removedCells.push_back(c);
  }
  for (gm::Dart d : doomed) {
    I.m.particleAlive[I.m.particleOf(d)] = 0;
    I.m.edgeAlive[I.m.edgeOf(d)] = 0;
  }
  for (gm::Dart d : doomed)
    if (!I.lcc.is_free<3>(d))
      I.lcc.unlink_alpha<3>(d);
  for (gm::Dart d : doomed)
    I.lcc.erase_dart(d);
  for (std::size_t p = 0; p < I.m.particleAlive.size(); ++p)
    if (!I.m.particleAlive[p]) {
      I.m.vertexAttr[p] = gm::VertexAttr{};
      I.m.mass[p] = 0;
    }
  for (std::size_t e = 0; e < I.m.edgeAlive.size(); ++e)
    if (!I.m.edgeAlive[e]) {
      I.m.edgeAttr[e] = gm::EdgeAttr{};
      I.m.edgeStiffness[e] = 0;
      I.dirtyEdges.push_back(std::uint32_t(e));
    }
  for (std::uint32_t c : removed)
    I.m.cellAttr[c] = gm::VolumeAttr{};
  std::sort(change.changedCells.begin(), change.changedCells.end());
  change.changedCells.erase(std::unique(change.changedCells.begin(), change.changedCells.end()),
                            change.changedCells.end());
  // A removed cell is not a changed one.
  change.changedCells.erase(std::remove_if(change.changedCells.begin(), change.changedCells.end(),
                                           [&](std::uint32_t c) { return removed.count(c) > 0; }),
                            change.changedCells.end());
  I.flushBody(change);
  return change;
}

} // namespace incise::engine
