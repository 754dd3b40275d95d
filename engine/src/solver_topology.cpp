// Solver: topology changes (cuts, excisions) and reclustering.
#include <algorithm>
#include <limits>
#include <cmath>
#include <functional>
#include <sstream>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "incise/base/error.h"
#include "incise/engine/solver.h"

namespace incise::engine {

namespace {
constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
}

void Solver::countNewMlsClamps(const std::vector<std::uint32_t>* rows) {
  // Each rank-deficient MLS row is counted once, however often it is rebuilt.
  mlsClampCounted_.resize(mls_.size(), 0);
  auto visit = [&](std::size_t p) {
    if (mls_.clamped(p) && !mlsClampCounted_[p]) {
      mlsClampCounted_[p] = 1;
      ++counters_.pseudoInverseClamps;
    }
  };
  if (rows) {
    for (std::uint32_t p : *rows) visit(p);
  } else {
    for (std::size_t p = 0; p < mls_.size(); ++p) visit(p);
  }
}

void Solver::applyTopologyChange(const TopologyChange& change) {
  const BodyDef& body = *body_;
  const std::size_t oldNp = x_.size(), oldNc = graph_.offsets.size() - 1;
  const std::size_t np = body.particleCount(), newNc = body.cellCount();
  const bool incremental = options_.incrementalTopology;
  // Consistency of the change with the body (only what the change names: the rest of the
  // body was validated before and has not moved).
  if (change.oldParticleCount != oldNp || change.oldCellCount != oldNc)
    throw InputError("topology change: made for a body of " + std::to_string(change.oldParticleCount) +
                     " particles and " + std::to_string(change.oldCellCount) + " cells, but the solver has " +
                     std::to_string(oldNp) + " and " + std::to_string(oldNc) +
                     "; hand every change to the solver, in order");
  if (np != oldNp + change.newParticleSources.size())
    throw InputError("topology change: the updated body has " + std::to_string(np) +
                     " particles, expected " + std::to_string(oldNp) + " + " +
                     std::to_string(change.newParticleSources.size()) + " new ones");
  if (body.masses.size() != np || body.cellVolumes.size() != newNc || body.cellTissue.size() != newNc ||
      body.cellOffsets.back() != body.cellParticles.size() || newNc < oldNc)
    throw InputError("topology change: the body's arrays have inconsistent sizes");
  for (std::uint32_t s : change.newParticleSources)
    if (s >= oldNp) throw InputError("topology change: a new particle's source is out of range");
  for (std::size_t p = oldNp; p < np; ++p)
    if (!body.restPositions[p].allFinite() || !(body.masses[p] > 0.0) || !std::isfinite(body.masses[p]))
      throw InputError("topology change: new particle " + std::to_string(p) +
                       " needs a finite rest position and a mass > 0 g");
  // Whole-body flags live in buffers kept between changes (no fresh pages on a cut step).
  std::vector<std::uint8_t>& removedFlag = scratch_.removed;
  removedFlag.assign(oldNc, 0);
  for (std::uint32_t c : change.removedCells) {
    if (c >= oldNc) throw InputError("topology change: a removed cell id is out of range");
    removedFlag[c] = 1;
  }
  std::vector<std::uint8_t>& changed = scratch_.changed;
  changed.assign(newNc, 0);
  for (std::uint32_t c : change.changedCells) {
    if (c >= newNc) throw InputError("topology change: a changed cell id is out of range");
    changed[c] = 1;
  }
  // {source, new cell}, sorted by source: the cells each source hands to its clusters.
  std::vector<std::array<std::uint32_t, 2>> newFrom;
  for (const auto& nc : change.newCells) {
    if (nc[0] >= newNc || nc[0] < oldNc || nc[1] >= oldNc)
      throw InputError("topology change: a new cell or its source is out of range");
    newFrom.push_back({nc[1], nc[0]});
    changed[nc[0]] = 1;
  }
  std::sort(newFrom.begin(), newFrom.end());
  for (std::size_t c : change.changedCells)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      if (body.cellParticles[k] >= np) throw InputError("topology change: a changed cell holds a particle out of range");
  for (std::uint32_t p : change.touchedParticles)
    if (p >= np) throw InputError("topology change: a touched particle is out of range");

  // A fade in progress would straddle the change; settle it first.
  finishRecluster();
  const double energyBefore = kineticEnergy() + potentialEnergy();

  // Particle state: copies take their source's position and velocity (and pin).
  std::vector<std::uint32_t> pinSlot; // particle -> index in pinned_, built on demand
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
    const std::uint32_t s = change.newParticleSources[k];
    x_.push_back(x_[s]);
    v_.push_back(v_[s]);
    lastGood_.push_back(lastGood_[s]);
    pinnedFlag_.push_back(pinnedFlag_[s]);
    if (pinnedFlag_[s]) {
      if (pinSlot.empty()) {
        pinSlot.assign(oldNp, std::numeric_limits<std::uint32_t>::max());
        for (std::size_t i = 0; i < pinned_.size(); ++i) pinSlot[pinned_[i]] = static_cast<std::uint32_t>(i);
      }
      pinTarget_.push_back(pinTarget_[pinSlot[s]]);
      pinned_.push_back(static_cast<std::uint32_t>(oldNp + k));
    }
  }
  // Fit masses: a particle's mass changes only when one of its cells changed, so only the
  // touched particles need it (the full rebuild redoes all, with the same result).
  std::vector<std::pair<std::uint32_t, double>> oldFitMass; // touched particles only
  fitMass_.resize(np, 0.0);
  auto fitMassOf = [&](std::size_t p) {
    return body.masses[p] * (pinnedFlag_[p] ? options_.pinnedMassScale : 1.0);
  };
  if (incremental) {
    oldFitMass.reserve(change.touchedParticles.size());
    for (std::uint32_t p : change.touchedParticles) {
      oldFitMass.push_back({p, fitMass_[p]});
      fitMass_[p] = fitMassOf(p);
    }
  } else {
    for (std::uint32_t p : change.touchedParticles) oldFitMass.push_back({p, fitMass_[p]});
    for (std::size_t p = 0; p < np; ++p) fitMass_[p] = fitMassOf(p);
  }
  auto massChangedOf = [&](std::uint32_t p) {
    const auto it = std::lower_bound(oldFitMass.begin(), oldFitMass.end(), std::make_pair(p, -1.0),
                                     [](const auto& a, const auto& b) { return a.first < b.first; });
    return it != oldFitMass.end() && it->first == p && (p >= oldNp || it->second != fitMass_[p]);
  };

