#include "incise/engine/lattice_body.h"

#include <algorithm>
#include <map>
#include <set>

#include "incise/base/error.h"

namespace incise::engine {

std::uint32_t latticeParticleId(const std::array<int, 3>& cells, int i, int j, int k) {
  return static_cast<std::uint32_t>(i + (cells[0] + 1) * (j + (cells[1] + 1) * k));
}

std::uint32_t latticeCellId(const std::array<int, 3>& cells, int i, int j, int k) {
  return static_cast<std::uint32_t>(i + cells[0] * (j + cells[1] * k));
}

BodyDef makeLatticeBody(const std::array<int, 3>& cells, double spacing, const Material& material,
                        const Eigen::Vector3d& origin) {
  return makeLatticeBody(cells, spacing, std::vector<Material>{material},
                         [](int, int, int) { return std::uint8_t{0}; }, origin);
}

BodyDef makeLatticeBody(const std::array<int, 3>& cells, double spacing,
                        const std::vector<Material>& materials,
                        const std::function<std::uint8_t(int, int, int)>& tissueOf,
                        const Eigen::Vector3d& origin) {
  if (cells[0] < 1 || cells[1] < 1 || cells[2] < 1)
    throw InputError("makeLatticeBody: every cell count must be >= 1");
  if (!(spacing > 0.0)) throw InputError("makeLatticeBody: spacing must be > 0 mm");
  if (materials.empty()) throw InputError("makeLatticeBody: at least one material is needed");
  const int nx = cells[0], ny = cells[1], nz = cells[2];
  BodyDef b;
  b.materials = materials;
  b.restPositions.reserve(static_cast<std::size_t>(nx + 1) * (ny + 1) * (nz + 1));
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i)
        b.restPositions.push_back(origin + spacing * Eigen::Vector3d(i, j, k));
  const double volume = spacing * spacing * spacing;
  b.cellOffsets.assign(1, 0);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        for (int c = 0; c < 8; ++c)
          b.cellParticles.push_back(latticeParticleId(cells, i + (c & 1), j + ((c >> 1) & 1),
                                                      k + ((c >> 2) & 1)));
        b.cellOffsets.push_back(static_cast<std::uint32_t>(b.cellParticles.size()));
        b.cellVolumes.push_back(volume);
        const std::uint8_t t = tissueOf(i, j, k);
        if (t >= materials.size()) throw InputError("makeLatticeBody: tissue index out of range");
        b.cellTissue.push_back(t);
      }
  // Each lattice edge once: along x, y and z from every corner that has a successor.
  auto addEdge = [&](std::uint32_t a, std::uint32_t c, double stiff) {
    b.edges.push_back({a, c});
    b.edgeStiffness.push_back(stiff);
  };
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        const std::uint32_t p = latticeParticleId(cells, i, j, k);
        // Stiffness from an adjacent cell's tissue (the first one found).
        auto stiffAt = [&](int ci, int cj, int ck) {
          ci = std::clamp(ci, 0, nx - 1);
          cj = std::clamp(cj, 0, ny - 1);
          ck = std::clamp(ck, 0, nz - 1);
          return materials[tissueOf(ci, cj, ck)].edgeStiffness;
        };
        if (i < nx) addEdge(p, latticeParticleId(cells, i + 1, j, k), stiffAt(i, j, k));
        if (j < ny) addEdge(p, latticeParticleId(cells, i, j + 1, k), stiffAt(i, j, k));
        if (k < nz) addEdge(p, latticeParticleId(cells, i, j, k + 1), stiffAt(i, j, k));
      }
  b.masses.assign(b.restPositions.size(), 0.0);
  recomputeMasses(b);
  return b;
}

void recomputeMasses(BodyDef& body) {
  std::vector<double> m(body.particleCount(), 0.0);
  std::vector<std::uint8_t> used(body.particleCount(), 0);
  for (std::size_t c = 0; c < body.cellCount(); ++c) {
    const std::uint32_t b = body.cellOffsets[c], e = body.cellOffsets[c + 1];
    if (e == b) continue;
    const double rho = body.materials.at(body.cellTissue.at(c)).density;
    const double share = rho * body.cellVolumes.at(c) / static_cast<double>(e - b);
    for (std::uint32_t k = b; k < e; ++k) {
      m[body.cellParticles[k]] += share;
      used[body.cellParticles[k]] = 1;
    }
  }
  body.masses.resize(body.particleCount(), 0.0);
  for (std::size_t p = 0; p < m.size(); ++p)
    if (used[p]) body.masses[p] = m[p];
}

