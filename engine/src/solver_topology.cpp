// Solver: topology changes (cuts, excisions) and reclustering.
#include <algorithm>
#include <limits>
#include <sstream>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "incise/base/error.h"
#include "incise/engine/solver.h"

namespace incise::engine {

namespace {
constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
}

void Solver::applyTopologyChange(const BodyDef& updated, const TopologyChange& change) {
  const std::size_t oldNp = body_.particleCount(), oldNc = body_.cellCount();
  validateBody(updated);
  if (updated.particleCount() != oldNp + change.newParticleSources.size())
    throw InputError("topology change: the updated body has " +
                     std::to_string(updated.particleCount()) + " particles, expected " +
                     std::to_string(oldNp) + " + " +
                     std::to_string(change.newParticleSources.size()) + " new ones");
  for (std::uint32_t s : change.newParticleSources)
    if (s >= oldNp) throw InputError("topology change: a new particle's source is out of range");
  const std::size_t newNc = updated.cellCount();
  // previous cell -> updated cell
  std::vector<std::uint32_t> remap(oldNc);
  if (!change.cellRemap.empty()) {
    if (change.cellRemap.size() != oldNc)
      throw InputError("topology change: cellRemap must have one entry per previous cell");
    remap = change.cellRemap;
  } else {
    for (std::size_t c = 0; c < oldNc; ++c) remap[c] = c < newNc ? static_cast<std::uint32_t>(c) : kNone;
  }
  for (std::uint32_t c : change.removedCells) {
    if (c >= oldNc) throw InputError("topology change: a removed cell id is out of range");
    remap[c] = kNone;
  }
  for (const std::uint32_t c : remap)
    if (c != kNone && c >= newNc) throw InputError("topology change: cellRemap points past the updated cells");
  std::vector<std::uint8_t> changed(newNc, 0);
  for (std::uint32_t c : change.changedCells) {
    if (c >= newNc) throw InputError("topology change: a changed cell id is out of range");
    changed[c] = 1;
  }
  std::vector<std::vector<std::uint32_t>> newFrom(oldNc);
  for (const auto& nc : change.newCells) {
    if (nc[0] >= newNc || nc[1] >= oldNc)
      throw InputError("topology change: a new cell or its source is out of range");
    newFrom[nc[1]].push_back(nc[0]);
    changed[nc[0]] = 1;
  }

  // A fade in progress would straddle the change; settle it first.
  finishRecluster();
  const double energyBefore = kineticEnergy() + potentialEnergy();

  // Particle state: copies take their source's position and velocity (and pin).
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
    const std::uint32_t s = change.newParticleSources[k];
    x_.push_back(x_[s]);
    v_.push_back(v_[s]);
    lastGood_.push_back(lastGood_[s]);
    pinnedFlag_.push_back(pinnedFlag_[s]);
    if (pinnedFlag_[s]) {
      const auto it = std::find(pinned_.begin(), pinned_.end(), s);
      pinTarget_.push_back(pinTarget_[it - pinned_.begin()]);
      pinned_.push_back(static_cast<std::uint32_t>(oldNp + k));
    }
  }
  const std::vector<double> oldMasses = fitMass_;
  body_ = updated;
  fitMass_.resize(body_.particleCount());
  for (std::size_t p = 0; p < fitMass_.size(); ++p)
    fitMass_[p] = body_.masses[p] * (pinnedFlag_[p] ? options_.pinnedMassScale : 1.0);
  graph_ = buildCellGraph(body_);
  mls_ = MlsModel(body_, options_.mls);
  counters_.pseudoInverseClamps += mls_.clampedParticles();