  if (incremental) {
    updateCellGraph(body, change, particleCells_, graph_, &scratch_.graph);
    mls_.update(body, change.touchedParticles);
    countNewMlsClamps(&change.touchedParticles);
  } else {
    graph_ = buildCellGraph(body);
    particleCells_ = particleCellIncidence(body);
    mls_ = MlsModel(body, options_.mls);
    countNewMlsClamps(nullptr);
  }

  // Clusters that may have changed: those holding a touched particle (a changed, removed or
  // split cell has only touched particles, and only touched particles changed mass).
  std::vector<std::uint8_t>& maybe = scratch_.maybe;
  maybe.assign(clusters_.size(), incremental ? 0 : 1);
  if (incremental)
    for (std::uint32_t p : change.touchedParticles)
      if (p < oldNp)
        for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m) maybe[memCluster_[m]] = 1;

  topoStats_ = TopologyStats{};
  std::vector<Cluster> next;
  std::vector<std::uint8_t> candidate, dirty;
  std::vector<std::uint32_t> nextOfOld(clusters_.size(), kNone); // kept clusters only
  std::vector<std::uint32_t> redoRows; // particles whose membership rows must be rebuilt
  next.reserve(clusters_.size() + 16);
  // The clusters that may have changed are rebuilt in parallel, each into its own slot (the
  // pieces, or the cluster refinished in place); then all clusters are laid out in order.
  struct Rebuilt {
    bool touched = false, massChanged = false;
    std::vector<Cluster> pieces;
    std::size_t clamps = 0; // A_qq clamps of the refinished clusters, added in order below
  };
  std::vector<std::uint32_t> work;
  for (std::size_t ci = 0; ci < clusters_.size(); ++ci)
    if (maybe[ci]) work.push_back(static_cast<std::uint32_t>(ci));
  std::vector<Rebuilt> rebuiltOf(work.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, work.size(), 1), [&](const auto& range) {
    for (std::size_t k = range.begin(); k != range.end(); ++k) {
      Cluster& c = clusters_[work[k]];
      Rebuilt& out = rebuiltOf[k];
      std::vector<std::uint32_t> cells;
      bool touched = false;
      for (std::uint32_t oc : c.cells) {
        if (removedFlag[oc]) {
          touched = true;
        } else {
          cells.push_back(oc);
          touched = touched || changed[oc];
        }
        for (auto it = std::lower_bound(newFrom.begin(), newFrom.end(), std::array<std::uint32_t, 2>{oc, 0});
             it != newFrom.end() && (*it)[0] == oc; ++it) {
          cells.push_back((*it)[1]);
          touched = true;
        }
      }
      std::sort(cells.begin(), cells.end());
      cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
      // Rest positions as the cluster knew them (it may hold an embedding after
      // reclustering); a copied particle takes its source's.
      const std::vector<std::uint32_t>& oldParticles = c.particles;
      const std::vector<Eigen::Vector3d>& oldRest = c.restPos;
      const RestLookup restOf = [&](std::uint32_t p) {
        std::uint32_t key = p;
        if (p >= oldNp) key = change.newParticleSources[p - oldNp];
        auto it = std::lower_bound(oldParticles.begin(), oldParticles.end(), key);
        if (it != oldParticles.end() && *it == key) return oldRest[it - oldParticles.begin()];
        return body.restPositions[p];
      };
      out.touched = touched;
      if (!touched) {
        // Same cells; redo the rest data only when a member's mass changed (a split vertex).
        for (std::uint32_t p : c.particles) out.massChanged = out.massChanged || massChangedOf(p);
        if (out.massChanged) {
          const std::vector<std::uint32_t> keepParticles = c.particles;
          const std::vector<Eigen::Vector3d> keepRest = c.restPos;
          const RestLookup restOfKept = [&](std::uint32_t p) {
            auto it = std::lower_bound(keepParticles.begin(), keepParticles.end(), p);
            if (it != keepParticles.end() && *it == p) return keepRest[it - keepParticles.begin()];
            return body.restPositions[p];
          };
          finishCluster(c, restOfKept, &out.clamps);
        }
        continue;
      }
      const auto pieces = connectedPieces(cells, graph_);
      for (const auto& piece : pieces) {
        Cluster n;
        n.cells = piece;
        n.tissue = c.tissue;
        n.seedCell = std::binary_search(piece.begin(), piece.end(), c.seedCell) && !removedFlag[c.seedCell]
                         ? c.seedCell
                         : piece.front();
        n.Fp = c.Fp;
        n.FpInv = c.FpInv;
        n.hardening = c.hardening;
        n.condFp = c.condFp;
        n.T = c.T;
        n.xc = c.xc;
        finishCluster(n, restOf, &out.clamps);
        out.pieces.push_back(std::move(n));
      }
    }
  });
  for (std::size_t ci = 0, k = 0; ci < clusters_.size(); ++ci) {
    Cluster& c = clusters_[ci];
    if (!maybe[ci]) {
      nextOfOld[ci] = static_cast<std::uint32_t>(next.size());
      next.push_back(std::move(c));
      candidate.push_back(0);
      dirty.push_back(0);
      continue;
    }
    Rebuilt& r = rebuiltOf[k++];
    counters_.pseudoInverseClamps += r.clamps;
    if (!r.touched) {
      nextOfOld[ci] = r.massChanged ? kNone : static_cast<std::uint32_t>(next.size());
      if (r.massChanged) redoRows.insert(redoRows.end(), c.particles.begin(), c.particles.end());
      next.push_back(std::move(c));
      candidate.push_back(0);
      dirty.push_back(r.massChanged ? 1 : 0);
      continue;
    }
    ++topoStats_.clustersTouched;
    if (r.pieces.size() > 1) ++topoStats_.clustersSplit;
    redoRows.insert(redoRows.end(), c.particles.begin(), c.particles.end());
    for (Cluster& n : r.pieces) {
      redoRows.insert(redoRows.end(), n.particles.begin(), n.particles.end());
      next.push_back(std::move(n));
      candidate.push_back(1);
      dirty.push_back(1);
    }
  }
  clusters_ = std::move(next);

  std::size_t dropped = 0;
  std::vector<std::uint8_t> refinished, removedClusters;
  if (incremental) {
    // The lowest non-degenerate cluster of a particle: its kept clusters from the old rows,
    // and the rebuilt ones (few) searched directly.
    std::vector<std::uint32_t> rebuilt;
    for (std::size_t c = 0; c < dirty.size(); ++c)
      if (dirty[c]) rebuilt.push_back(static_cast<std::uint32_t>(c));
    const std::function<std::uint32_t(std::uint32_t)> ownerOf = [&](std::uint32_t p) {
      std::uint32_t best = kNone;
      if (p < oldNp)
        for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m) {
          const std::uint32_t n = nextOfOld[memCluster_[m]];
          if (n != kNone && !clusters_[n].degenerate) best = std::min(best, n);
        }
      for (std::uint32_t c : rebuilt) {
        if (c >= best) break;
        const auto& ps = clusters_[c].particles;
        if (!clusters_[c].degenerate && std::binary_search(ps.begin(), ps.end(), p)) best = c;
      }
      return best;
    };
    topoStats_.piecesMerged = mergeOrDropDegenerate(candidate, &dropped, &ownerOf, &refinished, &removedClusters);
  } else {
    topoStats_.piecesMerged = mergeOrDropDegenerate(candidate, &dropped);
  }
  topoStats_.piecesDropped = dropped;

  if (incremental) {
    // Old cluster -> final index (kNone when rebuilt), after the merges removed some.
    std::vector<std::uint32_t> finalOfNext(dirty.size(), kNone);
    std::vector<std::uint8_t> finalDirty;
    std::uint32_t k = 0;
    for (std::size_t c = 0; c < dirty.size(); ++c) {
      if (removedClusters[c]) continue;
      finalOfNext[c] = k++;
      finalDirty.push_back(dirty[c] || refinished[c]);
    }
    std::vector<std::uint32_t> finalOfOld(nextOfOld.size(), kNone);
    for (std::size_t c = 0; c < nextOfOld.size(); ++c)
      if (nextOfOld[c] != kNone && !refinished[nextOfOld[c]]) finalOfOld[c] = finalOfNext[nextOfOld[c]];
    for (std::size_t c = 0; c < dirty.size(); ++c)
      if (refinished[c]) {
        const auto& ps = clusters_[finalOfNext[c]].particles;
        redoRows.insert(redoRows.end(), ps.begin(), ps.end());
      }
    for (std::size_t p = oldNp; p < np; ++p) redoRows.push_back(static_cast<std::uint32_t>(p));
    patchMembershipsAfterTopology(finalOfOld, finalDirty, std::move(redoRows));
  } else {
    rebuildMemberships();
  }
  for (std::size_t p = 0; p < np; ++p)
    if (memOffsets_[p + 1] == memOffsets_[p]) ++topoStats_.looseParticles;
  computeDerived();
  // Mass moves between a particle and its copy; re-base so the drift keeps measuring the
  // solver rather than the cut.
  energy0_ += kineticEnergy() + potentialEnergy() - energyBefore;
}

