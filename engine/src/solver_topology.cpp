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

#include "csr_patch.h"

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

// What a change names, indexed for the cluster pass: flags over the old cells (removed) and
// the new ones (changed or split off), and {source, new cell} sorted by source.
struct Solver::ChangeIndex {
  std::size_t oldNp = 0, oldNc = 0;
  std::vector<std::array<std::uint32_t, 2>> newFrom;
};

// The clusters after the rebuild of the touched ones, before merges, with flags per cluster
// (pieces appended at the end): `split` for every piece of a cluster that fell apart (their
// members' rows change shape), `reshaped` for a touched cluster that stayed one piece at its
// index (its untouched members keep their entry, with a new index and offset), `refreshed`
// for an untouched one whose fit masses changed (new offsets only). redoRows: the particles
// whose membership rows must be rebuilt.
// What patchMembershipsAfterTopology needs, per final cluster and per old one.
struct Solver::MembershipPatch {
  std::vector<std::uint8_t> fromList, inPlace;
  std::vector<std::uint32_t> finalOfOld; // untouched clusters (same index, same members)
  std::vector<std::uint32_t> redoRows;
};

struct Solver::ClusterPass {
  std::size_t oldCount = 0;
  std::vector<std::uint8_t> candidate, split, reshaped, refreshed, remove;
  std::vector<std::uint32_t> redoRows;
};

void Solver::checkChange(const TopologyChange& change, ChangeIndex& out) {
  // Consistency of the change with the body (only what the change names: the rest of the
  // body was validated before and has not moved).
  const BodyDef& body = *body_;
  const std::size_t oldNp = x_.size(), oldNc = graph_.rows.rows();
  const std::size_t np = body.particleCount(), newNc = body.cellCount();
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
    if (!body.restPositions[p].allFinite() || !(body.masses[p] >= 0.0) || !std::isfinite(body.masses[p]))
      throw InputError("topology change: new particle " + std::to_string(p) +
                       " needs a finite rest position and a mass >= 0 g");
  // Whole-body flags live in buffers kept between changes (no fresh pages on a cut step).
  scratch_.removed.assign(oldNc, 0);
  for (std::uint32_t c : change.removedCells) {
    if (c >= oldNc) throw InputError("topology change: a removed cell id is out of range");
    scratch_.removed[c] = 1;
  }
  scratch_.changed.assign(newNc, 0);
  for (std::uint32_t c : change.changedCells) {
    if (c >= newNc) throw InputError("topology change: a changed cell id is out of range");
    scratch_.changed[c] = 1;
  }
  out.oldNp = oldNp;
  out.oldNc = oldNc;
  out.newFrom.clear();
  for (const auto& nc : change.newCells) {
    if (nc[0] >= newNc || nc[0] < oldNc || nc[1] >= oldNc)
      throw InputError("topology change: a new cell or its source is out of range");
    out.newFrom.push_back({nc[1], nc[0]});
    scratch_.changed[nc[0]] = 1;
  }
  std::sort(out.newFrom.begin(), out.newFrom.end());
  for (std::size_t c : change.changedCells)
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
      if (body.cellParticles[k] >= np) throw InputError("topology change: a changed cell holds a particle out of range");
  for (std::uint32_t p : change.touchedParticles)
    if (p >= np) throw InputError("topology change: a touched particle is out of range");
}

