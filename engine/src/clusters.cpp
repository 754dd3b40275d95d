#include "incise/engine/clusters.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <queue>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "incise/base/error.h"
#include "csr_patch.h"

namespace incise::engine {

CellGraph buildCellGraph(const BodyDef& body) {
  const std::size_t nc = body.cellCount(), np = body.particleCount();
  // particle -> cells CSR
  std::vector<std::uint32_t> pOff(np + 1, 0);
  for (std::uint32_t p : body.cellParticles) ++pOff[p + 1];
  for (std::size_t p = 0; p < np; ++p) pOff[p + 1] += pOff[p];
  std::vector<std::uint32_t> pCells(pOff.back());
  std::vector<std::uint32_t> fill(pOff.begin(), pOff.end() - 1);
  for (std::size_t c = 0; c < nc; ++c)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      pCells[fill[body.cellParticles[k]]++] = static_cast<std::uint32_t>(c);
  CellGraph g;
  std::vector<std::uint32_t> offsets(1, 0), row;
  for (std::size_t c = 0; c < nc; ++c) {
    row.clear();
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k) {
      const std::uint32_t p = body.cellParticles[k];
      for (std::uint32_t t = pOff[p]; t < pOff[p + 1]; ++t)
        if (pCells[t] != c) row.push_back(pCells[t]);
    }
    std::sort(row.begin(), row.end());
    row.erase(std::unique(row.begin(), row.end()), row.end());
    g.neighbours.insert(g.neighbours.end(), row.begin(), row.end());
    offsets.push_back(static_cast<std::uint32_t>(g.neighbours.size()));
  }
  g.rows.assignCompact(offsets);
  return g;
}

ParticleCells particleCellIncidence(const BodyDef& body) {
  const std::size_t nc = body.cellCount(), np = body.particleCount();
  ParticleCells pc;
  std::vector<std::uint32_t> offsets(np + 1, 0);
  for (std::uint32_t p : body.cellParticles) ++offsets[p + 1];
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  pc.cells.resize(offsets.back());
  std::vector<std::uint32_t> fill(offsets.begin(), offsets.end() - 1);
  for (std::size_t c = 0; c < nc; ++c)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      pc.cells[fill[body.cellParticles[k]]++] = static_cast<std::uint32_t>(c);
  pc.rows.assignCompact(offsets);
  return pc;
}