BodyDef cutBodyAlongPlane(const BodyDef& body, const Eigen::Vector3d& point,
                          const Eigen::Vector3d& normal, TopologyChange* outChange) {
  const std::size_t nc = body.cellCount(), np = body.particleCount();
  // Side of each cell by its centroid.
  std::vector<std::uint8_t> positive(nc, 0);
  for (std::size_t c = 0; c < nc; ++c) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    const std::uint32_t b = body.cellOffsets[c], e = body.cellOffsets[c + 1];
    for (std::uint32_t k = b; k < e; ++k) centroid += body.restPositions[body.cellParticles[k]];
    if (e > b) centroid /= static_cast<double>(e - b);
    positive[c] = (centroid - point).dot(normal) > 0.0 ? 1 : 0;
  }
  // Particles used by both sides get a copy for the positive side.
  std::vector<std::uint8_t> usedNeg(np, 0), usedPos(np, 0);
  for (std::size_t c = 0; c < nc; ++c)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      (positive[c] ? usedPos : usedNeg)[body.cellParticles[k]] = 1;
  BodyDef out = body;
  TopologyChange change;
  constexpr std::uint32_t kNoCopy = 0xffffffffu;
  change.oldParticleCount = static_cast<std::uint32_t>(np);
  change.oldCellCount = static_cast<std::uint32_t>(nc);
  std::vector<std::uint32_t> copyOf(np, kNoCopy);
  for (std::size_t p = 0; p < np; ++p)
    if (usedNeg[p] && usedPos[p]) {
      copyOf[p] = static_cast<std::uint32_t>(out.restPositions.size());
      out.restPositions.push_back(body.restPositions[p]);
      out.masses.push_back(body.masses[p]);
      change.newParticleSources.push_back(static_cast<std::uint32_t>(p));
    }
  for (std::size_t c = 0; c < nc; ++c) {
    if (!positive[c]) continue;
    bool changed = false;
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k) {
      const std::uint32_t p = body.cellParticles[k];
      if (copyOf[p] != kNoCopy) {
        out.cellParticles[k] = copyOf[p];
        changed = true;
      }
    }
    if (changed) {
      change.changedCells.push_back(static_cast<std::uint32_t>(c));
      for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k) {
        change.touchedParticles.push_back(body.cellParticles[k]);
        change.touchedParticles.push_back(out.cellParticles[k]);
      }
    }
  }
  std::sort(change.touchedParticles.begin(), change.touchedParticles.end());
  change.touchedParticles.erase(std::unique(change.touchedParticles.begin(), change.touchedParticles.end()),
                                change.touchedParticles.end());
  change.dissociatedFaces = change.changedCells.empty() ? 0 : 1;
  // Rebuild edges: an old edge survives on each side that has a cell holding both ends.
  std::vector<std::vector<std::uint32_t>> cellsOf(np);
  for (std::size_t c = 0; c < nc; ++c)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      cellsOf[body.cellParticles[k]].push_back(static_cast<std::uint32_t>(c));
  out.edges.clear();
  out.edgeStiffness.clear();
  for (std::size_t e = 0; e < body.edges.size(); ++e) {
    const std::uint32_t a = body.edges[e][0], c = body.edges[e][1];
    bool side[2] = {false, false};
    for (std::uint32_t ca : cellsOf[a])
      if (std::binary_search(cellsOf[c].begin(), cellsOf[c].end(), ca)) side[positive[ca]] = true;
    const double stiff = e < body.edgeStiffness.size() ? body.edgeStiffness[e] : 1.0;
    const bool loose = cellsOf[a].empty() || cellsOf[c].empty();
    if (side[0] || (loose && !side[1])) {
      out.edges.push_back({a, c});
      out.edgeStiffness.push_back(stiff);
    }
    if (side[1]) {
      const std::uint32_t a2 = copyOf[a] != kNoCopy ? copyOf[a] : a;
      const std::uint32_t c2 = copyOf[c] != kNoCopy ? copyOf[c] : c;
      out.edges.push_back({a2, c2});
      out.edgeStiffness.push_back(stiff);
    }
  }
  recomputeMasses(out);
  if (outChange) *outChange = std::move(change);
  return out;
}

} // namespace incise::engine