void Solver::copyNewParticles(const TopologyChange& change) {
  // Copies take their source's pin; position and velocity come from their start (the
  // source's, for a particle split off a pinned one or without starts).
  const std::size_t oldNp = x_.size();
  const bool starts = change.newParticleStarts.size() == change.newParticleSources.size();
  std::vector<std::uint32_t> pinSlot; // particle -> index in pinned_, built on demand
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
    const std::uint32_t s = change.newParticleSources[k];
    if (starts && !pinnedFlag_[s]) {
      const TopologyChange::Start& st = change.newParticleStarts[k];
      const double w = st.weight;
      auto blend = [&](const std::vector<Eigen::Vector3d>& a) {
        return Eigen::Vector3d((1.0 - w) * a[st.from[0]] + w * a[st.from[1]]);
      };
      x_.push_back(blend(x_));
      v_.push_back(blend(v_));
      lastGood_.push_back(blend(lastGood_));
    } else {
      x_.push_back(x_[s]);
      v_.push_back(v_[s]);
      lastGood_.push_back(lastGood_[s]);
    }
    pinnedFlag_.push_back(pinnedFlag_[s]);
    if (pinnedFlag_[s]) {
      if (pinSlot.empty()) {
        pinSlot.assign(oldNp, kNone);
        for (std::size_t i = 0; i < pinned_.size(); ++i) pinSlot[pinned_[i]] = static_cast<std::uint32_t>(i);
      }
      pinTarget_.push_back(pinTarget_[pinSlot[s]]);
      pinned_.push_back(static_cast<std::uint32_t>(oldNp + k));
    }
  }
}

void Solver::updateFitMassesAfter(const TopologyChange& change) {
  // A particle's mass changes only when one of its cells changed, so only the touched
  // particles need it (the full rebuild redoes all, with the same result). Flags in
  // scratch_.massChanged the particles whose fit mass changed (new particles included).
  const BodyDef& body = *body_;
  const std::size_t np = body.particleCount(), oldNp = fitMass_.size();
  std::vector<std::uint8_t>& flag = scratch_.massChanged;
  flag.assign(np, 0);
  fitMass_.resize(np, 0.0);
  for (std::uint32_t p : change.touchedParticles) {
    const double m = fitMassOf(body.masses[p]);
    flag[p] = p >= oldNp || m != fitMass_[p] ? 1 : 0;
    fitMass_[p] = m;
  }
  if (!options_.incrementalTopology)
    for (std::size_t p = 0; p < np; ++p) fitMass_[p] = fitMassOf(body.masses[p]);
}

void Solver::updateNeighbourhoods(const TopologyChange& change) {
  if (options_.incrementalTopology) {
    updateCellGraph(*body_, change, particleCells_, graph_);
    mls_.update(*body_, change.touchedParticles);
    countNewMlsClamps(&change.touchedParticles);
  } else {
    graph_ = buildCellGraph(*body_);
    particleCells_ = particleCellIncidence(*body_);
    mls_ = MlsModel(*body_, options_.mls);
    countNewMlsClamps(nullptr);
  }
}

void Solver::applyTopologyChange(const TopologyChange& change) {
  ChangeIndex index;
  checkChange(change, index);
  weightsStale_ = true;
  // A fade in progress would straddle the change; settle it first.
  finishRecluster();
  const double energyBefore = kineticEnergy() + potentialEnergy();
  copyNewParticles(change);
  updateFitMassesAfter(change);
  updateNeighbourhoods(change);
  topoStats_ = TopologyStats{};
  ClusterPass pass;
  rebuildTouchedClusters(change, index, pass);
  settleClusters(index, pass);
  const std::size_t np = body_->particleCount();
  for (std::size_t p = 0; p < np; ++p)
    if (memRows_.size(p) == 0) ++topoStats_.looseParticles;
  computeDerived();
  // Mass moves between a particle and its copy; re-base so the drift keeps measuring the
  // solver rather than the cut.
  energy0_ += kineticEnergy() + potentialEnergy() - energyBefore;
}