  topoStats_ = TopologyStats{};
  std::vector<Cluster> next;
  std::vector<std::uint8_t> candidate;
  next.reserve(clusters_.size() + 16);
  for (Cluster& c : clusters_) {
    std::vector<std::uint32_t> cells;
    bool touched = false;
    for (std::uint32_t oc : c.cells) {
      const std::uint32_t nc = remap[oc];
      if (nc == kNone) {
        touched = true;
      } else {
        cells.push_back(nc);
        touched = touched || changed[nc];
      }
      for (std::uint32_t extra : newFrom[oc]) {
        cells.push_back(extra);
        touched = true;
      }
    }
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
    // Rest positions as the cluster knew them (it may hold an embedding after reclustering);
    // a copied particle takes its source's.
    const std::vector<std::uint32_t> oldParticles = c.particles;
    const std::vector<Eigen::Vector3d> oldRest = c.restPos;
    const RestLookup restOf = [&](std::uint32_t p) {
      std::uint32_t key = p;
      if (p >= oldNp) key = change.newParticleSources[p - oldNp];
      auto it = std::lower_bound(oldParticles.begin(), oldParticles.end(), key);
      if (it != oldParticles.end() && *it == key) return oldRest[it - oldParticles.begin()];
      return body_.restPositions[p];
    };
    if (!touched) {
      // Same cells; redo the rest data only when a member's mass changed (a split vertex).
      bool massChanged = false;
      for (std::uint32_t p : c.particles) massChanged = massChanged || fitMass_[p] != oldMasses[p];
      if (massChanged) finishCluster(c, restOf);
      next.push_back(std::move(c));
      candidate.push_back(0);
      continue;
    }
    ++topoStats_.clustersTouched;
    const auto pieces = connectedPieces(cells, graph_);
    if (pieces.size() > 1) ++topoStats_.clustersSplit;
    for (const auto& piece : pieces) {
      Cluster n;
      n.cells = piece;
      n.tissue = c.tissue;
      n.seedCell = std::binary_search(piece.begin(), piece.end(), remap[c.seedCell])
                       ? remap[c.seedCell]
                       : piece.front();
      n.Fp = c.Fp;
      n.FpInv = c.FpInv;
      n.hardening = c.hardening;
      n.condFp = c.condFp;
      n.T = c.T;
      n.xc = c.xc;
      finishCluster(n, restOf);
      next.push_back(std::move(n));
      candidate.push_back(1);
    }
  }
  clusters_ = std::move(next);
  std::size_t dropped = 0;
  topoStats_.piecesMerged = mergeOrDropDegenerate(candidate, &dropped);
  topoStats_.piecesDropped = dropped;
  rebuildMemberships();
  for (std::size_t p = 0; p < body_.particleCount(); ++p)
    if (memOffsets_[p + 1] == memOffsets_[p]) ++topoStats_.looseParticles;
  computeDerived();
  // Mass moves between a particle and its copy; re-base so the drift keeps measuring the
  // solver rather than the cut.
  energy0_ += kineticEnergy() + potentialEnergy() - energyBefore;
}

// ---------------------------------------------------------------------------------------
// Reclustering (Falkenstein 2017): one cluster at a time is replaced by a fresh cluster with
// Fp = I whose rest shape is the plastic embedding e_i = sum_c w_ic (r_c + Fp_c (r_i - r_c)),
// grown over the cells near the old cluster's seed in that embedded space. The old cluster
// fades out while the new one fades in over reclusterFadeSteps steps.

void Solver::forceRecluster(std::size_t cluster) {
  if (cluster >= clusters_.size())
    throw InputError("forceRecluster: cluster " + std::to_string(cluster) + " does not exist");
  std::size_t idx = cluster;
  if (reclusterOld_ >= 0) {
    // Finishing the fade removes the old cluster: indices above it shift down by one, and
    // asking for the old one means its replacement.
    const auto old = static_cast<std::size_t>(reclusterOld_);
    if (idx == old) idx = static_cast<std::size_t>(reclusterNew_);
    if (idx > old) --idx;
    finishRecluster();
  }
  startRecluster(idx);
}

void Solver::finishRecluster() {
  if (reclusterOld_ < 0) return;
  const std::size_t old = static_cast<std::size_t>(reclusterOld_);
  Cluster& fresh = clusters_[static_cast<std::size_t>(reclusterNew_)];
  fresh.fade = 1.0;
  std::vector<std::uint32_t> affected;
  std::set_union(clusters_[old].particles.begin(), clusters_[old].particles.end(),
                 fresh.particles.begin(), fresh.particles.end(), std::back_inserter(affected));
  clusters_.erase(clusters_.begin() + static_cast<std::ptrdiff_t>(old));
  reclusterOld_ = reclusterNew_ = -1;
  patchMemberships(static_cast<std::int64_t>(old), false, affected);
}

void Solver::patchMemberships(std::int64_t removed, bool appended,
                              const std::vector<std::uint32_t>& renormalise) {
  // One streaming pass over the particle-major arrays instead of a rebuild: drop the entries
  // of the removed cluster (ids above it shift down by one, as in clusters_), and append the
  // entries of the cluster added last (the largest id, so lists stay sorted).
  const std::size_t np = body_.particleCount();
  const std::uint32_t addedId = appended ? static_cast<std::uint32_t>(clusters_.size() - 1) : kNone;
  std::vector<std::uint32_t> addedLocal(np, kNone);
  if (appended) {
    const auto& ps = clusters_[addedId].particles;
    for (std::size_t k = 0; k < ps.size(); ++k) addedLocal[ps[k]] = static_cast<std::uint32_t>(k);
  }
  const auto removedId = removed >= 0 ? static_cast<std::uint32_t>(removed) : kNone;
  std::vector<std::uint32_t> offsets(np + 1, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      std::uint32_t n = 0;
      for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m) n += memCluster_[m] != removedId;
      offsets[p + 1] = n + (addedLocal[p] != kNone ? 1u : 0u);
    }
  });
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  // The previous arrays become the next patch's buffers: no fresh pages on the hot path.
  std::vector<std::uint32_t>& cl = spareCluster_;
  std::vector<std::uint32_t>& loc = spareLocal_;
  std::vector<Eigen::Vector3d>& q = spareQ_;
  std::vector<double>& w = spareWeight_;
  cl.resize(offsets.back());
  loc.resize(offsets.back());
  q.resize(offsets.back());
  w.resize(offsets.back());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      std::uint32_t o = offsets[p];
      for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m) {
        const std::uint32_t c = memCluster_[m];
        if (c == removedId) continue;
        cl[o] = (removedId != kNone && c > removedId) ? c - 1 : c;
        loc[o] = memLocal_[m];
        q[o] = memQ_[m];
        w[o] = memWeight_[m];
        ++o;
      }
      if (addedLocal[p] != kNone) {
        cl[o] = addedId;
        loc[o] = addedLocal[p];
        q[o] = clusters_[addedId].q[addedLocal[p]];
        w[o] = 0.0;
      }
    }
  });
  memOffsets_.swap(offsets);
  memCluster_.swap(cl);
  memLocal_.swap(loc);
  memQ_.swap(q);
  memWeight_.swap(w);
  renormaliseWeights(renormalise);
}