std::vector<std::uint32_t> updateCellGraph(const BodyDef& body, const TopologyChange& change,
                                           ParticleCells& ioIncidence, CellGraph& ioGraph) {
  const std::size_t np = body.particleCount();
  const std::size_t oldNp = ioIncidence.rows.rows();
  // Cells whose particle list may differ: their incidence entries are re-derived.
  std::vector<std::uint32_t> edited = change.changedCells;
  edited.insert(edited.end(), change.removedCells.begin(), change.removedCells.end());
  for (const auto& nc2 : change.newCells) edited.push_back(nc2[0]);
  std::sort(edited.begin(), edited.end());
  edited.erase(std::unique(edited.begin(), edited.end()), edited.end());
  auto isEdited = [&](std::uint32_t c) { return std::binary_search(edited.begin(), edited.end(), c); };

  // 1) Incidence rows of the touched particles: their old cells that were not edited, plus
  //    the edited cells that hold them now.
  const std::vector<std::uint32_t>& touched = change.touchedParticles;
  std::vector<std::vector<std::uint32_t>> rows(touched.size());
  auto rowOf = [&](std::uint32_t p) -> std::vector<std::uint32_t>* {
    const auto it = std::lower_bound(touched.begin(), touched.end(), p);
    return (it != touched.end() && *it == p) ? &rows[static_cast<std::size_t>(it - touched.begin())] : nullptr;
  };
  std::vector<std::uint32_t> oldCellsOfTouched; // for the graph rows below
  for (std::size_t k = 0; k < touched.size(); ++k) {
    const std::uint32_t p = touched[k];
    if (p >= oldNp) continue;
    for (std::uint32_t t = ioIncidence.rows.begin(p); t < ioIncidence.rows.end(p); ++t) {
      const std::uint32_t c = ioIncidence.cells[t];
      oldCellsOfTouched.push_back(c);
      if (!isEdited(c)) rows[k].push_back(c);
    }
  }
  for (std::uint32_t c : edited)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k) {
      std::vector<std::uint32_t>* row = rowOf(body.cellParticles[k]);
      if (!row)
        throw InputError("topology change: particle " + std::to_string(body.cellParticles[k]) +
                         " of edited cell " + std::to_string(c) + " is missing from touchedParticles");
      row->push_back(c);
    }
  for (auto& row : rows) {
    std::sort(row.begin(), row.end());
    row.erase(std::unique(row.begin(), row.end()), row.end());
  }
  detail::patchRows(np, touched, rows, ioIncidence.rows, ioIncidence.cells);

  // 2) Graph rows: a pair of cells gained or lost a shared particle only through a touched
  //    particle, so the rows to redo are the cells around touched particles, before and after.
  std::vector<std::uint32_t> redo = std::move(oldCellsOfTouched);
  for (const auto& row : rows) redo.insert(redo.end(), row.begin(), row.end());
  redo.insert(redo.end(), edited.begin(), edited.end());
  std::sort(redo.begin(), redo.end());
  redo.erase(std::unique(redo.begin(), redo.end()), redo.end());
  std::vector<std::vector<std::uint32_t>> graphRows(redo.size());
  for (std::size_t k = 0; k < redo.size(); ++k) {
    const std::uint32_t c = redo[k];
    auto& row = graphRows[k];
    for (std::uint32_t t = body.cellOffsets[c]; t < body.cellOffsets[c + 1]; ++t) {
      const std::uint32_t p = body.cellParticles[t];
      for (std::uint32_t u = ioIncidence.rows.begin(p); u < ioIncidence.rows.end(p); ++u)
        if (ioIncidence.cells[u] != c) row.push_back(ioIncidence.cells[u]);
    }
    std::sort(row.begin(), row.end());
    row.erase(std::unique(row.begin(), row.end()), row.end());
  }
  detail::patchRows(body.cellCount(), redo, graphRows, ioGraph.rows, ioGraph.neighbours);
  return redo;
}

Eigen::Vector3d cellCentroid(const BodyDef& body, std::uint32_t c) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const std::uint32_t b = body.cellOffsets[c], e = body.cellOffsets[c + 1];
  for (std::uint32_t k = b; k < e; ++k) sum += body.restPositions[body.cellParticles[k]];
  if (e > b) sum /= static_cast<double>(e - b);
  return sum;
}

std::vector<Eigen::Vector3d> cellCentroids(const BodyDef& body) {
  std::vector<Eigen::Vector3d> out(body.cellCount());
  for (std::size_t c = 0; c < body.cellCount(); ++c) out[c] = cellCentroid(body, static_cast<std::uint32_t>(c));
  return out;
}

double characteristicCellSize(const BodyDef& body) {
  double vol = 0.0;
  std::size_t n = 0;
  for (std::size_t c = 0; c < body.cellCount(); ++c)
    if (c < body.cellVolumes.size() && body.cellVolumes[c] > 0.0) {
      vol += body.cellVolumes[c];
      ++n;
    }
  if (n > 0) return std::cbrt(vol / static_cast<double>(n));
  double len = 0.0;
  for (const auto& e : body.edges) len += (body.restPositions[e[0]] - body.restPositions[e[1]]).norm();
  return body.edges.empty() ? 1.0 : len / static_cast<double>(body.edges.size());
}