void Solver::rebuildTouchedClusters(const TopologyChange& change, const ChangeIndex& index,
                                    ClusterPass& pass) {
  // Clusters that may have changed: those holding a touched particle (a changed, removed or
  // split cell has only touched particles, and only touched particles changed mass). Each is
  // rebuilt in parallel into its own slot; then the first piece of a cluster takes its index
  // and further pieces are appended, so every other cluster keeps its index.
  const bool incremental = options_.incrementalTopology;
  const std::size_t oldNp = index.oldNp;
  std::vector<std::uint8_t>& maybe = scratch_.maybe;
  maybe.assign(clusters_.size(), incremental ? 0 : 1);
  if (incremental)
    for (std::uint32_t p : change.touchedParticles)
      if (p < oldNp)
        for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) maybe[memCluster_[m]] = 1;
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
      std::vector<std::uint32_t> cells = cellsAfterChange(c, index, &out.touched);
      if (!out.touched) {
        // Same cells; redo the rest data only when a member's mass changed (a split vertex).
        for (std::uint32_t p : c.particles) out.massChanged = out.massChanged || scratch_.massChanged[p];
        if (out.massChanged) refreshClusterMasses(c, &out.clamps);
        continue;
      }
      // Pieces that do not reach around a cut: cells the seed reaches only by a detour
      // (a path 1.25 times the straight distance plus half a cell) leave the cluster, so a cut
      // that ends inside it does not stay held shut by it.
      const auto pieces = piecesAroundCuts(*body_, graph_, cells, c.seedCell, 1.25, 0.5 * cellSize_);
      for (const auto& piece : pieces)
        out.pieces.push_back(pieceOf(c, piece, change, index, pieces.size() == 1, &out.clamps));
    }
  });
  pass.oldCount = clusters_.size();
  for (auto* flags : {&pass.candidate, &pass.split, &pass.reshaped, &pass.refreshed, &pass.remove})
    flags->assign(pass.oldCount, 0);
  pass.redoRows = change.touchedParticles;
  std::vector<Cluster> appended;
  for (std::size_t k = 0; k < work.size(); ++k) {
    const std::size_t ci = work[k];
    Rebuilt& r = rebuiltOf[k];
    counters_.pseudoInverseClamps += r.clamps;
    if (!r.touched) {
      pass.refreshed[ci] = r.massChanged ? 1 : 0;
      continue;
    }
    ++topoStats_.clustersTouched;
    if (r.pieces.empty()) { // every cell of it was removed
      pass.redoRows.insert(pass.redoRows.end(), clusters_[ci].particles.begin(), clusters_[ci].particles.end());
      clusters_[ci] = Cluster{};
      clusters_[ci].degenerate = true;
      pass.remove[ci] = 1;
      continue;
    }
    const bool split = r.pieces.size() > 1;
    if (split) {
      ++topoStats_.clustersSplit;
      pass.redoRows.insert(pass.redoRows.end(), clusters_[ci].particles.begin(), clusters_[ci].particles.end());
    }
    clusters_[ci] = std::move(r.pieces.front());
    pass.candidate[ci] = 1;
    (split ? pass.split : pass.reshaped)[ci] = 1;
    for (std::size_t i = 1; i < r.pieces.size(); ++i) appended.push_back(std::move(r.pieces[i]));
  }
  for (Cluster& n : appended) {
    pass.redoRows.insert(pass.redoRows.end(), n.particles.begin(), n.particles.end());
    clusters_.push_back(std::move(n));
    for (auto* flags : {&pass.reshaped, &pass.refreshed, &pass.remove}) flags->push_back(0);
    pass.candidate.push_back(1);
    pass.split.push_back(1);
  }
}

std::vector<std::uint32_t> Solver::cellsAfterChange(const Cluster& c, const ChangeIndex& index,
                                                    bool* outTouched) const {
  // The cluster's cells after the change: removed ones dropped, split-off ones added.
  std::vector<std::uint32_t> cells;
  cells.reserve(c.cells.size() + 8);
  bool touched = false;
  for (std::uint32_t oc : c.cells) {
    if (scratch_.removed[oc]) {
      touched = true;
    } else {
      cells.push_back(oc);
      touched = touched || scratch_.changed[oc];
    }
    for (auto it = std::lower_bound(index.newFrom.begin(), index.newFrom.end(), std::array<std::uint32_t, 2>{oc, 0});
         it != index.newFrom.end() && (*it)[0] == oc; ++it) {
      cells.push_back((*it)[1]);
      touched = true;
    }
  }
  if (touched) {
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  }
  *outTouched = touched;
  return cells;
}