void Solver::advanceReclustering() {
  if (reclusterOld_ >= 0) {
    Cluster& o = clusters_[static_cast<std::size_t>(reclusterOld_)];
    Cluster& n = clusters_[static_cast<std::size_t>(reclusterNew_)];
    const double stepFade = 1.0 / options_.reclusterFadeSteps;
    o.fade -= stepFade;
    n.fade = std::min(1.0, n.fade + stepFade);
    if (o.fade <= 1e-12) {
      finishRecluster();
      return;
    }
    std::vector<std::uint32_t> affected;
    std::set_union(o.particles.begin(), o.particles.end(), n.particles.begin(), n.particles.end(),
                   std::back_inserter(affected));
    renormaliseWeights(affected);
    return;
  }
  if (!anyPlastic_) return;
  std::size_t worst = clusters_.size();
  double worstCond = options_.reclusterCondition;
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    if (clusters_[c].condFp > worstCond) {
      worstCond = clusters_[c].condFp;
      worst = c;
    }
  if (worst < clusters_.size()) startRecluster(worst);
}

void Solver::startRecluster(std::size_t ci) {
  // Plastic embedding, blended with the partition weights, only where the new cluster can
  // reach: the old cluster's cells and two rings of neighbours (plastic flow moves cells far
  // less than a cluster radius before cond(Fp) triggers). Cells outside stay out of reach.
  const Cluster& old = clusters_[ci];
  std::vector<std::uint32_t> region = old.cells;
  for (int ring = 0; ring < 2; ++ring) {
    std::vector<std::uint32_t> grown = region;
    for (std::uint32_t c : region)
      for (std::uint32_t t = graph_.offsets[c]; t < graph_.offsets[c + 1]; ++t)
        grown.push_back(graph_.neighbours[t]);
    std::sort(grown.begin(), grown.end());
    grown.erase(std::unique(grown.begin(), grown.end()), grown.end());
    region.swap(grown);
  }
  const std::vector<std::uint32_t> regionParticles = cellsParticles(body_, region);
  std::vector<Eigen::Vector3d> eLocal(regionParticles.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, regionParticles.size(), 512), [&](const auto& r) {
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const std::uint32_t p = regionParticles[k];
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double wsum = 0.0;
      for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m) {
        const Cluster& c = clusters_[memCluster_[m]];
        const Eigen::Vector3d r0 = c.restPos[memLocal_[m]] - c.restCentre;
        sum += memWeight_[m] * (c.restCentre + c.Fp * r0);
        wsum += memWeight_[m];
      }
      eLocal[k] = wsum > 0.0 ? Eigen::Vector3d(sum / wsum) : body_.restPositions[p];
    }
  });
  auto embedded = [&](std::uint32_t p) {
    return eLocal[std::lower_bound(regionParticles.begin(), regionParticles.end(), p) -
                  regionParticles.begin()];
  };
  // Centroids in embedded space; cells outside the region are placed out of reach.
  std::vector<Eigen::Vector3d> centroids(body_.cellCount(),
                                         Eigen::Vector3d::Constant(std::numeric_limits<double>::max()));
  for (std::uint32_t c : region) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    const std::uint32_t b = body_.cellOffsets[c], en = body_.cellOffsets[c + 1];
    for (std::uint32_t k = b; k < en; ++k) sum += embedded(body_.cellParticles[k]);
    centroids[c] = en > b ? Eigen::Vector3d(sum / static_cast<double>(en - b)) : sum;
  }
  Cluster fresh;
  fresh.seedCell = clusters_[ci].seedCell;
  fresh.tissue = clusters_[ci].tissue;
  fresh.cells = growCluster(body_, graph_, centroids, fresh.seedCell, radius_);
  finishCluster(fresh, embedded);
  if (fresh.degenerate) {
    clusters_[ci].condFp = 1.0; // cannot do better here; do not retry every step
    return;
  }
  fresh.fade = 1.0 / options_.reclusterFadeSteps;
  fresh.T = clusters_[ci].T;
  fresh.xc = clusters_[ci].xc;
  clusters_.push_back(std::move(fresh));
  reclusterOld_ = static_cast<int>(ci);
  reclusterNew_ = static_cast<int>(clusters_.size() - 1);
  // The replaced cluster no longer triggers; the new one starts well conditioned.
  clusters_[ci].condFp = 1.0;
  ++counters_.reclusterings;
  patchMemberships(-1, true, clusters_.back().particles);
}

} // namespace incise::engine