void Solver::resizeSpareMemberships(std::size_t entries) {
  spareCluster_.resize(entries);
  spareLocal_.resize(entries);
  spareQ_.resize(entries);
  spareWeight_.resize(entries);
}

void Solver::swapSpareMemberships(std::vector<std::uint32_t>& ioOffsets) {
  // The previous arrays become the next patch's buffers: no fresh pages on the hot path.
  memOffsets_.swap(ioOffsets);
  memCluster_.swap(spareCluster_);
  memLocal_.swap(spareLocal_);
  memQ_.swap(spareQ_);
  memWeight_.swap(spareWeight_);
}

void Solver::patchMembershipsAfterTopology(const std::vector<std::uint32_t>& finalOfOld,
                                           const std::vector<std::uint8_t>& dirty,
                                           std::vector<std::uint32_t> redoRows) {
  // Rows of particles outside redoRows hold only kept clusters: copied with the cluster ids
  // renumbered (the renumbering keeps their order). Rows in redoRows are rebuilt from the
  // kept clusters of their old row and the dirty clusters that hold them now, in cluster
  // order, as rebuildMemberships would.
  const std::size_t np = body_->particleCount(), oldNp = memOffsets_.size() - 1;
  std::sort(redoRows.begin(), redoRows.end());
  redoRows.erase(std::unique(redoRows.begin(), redoRows.end()), redoRows.end());
  std::vector<std::uint32_t>& rowOf = scratch_.rowOf;
  rowOf.assign(np, kNone);
  for (std::size_t k = 0; k < redoRows.size(); ++k) rowOf[redoRows[k]] = static_cast<std::uint32_t>(k);
  // {cluster, index of the particle in it} per redo row: kept clusters keep their member
  // index, and a rebuilt cluster knows it from its own particle list.
  std::vector<std::vector<std::array<std::uint32_t, 2>>> rows(redoRows.size());
  for (std::size_t k = 0; k < redoRows.size(); ++k) {
    const std::uint32_t p = redoRows[k];
    if (p >= oldNp) continue;
    for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m)
      if (finalOfOld[memCluster_[m]] != kNone) rows[k].push_back({finalOfOld[memCluster_[m]], memLocal_[m]});
  }
  for (std::size_t c = 0; c < clusters_.size(); ++c) {
    if (!dirty[c]) continue;
    const auto& ps = clusters_[c].particles;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      if (rowOf[ps[i]] == kNone)
        throw std::logic_error("topology change: a rebuilt cluster holds particle " + std::to_string(ps[i]) +
                               " whose row was not scheduled");
      rows[rowOf[ps[i]]].push_back({static_cast<std::uint32_t>(c), static_cast<std::uint32_t>(i)});
    }
  }
  for (auto& r : rows) std::sort(r.begin(), r.end());

  std::vector<std::uint32_t>& offsets = scratch_.offsets;
  offsets.assign(np + 1, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p)
      offsets[p + 1] = rowOf[p] != kNone ? static_cast<std::uint32_t>(rows[rowOf[p]].size())
                                         : memOffsets_[p + 1] - memOffsets_[p];
  });
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  resizeSpareMemberships(offsets.back());
  std::vector<std::uint32_t>& cl = spareCluster_;
  std::vector<std::uint32_t>& loc = spareLocal_;
  std::vector<Eigen::Vector3d>& q = spareQ_;
  std::vector<double>& w = spareWeight_;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      std::uint32_t o = offsets[p];
      if (rowOf[p] == kNone) {
        for (std::uint32_t m = memOffsets_[p]; m < memOffsets_[p + 1]; ++m, ++o) {
          cl[o] = finalOfOld[memCluster_[m]];
          loc[o] = memLocal_[m];
          q[o] = memQ_[m];
          w[o] = memWeight_[m];
        }
        continue;
      }
      for (const auto& [c, k] : rows[rowOf[p]]) {
        cl[o] = c;
        loc[o] = k;
        q[o] = clusters_[c].q[k];
        w[o] = 0.0;
        ++o;
      }
    }
  });
  swapSpareMemberships(offsets);
  renormaliseWeights(redoRows);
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
  const std::size_t np = body_->particleCount();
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
  resizeSpareMemberships(offsets.back());
  std::vector<std::uint32_t>& cl = spareCluster_;
  std::vector<std::uint32_t>& loc = spareLocal_;
  std::vector<Eigen::Vector3d>& q = spareQ_;
  std::vector<double>& w = spareWeight_;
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
  swapSpareMemberships(offsets);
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
  // The cluster furthest beyond its tissue's trigger (the ratio of cond(Fp) to it).
  std::size_t worst = clusters_.size();
  double worstRatio = 1.0;
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    if (clusters_[c].condFp / materials_[clusters_[c].tissue].reclusterCondition > worstRatio) {
      worstRatio = clusters_[c].condFp / materials_[clusters_[c].tissue].reclusterCondition;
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
  const std::vector<std::uint32_t> regionParticles = cellsParticles(*body_, region);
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
      eLocal[k] = wsum > 0.0 ? Eigen::Vector3d(sum / wsum) : body_->restPositions[p];
    }
  });
  auto embedded = [&](std::uint32_t p) {
    return eLocal[std::lower_bound(regionParticles.begin(), regionParticles.end(), p) -
                  regionParticles.begin()];
  };
  // Centroids in embedded space; cells outside the region are placed out of reach.
  std::vector<Eigen::Vector3d> centroids(body_->cellCount(),
                                         Eigen::Vector3d::Constant(std::numeric_limits<double>::max()));
  for (std::uint32_t c : region) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    const std::uint32_t b = body_->cellOffsets[c], en = body_->cellOffsets[c + 1];
    for (std::uint32_t k = b; k < en; ++k) sum += embedded(body_->cellParticles[k]);
    centroids[c] = en > b ? Eigen::Vector3d(sum / static_cast<double>(en - b)) : sum;
  }
  Cluster fresh;
  fresh.seedCell = clusters_[ci].seedCell;
  fresh.tissue = clusters_[ci].tissue;
  fresh.cells = growCluster(*body_, graph_, centroids, fresh.seedCell, radius_);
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