void Solver::refinishKeepingRest(Cluster& c, std::size_t* ioClamps) {
  // Keep the rest shape the cluster had for its particles (it may be an embedding).
  const std::vector<std::uint32_t> keepParticles = c.particles;
  const std::vector<Eigen::Vector3d> keepRest = c.restPos;
  finishCluster(c, [&](std::uint32_t p) {
    auto it = std::lower_bound(keepParticles.begin(), keepParticles.end(), p);
    if (it != keepParticles.end() && *it == p) return keepRest[it - keepParticles.begin()];
    return body_->restPositions[p];
  }, ioClamps);
}

Solver::Cluster Solver::pieceOf(const Cluster& c, const std::vector<std::uint32_t>& piece,
                                const TopologyChange& change, const ChangeIndex& index, bool whole,
                                std::size_t* ioClamps) {
  // A connected piece of a touched cluster: its plastic state and pose, and the rest
  // positions as the cluster knew them (it may hold an embedding after reclustering); a
  // copied particle takes its source's, moved by the two's offset in the body's rest shape (a
  // vertex inserted on an edge lies between its ends, not on one of them), except beside a
  // pin, where it stays on its source.
  Cluster n;
  n.cells = piece;
  n.tissue = c.tissue;
  n.surfaceNormal = c.surfaceNormal;
  n.seedCell = std::binary_search(piece.begin(), piece.end(), c.seedCell) && !scratch_.removed[c.seedCell]
                   ? c.seedCell
                   : piece.front();
  n.Fp = c.Fp;
  n.FpInv = c.FpInv;
  n.hardening = c.hardening;
  n.condFp = c.condFp;
  n.T = c.T;
  n.xc = c.xc;
  const std::size_t oldNp = index.oldNp;
  const RestLookup restOf = [&](std::uint32_t p) {
    std::uint32_t key = p;
    if (p >= oldNp) key = change.newParticleSources[p - oldNp];
    auto it = std::lower_bound(c.particles.begin(), c.particles.end(), key);
    if (it == c.particles.end() || *it != key) return body_->restPositions[p];
    const Eigen::Vector3d& known = c.restPos[it - c.particles.begin()];
    if (key == p || pinnedFlag_[key]) return known;
    return Eigen::Vector3d(known + body_->restPositions[p] - body_->restPositions[key]);
  };
  if (!whole) {
    finishCluster(n, restOf, ioClamps);
    return n;
  }
  // The cluster stayed one piece: an untouched member keeps its cells, so it stays; a touched
  // particle is a member when one of its cells is in the piece. One merge of the two sorted
  // lists instead of collecting the particles of every cell.
  auto inPiece = [&](std::uint32_t t) {
    for (std::uint32_t u = particleCells_.rows.begin(t); u < particleCells_.rows.end(t); ++u)
      if (std::binary_search(piece.begin(), piece.end(), particleCells_.cells[u])) return true;
    return false;
  };
  const std::vector<std::uint32_t>& old = c.particles;
  const std::vector<std::uint32_t>& touched = change.touchedParticles;
  n.particles.reserve(old.size() + 16);
  n.restPos.reserve(old.size() + 16);
  std::size_t i = 0, j = 0;
  while (i < old.size() || j < touched.size()) {
    const std::uint32_t a = i < old.size() ? old[i] : kNone, b = j < touched.size() ? touched[j] : kNone;
    if (a < b) {
      n.particles.push_back(a);
      n.restPos.push_back(c.restPos[i++]);
      continue;
    }
    if (inPiece(b)) {
      n.particles.push_back(b);
      n.restPos.push_back(a == b ? c.restPos[i] : restOf(b));
    }
    i += a == b ? 1 : 0;
    ++j;
  }
  refreshClusterMasses(n, ioClamps);
  n.degenerate = isDegeneratePointSet(n.restPos, options_.clusters.degenerateRatio);
  return n;
}