std::vector<std::uint32_t> growCluster(const BodyDef& body, const CellGraph& graph,
                                       const std::vector<Eigen::Vector3d>& centroids,
                                       std::uint32_t seed, double radius) {
  // Breadth-first over the graph so the cluster stays connected. The visited marks live in
  // a per-thread array sized to the cells and are cleared after use, so growing one cluster
  // costs its neighbourhood, not the body.
  thread_local std::vector<std::uint8_t> mark;
  if (mark.size() < body.cellCount()) mark.assign(body.cellCount(), 0);
  std::vector<std::uint32_t> out{seed};
  std::deque<std::uint32_t> queue{seed};
  const std::uint8_t tissue = body.cellTissue[seed];
  const double r2 = radius * radius;
  std::vector<std::uint32_t> visited{seed};
  mark[seed] = 1;
  struct Clear {
    std::vector<std::uint8_t>& mark;
    std::vector<std::uint32_t>& visited;
    ~Clear() {
      for (std::uint32_t c : visited) mark[c] = 0;
    }
  } clear{mark, visited};
  while (!queue.empty()) {
    const std::uint32_t c = queue.front();
    queue.pop_front();
    for (std::uint32_t t = graph.rows.begin(c); t < graph.rows.end(c); ++t) {
      const std::uint32_t n = graph.neighbours[t];
      if (mark[n]) continue;
      mark[n] = 1;
      visited.push_back(n);
      if (body.cellTissue[n] != tissue) continue;
      if ((centroids[n] - centroids[seed]).squaredNorm() > r2) continue;
      out.push_back(n);
      queue.push_back(n);
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

ClusterLayout seedClusters(const BodyDef& body, const CellGraph& graph,
                           const ClusterOptions& options) {
  ClusterLayout layout;
  const std::size_t nc = body.cellCount();
  if (nc == 0) return layout;
  const double cell = characteristicCellSize(body);
  const auto centroids = cellCentroids(body);
  Eigen::Vector3d lo = centroids[0], hi = centroids[0];
  for (const auto& c : centroids) {
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  double volume = 0.0;
  for (std::size_t c = 0; c < nc; ++c)
    volume += c < body.cellVolumes.size() ? body.cellVolumes[c] : cell * cell * cell;
  double spacing = 0.0;
  if (options.count > 0) spacing = std::cbrt(volume / static_cast<double>(options.count));
  double radius = options.radius;
  if (radius < 0.0 || !std::isfinite(radius))
    throw InputError("solver options: clusters.radius must be a finite value >= 0 mm (0 derives it)");
  if (radius == 0.0) radius = spacing > 0.0 ? std::max(spacing, cell) : 2.0 * cell;
  if (radius < cell * (1.0 - 1e-9)) {
    std::ostringstream s;
    s << "solver options: clusters.radius " << radius << " mm is smaller than a cell (" << cell
      << " mm); use at least one cell size or 0 to derive it";
    throw InputError(s.str());
  }
  if (spacing == 0.0) spacing = radius;
  layout.radius = radius;

  // Grid seeding: one seed per occupied grid bin, the cell nearest the bin centre.
  const Eigen::Vector3d ext = hi - lo;
  std::array<long, 3> n{};
  for (int a = 0; a < 3; ++a) n[a] = std::max<long>(1, std::lround(std::ceil(ext[a] / spacing + 1e-9)));
  const std::size_t bins = static_cast<std::size_t>(n[0] * n[1] * n[2]);
  std::vector<std::uint32_t> best(bins, std::numeric_limits<std::uint32_t>::max());
  std::vector<double> bestD(bins, std::numeric_limits<double>::infinity());
  for (std::size_t c = 0; c < nc; ++c) {
    if (body.cellOffsets[c + 1] == body.cellOffsets[c]) continue;
    std::array<long, 3> b{};
    for (int a = 0; a < 3; ++a)
      b[a] = std::clamp<long>(static_cast<long>((centroids[c][a] - lo[a]) / spacing), 0, n[a] - 1);
    const std::size_t bin = static_cast<std::size_t>(b[0] + n[0] * (b[1] + n[1] * b[2]));
    Eigen::Vector3d centre = lo + spacing * Eigen::Vector3d(b[0] + 0.5, b[1] + 0.5, b[2] + 0.5);
    for (int a = 0; a < 3; ++a)
      if (n[a] == 1) centre[a] = 0.5 * (lo[a] + hi[a]);
    const double d = (centroids[c] - centre).squaredNorm();
    if (d < bestD[bin]) {
      bestD[bin] = d;
      best[bin] = static_cast<std::uint32_t>(c);
    }
  }
  std::vector<std::uint8_t> covered(nc, 0);
  auto add = [&](std::uint32_t seed) {
    auto cells = growCluster(body, graph, centroids, seed, radius);
    for (std::uint32_t c : cells) covered[c] = 1;
    layout.cells.push_back(std::move(cells));
    layout.seedCell.push_back(seed);
  };
  for (std::size_t bin = 0; bin < bins; ++bin)
    if (best[bin] != std::numeric_limits<std::uint32_t>::max()) add(best[bin]);
  for (std::size_t c = 0; c < nc; ++c)
    if (!covered[c] && body.cellOffsets[c + 1] > body.cellOffsets[c]) add(static_cast<std::uint32_t>(c));
  return layout;
}

std::vector<std::vector<std::uint32_t>> connectedPieces(const std::vector<std::uint32_t>& cells,
                                                        const CellGraph& graph) {
  // The state of each cell in a per-thread byte table over all cells (0: not in the set, 1:
  // in it, not reached yet, 2: reached), set for this set's cells only and cleared again on
  // the way out: O(set size + its graph edges), one byte read per graph edge (a cut rebuilds
  // the clusters it touched, thousands of cells each).
  thread_local std::vector<std::uint8_t> state;
  const std::size_t cellCount = graph.rows.rows();
  if (state.size() < cellCount) state.resize(cellCount, 0);
  for (std::uint32_t c : cells) state[c] = 1;
  std::vector<std::vector<std::uint32_t>> pieces;
  std::vector<std::uint32_t> queue;
  for (std::uint32_t s : cells) {
    if (state[s] != 1) continue;
    queue.assign(1, s);
    state[s] = 2;
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::uint32_t c = queue[head];
      for (std::uint32_t t = graph.rows.begin(c); t < graph.rows.end(c); ++t) {
        const std::uint32_t n = graph.neighbours[t];
        if (state[n] == 1) {
          state[n] = 2;
          queue.push_back(n);
        }
      }
    }
    std::sort(queue.begin(), queue.end());
    pieces.push_back(queue);
  }
  for (std::uint32_t c : cells) state[c] = 0;
  // Pieces come out ordered by their smallest cell (each starts at its smallest unreached one).
  return pieces;
}

namespace {

constexpr std::size_t kMinFarCells = 27;

/// Within one connected piece: the cells within the detour bound of the source (Dijkstra
/// through the graph) and the others.
void splitByDetour(const BodyDef& body, const CellGraph& graph, const std::vector<std::uint32_t>& piece,
                   std::uint32_t source, double detour, double slack, std::vector<std::uint32_t>& near,
                   std::vector<std::uint32_t>& far) {
  // Local index of each cell of the piece in a per-thread table over all cells (kNotIn
  // elsewhere), cleared again on the way out.
  constexpr std::uint32_t kNotIn = std::numeric_limits<std::uint32_t>::max();
  thread_local std::vector<std::uint32_t> local;
  if (local.size() < graph.rows.rows()) local.resize(graph.rows.rows(), kNotIn);
  for (std::uint32_t i = 0; i < piece.size(); ++i) local[piece[i]] = i;
  std::vector<Eigen::Vector3d> centre(piece.size());
  for (std::size_t i = 0; i < piece.size(); ++i) centre[i] = cellCentroid(body, piece[i]);
  std::vector<double> dist(piece.size(), std::numeric_limits<double>::infinity());
  using Item = std::pair<double, std::uint32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  const std::uint32_t s = local[source];
  dist[s] = 0.0;
  heap.push({0.0, s});
  while (!heap.empty()) {
    const auto [d, i] = heap.top();
    heap.pop();
    if (d > dist[i]) continue;
    const std::uint32_t c = piece[i];
    for (std::uint32_t t = graph.rows.begin(c); t < graph.rows.end(c); ++t) {
      const std::uint32_t j = local[graph.neighbours[t]];
      if (j == kNotIn) continue;
      const double nd = d + (centre[j] - centre[i]).norm();
      if (nd < dist[j]) {
        dist[j] = nd;
        heap.push({nd, j});
      }
    }
  }
  for (std::uint32_t c : piece) local[c] = kNotIn;
  for (std::size_t i = 0; i < piece.size(); ++i)
    (dist[i] <= detour * (centre[i] - centre[s]).norm() + slack ? near : far).push_back(piece[i]);
}

} // namespace

std::vector<std::vector<std::uint32_t>> piecesAroundCuts(const BodyDef& body, const CellGraph& graph,
                                                         const std::vector<std::uint32_t>& cells,
                                                         std::uint32_t seed, double detour, double slack) {
  std::vector<std::vector<std::uint32_t>> out;
  for (const auto& piece : connectedPieces(cells, graph)) {
    const std::uint32_t source = std::binary_search(piece.begin(), piece.end(), seed) ? seed : piece.front();
    std::vector<std::uint32_t> near, far;
    splitByDetour(body, graph, piece, source, detour, slack, near, far);
    // A far part of a few cells is a sliver behind the cut's end: too thin to fit on its own,
    // it stays with the near part.
    std::vector<std::vector<std::uint32_t>> parts;
    for (auto& rest : connectedPieces(far, graph)) {
      if (rest.size() >= kMinFarCells) {
        parts.push_back(std::move(rest));
      } else {
        near.insert(near.end(), rest.begin(), rest.end());
      }
    }
    std::sort(near.begin(), near.end());
    out.push_back(std::move(near));
    for (auto& part : parts) out.push_back(std::move(part));
  }
  return out;
}

std::vector<std::uint32_t> cellsParticles(const BodyDef& body,
                                          const std::vector<std::uint32_t>& cells) {
  // A cell list names each particle about eight times: take each once, through a per-thread
  // mark table over all particles (cleared again on the way out), and sort only those.
  thread_local std::vector<std::uint8_t> seen;
  if (seen.size() < body.particleCount()) seen.resize(body.particleCount(), 0);
  std::vector<std::uint32_t> out;
  for (std::uint32_t c : cells)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k) {
      const std::uint32_t p = body.cellParticles[k];
      if (!seen[p]) {
        seen[p] = 1;
        out.push_back(p);
      }
    }
  for (std::uint32_t p : out) seen[p] = 0;
  std::sort(out.begin(), out.end());
  return out;
}

bool isDegenerateParticleSet(const std::vector<Eigen::Vector3d>& positions,
                             const std::vector<std::uint32_t>& particles, double ratio) {
  std::vector<Eigen::Vector3d> points;
  points.reserve(particles.size());
  for (std::uint32_t p : particles) points.push_back(positions[p]);
  return isDegeneratePointSet(points, ratio);
}

bool isDegeneratePointSet(const std::vector<Eigen::Vector3d>& points, double ratio) {
  if (points.size() < 4) return true;
  // Unweighted on purpose: the question is geometric, and a heavy tissue's face inside a
  // light cluster must not make the cluster look flat.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += p;
  c /= static_cast<double>(points.size());
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    const Eigen::Vector3d q = p - c;
    a += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(a, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = es.eigenvalues();
  return !(ev[2] > 0.0) || ev[0] < ratio * ev[2];
}

} // namespace incise::engine