void Solver::settleClusters(const ChangeIndex& index, ClusterPass& pass) {
  // Merges or drops degenerate pieces, closes the holes (each takes the last cluster), and
  // brings the memberships up to date.
  const bool incremental = options_.incrementalTopology;
  std::size_t dropped = 0;
  std::vector<std::uint8_t> refinished;
  if (incremental) {
    // The lowest non-degenerate cluster of a particle: the clusters of its old row that the
    // change left alone, and the rebuilt ones (few) searched directly.
    std::vector<std::uint32_t> rebuilt;
    for (std::size_t c = 0; c < pass.split.size(); ++c)
      if (pass.split[c] || pass.reshaped[c]) rebuilt.push_back(static_cast<std::uint32_t>(c));
    const std::function<std::uint32_t(std::uint32_t)> ownerOf = [&](std::uint32_t p) {
      std::uint32_t best = kNone;
      if (p < index.oldNp)
        for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
          const std::uint32_t c = memCluster_[m];
          if (!pass.split[c] && !pass.reshaped[c] && !pass.remove[c] && !clusters_[c].degenerate)
            best = std::min(best, c);
        }
      for (std::uint32_t c : rebuilt) {
        if (c >= best) break;
        const auto& ps = clusters_[c].particles;
        if (!clusters_[c].degenerate && std::binary_search(ps.begin(), ps.end(), p)) best = c;
      }
      return best;
    };
    topoStats_.piecesMerged = mergeOrDropDegenerate(pass.candidate, pass.remove, &dropped, &ownerOf, &refinished);
  } else {
    topoStats_.piecesMerged = mergeOrDropDegenerate(pass.candidate, pass.remove, &dropped, nullptr, &refinished);
  }
  topoStats_.piecesDropped = dropped;
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    if (pass.remove[c]) pass.redoRows.insert(pass.redoRows.end(), clusters_[c].particles.begin(), clusters_[c].particles.end());
  const std::vector<std::uint32_t> finalOf = compactClusters(pass.remove, false);
  if (!incremental) {
    rebuildMemberships();
    return;
  }
  // A cluster whose members' rows change shape (split, or moved to a new index) has all its
  // members redone; one that only changed values is patched in place in the other rows.
  MembershipPatch patch;
  patch.fromList.assign(clusters_.size(), 0);
  patch.inPlace.assign(clusters_.size(), 0);
  patch.finalOfOld.assign(pass.oldCount, kNone);
  for (std::size_t c = 0; c < finalOf.size(); ++c) {
    const std::uint32_t f = finalOf[c];
    if (f == kNone) continue;
    const bool reshape = pass.split[c] || f != c;
    const bool values = pass.reshaped[c] || pass.refreshed[c] || refinished[c];
    if (reshape) pass.redoRows.insert(pass.redoRows.end(), clusters_[f].particles.begin(), clusters_[f].particles.end());
    patch.fromList[f] = reshape || values ? 1 : 0;
    patch.inPlace[f] = !reshape && values ? 1 : 0;
    if (!reshape && !values && c < pass.oldCount) patch.finalOfOld[c] = f;
  }
  for (std::size_t p = index.oldNp; p < body_->particleCount(); ++p) pass.redoRows.push_back(static_cast<std::uint32_t>(p));
  patch.redoRows = std::move(pass.redoRows);
  patchMembershipsAfterTopology(patch);
}

void Solver::patchMembershipsAfterTopology(MembershipPatch& patch) {
  weightsStale_ = true; // the clusters read them at the next step
  // Rows outside redoRows keep their shape: their clusters kept their index, and only the
  // entries of inPlace clusters get their new member index and offset. Rows in redoRows are
  // rebuilt from the untouched clusters of their old row and the fromList clusters that hold
  // them now, in cluster order, as rebuildMemberships would, and written in place where they
  // fit.
  const std::size_t np = body_->particleCount(), oldNp = memRows_.rows();
  std::vector<std::uint32_t>& redo = patch.redoRows;
  std::sort(redo.begin(), redo.end());
  redo.erase(std::unique(redo.begin(), redo.end()), redo.end());
  std::vector<std::uint32_t>& rowOf = scratch_.rowOf;
  rowOf.assign(np, kNone);
  for (std::size_t k = 0; k < redo.size(); ++k) rowOf[redo[k]] = static_cast<std::uint32_t>(k);
  // {cluster, index of the particle in it} per redo row: untouched clusters keep their member
  // index, and a rebuilt cluster knows it from its own particle list.
  std::vector<std::vector<std::array<std::uint32_t, 2>>> rows(redo.size());
  for (std::size_t k = 0; k < redo.size(); ++k) {
    const std::uint32_t p = redo[k];
    if (p >= oldNp) continue;
    for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
      if (patch.finalOfOld[memCluster_[m]] != kNone) rows[k].push_back({patch.finalOfOld[memCluster_[m]], memLocal_[m]});
  }
  for (std::size_t c = 0; c < clusters_.size(); ++c) {
    if (!patch.fromList[c]) continue;
    const Cluster& cl = clusters_[c];
    for (std::size_t i = 0; i < cl.particles.size(); ++i) {
      const std::uint32_t p = cl.particles[i];
      if (rowOf[p] != kNone) {
        rows[rowOf[p]].push_back({static_cast<std::uint32_t>(c), static_cast<std::uint32_t>(i)});
        continue;
      }
      std::uint32_t m = memRows_.begin(p);
      while (m < memRows_.end(p) && memCluster_[m] != c) ++m;
      if (!patch.inPlace[c] || m == memRows_.end(p))
        throw std::logic_error("topology change: cluster " + std::to_string(c) + " holds particle " +
                               std::to_string(p) + " whose row was not scheduled");
      memLocal_[m] = static_cast<std::uint32_t>(i);
      memQ_[m] = cl.q[i];
    }
  }
  memRows_.growRows(np);
  for (std::size_t k = 0; k < redo.size(); ++k) {
    std::sort(rows[k].begin(), rows[k].end());
    memRows_.place(redo[k], static_cast<std::uint32_t>(rows[k].size()));
  }
  resizeMemberships();
  for (std::size_t k = 0; k < redo.size(); ++k) {
    std::uint32_t o = memRows_.begin(redo[k]);
    for (const auto& [c, i] : rows[k]) {
      memCluster_[o] = c;
      memLocal_[o] = i;
      memQ_[o] = clusters_[c].q[i];
      memWeight_[o] = 0.0;
      ++o;
    }
  }
  renormaliseWeights(redo);
  compactMembershipsIfWasteful();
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
  weightsStale_ = true; // the clusters read them at the next step
  // One streaming pass over the particle-major arrays instead of a rebuild: drop the entries
  // of the removed cluster (ids above it shift down by one, as in clusters_), and append the
  // entries of the cluster added last (the largest id, so lists stay sorted). The result is
  // laid out compactly. The rows are the particles the memberships know: a topology change
  // settles a fade before it adds its particles to them.
  const std::size_t np = memRows_.rows();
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
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) n += memCluster_[m] != removedId;
      offsets[p + 1] = n + (addedLocal[p] != kNone ? 1u : 0u);
    }
  });
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  std::vector<std::uint32_t> cl(offsets.back()), loc(offsets.back());
  std::vector<Eigen::Vector3d> q(offsets.back());
  std::vector<double> w(offsets.back());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      std::uint32_t o = offsets[p];
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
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
  memCluster_.swap(cl);
  memLocal_.swap(loc);
  memQ_.swap(q);
  memWeight_.swap(w);
  memRows_.assignCompact(offsets);
  reserveMembershipRoom();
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
      for (std::uint32_t t = graph_.rows.begin(c); t < graph_.rows.end(c); ++t)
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
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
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
  fresh.surfaceNormal = clusters_[ci].surfaceNormal;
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
