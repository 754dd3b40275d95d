// Clustered shape matching: construction, validation, the step, plasticity, damping.
// Topology changes and reclustering are in solver_topology.cpp.
#include "incise/engine/solver.h"

#include "csr_patch.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "incise/base/error.h"

namespace incise::engine {

namespace {

// Reduces over [0, n) in fixed blocks: blocks run in parallel, their results are combined
// in block order, so the result does not depend on the thread count.
template <class T, class Block, class Combine>
T blockReduce(std::size_t n, std::size_t blockSize, Block block, Combine combine) {
  const std::size_t blocks = (n + blockSize - 1) / blockSize;
  std::vector<T> part(blocks);
  tbb::parallel_for(std::size_t{0}, blocks, [&](std::size_t b) {
    part[b] = block(b * blockSize, std::min(n, (b + 1) * blockSize));
  });
  T out{};
  for (std::size_t b = 0; b < blocks; ++b) out = b == 0 ? part[0] : combine(out, part[b]);
  return out;
}

std::string materialLabel(const Material& m, std::size_t t) {
  std::ostringstream s;
  s << "material '" << m.name << "' (tissue " << t << ")";
  return s.str();
}

void validateMaterial(const Material& m, std::size_t t) {
  auto bad = [&](const char* field, double value, const char* range, const char* hint) {
    std::ostringstream s;
    s << "body " << materialLabel(m, t) << ": " << field << " = " << value << " is outside "
      << range << "; " << hint;
    throw InputError(s.str());
  };
  if (!(m.density > 0.0) || !std::isfinite(m.density))
    bad("density", m.density, "(0, inf) g/mm^3", "soft tissue is about 1.05e-3 g/mm^3");
  if (!(m.stiffness > 0.0 && m.stiffness <= 1.0))
    bad("stiffness", m.stiffness, "(0, 1]", "use 1 for rigid, 1e-3..0.5 for soft tissue");
  if (!(m.damping >= 0.0 && m.damping <= 1.0))
    bad("damping", m.damping, "[0, 1]", "use 0 for none, 0.1 typical");
  if (!(m.prestrain >= 0.0 && m.prestrain < 0.5))
    bad("prestrain", m.prestrain, "[0, 0.5)", "skin uses about 0.05..0.2");
  if (!(m.yield >= 0.0) || !std::isfinite(m.yield))
    bad("yield", m.yield, "[0, inf)", "use 0..0.15");
  if (!(m.creep >= 0.0) || !std::isfinite(m.creep))
    bad("creep", m.creep, "[0, inf) 1/s", "use 0 for elastic; a rate of r per second flows 1 - e^-r of the excess strain in a second");
  if (!(m.hardening >= 0.0) || !std::isfinite(m.hardening))
    bad("hardening", m.hardening, "[0, inf)", "use 0..0.1");
  if (!(m.maxPlastic >= 0.0) || !std::isfinite(m.maxPlastic))
    bad("maxPlastic", m.maxPlastic, "[0, inf)", "use about 0.5");
  if (!(m.reclusterCondition > 1.0) || !std::isfinite(m.reclusterCondition))
    bad("reclusterCondition", m.reclusterCondition, "(1, inf)", "2 is typical");
}

} // namespace

void Solver::validateBody(const BodyDef& b) const {
  const std::size_t np = b.particleCount();
  auto fail = [](const std::string& what) { throw InputError("body: " + what); };
  if (np == 0) fail("no particles; the mesher produced an empty body (check the tissue threshold)");
  if (b.masses.size() != np) fail("masses has " + std::to_string(b.masses.size()) +
                                  " entries for " + std::to_string(np) + " particles");
  for (std::size_t p = 0; p < np; ++p) {
    if (!b.restPositions[p].allFinite())
      fail("rest position of particle " + std::to_string(p) + " is not finite");
    if (!(b.masses[p] > 0.0) || !std::isfinite(b.masses[p]))
      fail("mass of particle " + std::to_string(p) + " must be > 0 g");
  }
  if (b.cellOffsets.empty() || b.cellOffsets.front() != 0 ||
      b.cellOffsets.back() != b.cellParticles.size())
    fail("cellOffsets must start at 0 and end at cellParticles.size()");
  const std::size_t nc = b.cellCount();
  for (std::size_t c = 0; c < nc; ++c)
    if (b.cellOffsets[c + 1] < b.cellOffsets[c]) fail("cellOffsets must not decrease");
  for (std::uint32_t p : b.cellParticles)
    if (p >= np) fail("cellParticles holds particle id " + std::to_string(p) + " >= " + std::to_string(np));
  if (b.cellVolumes.size() != nc) fail("cellVolumes must have one entry per cell");
  if (b.cellTissue.size() != nc) fail("cellTissue must have one entry per cell");
  if (b.materials.empty()) fail("no materials");
  for (std::size_t c = 0; c < nc; ++c)
    if (b.cellTissue[c] >= b.materials.size())
      fail("cell " + std::to_string(c) + " has tissue " + std::to_string(b.cellTissue[c]) +
           " but only " + std::to_string(b.materials.size()) + " materials exist");
  for (const auto& e : b.edges)
    if (e[0] >= np || e[1] >= np) fail("an edge refers to a particle out of range");
  for (std::size_t t = 0; t < b.materials.size(); ++t) validateMaterial(b.materials[t], t);
}

namespace {

void validateOptions(const SolverOptions& o) {
  auto fail = [](const std::string& what) { throw InputError("solver options: " + what); };
  if (!(o.dt > 0.0) || !std::isfinite(o.dt)) fail("dt must be > 0 s (1/60 is typical)");
  if (o.substeps < 1) fail("substeps must be >= 1");
  if (o.iterations < 1) fail("iterations must be >= 1");
  if (!o.gravity.allFinite()) fail("gravity must be finite (mm/s^2)");
  if (!(o.speedLimit >= 0.0)) fail("speedLimit must be >= 0 mm/s (0 derives it)");
  if (!(o.nanRerunFraction >= 0.0 && o.nanRerunFraction <= 1.0))
    fail("nanRerunFraction must be in [0, 1]");
  if (o.reclusterFadeSteps < 1) fail("reclusterFadeSteps must be >= 1");
  if (!(o.dampingReferenceDt > 0.0)) fail("dampingReferenceDt must be > 0 s");
  if (!(o.aqqClampRatio >= 0.0 && o.aqqClampRatio < 1.0)) fail("aqqClampRatio must be in [0, 1)");
  if (!(o.pinnedMassScale >= 1.0) || !std::isfinite(o.pinnedMassScale))
    fail("pinnedMassScale must be >= 1 (1e3 is typical)");
}

} // namespace

Solver::Solver(const BodyDef& body, const SolverOptions& options)
    : body_(&body), materials_(body.materials), options_(options) {
  validateOptions(options_);
  validateBody(*body_);
  graph_ = buildCellGraph(*body_);
  particleCells_ = particleCellIncidence(*body_);
  fitMass_ = body_->masses;
  const ClusterLayout layout = seedClusters(*body_, graph_, options_.clusters);
  radius_ = layout.radius;
  buildClustersFromLayout(layout);
  mls_ = MlsModel(*body_, options_.mls);
  countNewMlsClamps(nullptr);
  const std::size_t np = body_->particleCount();
  // Room for the particles cuts will add, so a cut step does not reallocate (and fault in)
  // the per-particle arrays.
  const std::size_t room = np + np / 4 + 64;
  x_.reserve(room);
  v_.reserve(room);
  lastGood_.reserve(room);
  pinnedFlag_.reserve(room);
  fitMass_.reserve(room);
  x_ = body_->restPositions;
  v_.assign(np, Eigen::Vector3d::Zero());
  lastGood_ = x_;
  pinnedFlag_.assign(np, 0);
  computeDerived();
  fitClusters(); // goals of the rest state: a prestrained body starts with elastic energy
  counters_.elasticEnergy = elasticEnergy();
  energy0_ = kineticEnergy() + potentialEnergy() + counters_.elasticEnergy;
  counters_.kineticEnergy = 0.0;
  // The buffers a topology change writes, sized with room for growth and faulted in now.
  const std::size_t nc = body_->cellCount();
  detail::prewarm(scratch_.rowOf, room);
  detail::prewarm(scratch_.removed, nc + nc / 4);
  detail::prewarm(scratch_.changed, nc + nc / 4);
  detail::prewarm(scratch_.massChanged, room);
  reserveMembershipRoom();
  memRows_.reserve(room);
  detail::reserveRoom(graph_.neighbours);
  detail::reserveRoom(particleCells_.cells);
  graph_.rows.reserve(nc + nc / 4 + 64);
  particleCells_.rows.reserve(room);
}

void Solver::computeDerived() {
  anyPlastic_ = false;
  for (const auto& m : materials_) anyPlastic_ = anyPlastic_ || m.plastic();
  if (options_.speedLimit > 0.0) {
    speedLimit_ = options_.speedLimit;
  } else {
    Eigen::Vector3d lo = body_->restPositions[0], hi = lo;
    for (const auto& r : body_->restPositions) {
      lo = lo.cwiseMin(r);
      hi = hi.cwiseMax(r);
    }
    const double diag = std::max((hi - lo).norm(), characteristicCellSize(*body_));
    // A safety net against blow-ups, not a physical limit: well above what a falling piece
    // reaches in a few seconds, and no slower than crossing the whole body in one substep.
    speedLimit_ = std::max(diag / (options_.dt / options_.substeps), 2.0e4);
  }
}

void Solver::buildClustersFromLayout(const ClusterLayout& layout) {
  clusters_.clear();
  clusters_.reserve(layout.cells.size());
  for (std::size_t k = 0; k < layout.cells.size(); ++k) {
    Cluster c;
    c.cells = layout.cells[k];
    c.seedCell = layout.seedCell[k];
    c.tissue = body_->cellTissue[c.seedCell];
    finishCluster(c, [&](std::uint32_t p) { return body_->restPositions[p]; });
    clusters_.push_back(std::move(c));
  }
  std::vector<std::uint8_t> candidate(clusters_.size(), 1), remove;
  std::size_t dropped = 0;
  const std::size_t merged = mergeOrDropDegenerate(candidate, remove, &dropped);
  compactClusters(remove, true);
  if (merged + dropped > 0) {
    std::ostringstream s;
    s << "solver: " << merged + dropped << " cluster(s) too small or flat to define a rotation ("
      << merged << " merged into a neighbour, " << dropped << " dropped; their particles are loose)";
    warnings_.push_back(s.str());
  }
  rebuildMemberships();
}

void Solver::finishCluster(Cluster& c, const std::function<Eigen::Vector3d(std::uint32_t)>& restOf,
                           std::size_t* outClamps) {
  c.particles = cellsParticles(*body_, c.cells);
  c.restPos.resize(c.particles.size());
  for (std::size_t k = 0; k < c.particles.size(); ++k) c.restPos[k] = restOf(c.particles[k]);
  refreshClusterMasses(c, outClamps);
  c.degenerate = isDegeneratePointSet(c.restPos, options_.clusters.degenerateRatio);
}

void Solver::refreshClusterMasses(Cluster& c, std::size_t* outClamps) {
  // Everything that depends on the members' fit masses: mass, centre, offsets, A_qq.
  const std::size_t n = c.particles.size();
  c.q.resize(n);
  c.mass = 0.0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const double m = fitMass_[c.particles[k]];
    c.mass += m;
    centre += m * c.restPos[k];
  }
  if (c.mass > 0.0) centre /= c.mass;
  c.restCentre = centre;
  const double shrink = 1.0 - materials_[c.tissue].prestrain;
  Eigen::Matrix3d aqq = Eigen::Matrix3d::Zero();
  c.sumMq.setZero();
  for (std::size_t k = 0; k < n; ++k) {
    const double m = fitMass_[c.particles[k]];
    c.q[k] = shrink * (c.restPos[k] - centre);
    c.sumMq += m * c.q[k];
    aqq += m * c.q[k] * c.q[k].transpose();
  }
  int clamped = 0;
  c.aqqInv = pseudoInverseSymmetric(aqq, options_.aqqClampRatio, &clamped);
  if (outClamps)
    *outClamps += static_cast<std::size_t>(clamped);
  else
    counters_.pseudoInverseClamps += static_cast<std::size_t>(clamped);
}

std::size_t Solver::mergeOrDropDegenerate(const std::vector<std::uint8_t>& candidate,
                                          std::vector<std::uint8_t>& outRemoved, std::size_t* outDropped,
                                          const std::function<std::uint32_t(std::uint32_t)>* ownerOf,
                                          std::vector<std::uint8_t>* outRefinished) {
  std::size_t merged = 0, dropped = 0;
  // Clusters the caller already flagged stay flagged (and are never a merge target).
  std::vector<std::uint8_t> remove = outRemoved;
  remove.resize(clusters_.size(), 0);
  std::vector<std::uint8_t> refinish(clusters_.size(), 0);
  bool anyDegenerate = false;
  for (std::size_t c = 0; c < clusters_.size() && c < candidate.size(); ++c)
    anyDegenerate = anyDegenerate || (candidate[c] && clusters_[c].degenerate);
  // particle -> first non-degenerate cluster holding it (lowest index: deterministic); built
  // over every cluster only when no cheaper lookup is given.
  std::vector<std::uint32_t> ownerTable;
  if (anyDegenerate && !ownerOf) {
    ownerTable.assign(body_->particleCount(), std::numeric_limits<std::uint32_t>::max());
    for (std::size_t c = 0; c < clusters_.size(); ++c) {
      if (clusters_[c].degenerate) continue;
      for (std::uint32_t p : clusters_[c].particles)
        if (ownerTable[p] == std::numeric_limits<std::uint32_t>::max()) ownerTable[p] = static_cast<std::uint32_t>(c);
    }
  }
  auto owner = [&](std::uint32_t p) { return ownerOf ? (*ownerOf)(p) : ownerTable[p]; };
  for (std::size_t c = 0; c < clusters_.size(); ++c) {
    if (c >= candidate.size() || !candidate[c] || !clusters_[c].degenerate) continue;
    // The neighbour: the lowest-index non-degenerate cluster of the same tissue sharing a
    // particle with the piece (shared particle => adjacent cells => still connected).
    std::uint32_t target = std::numeric_limits<std::uint32_t>::max();
    for (std::uint32_t p : clusters_[c].particles) {
      const std::uint32_t o = owner(p);
      if (o != std::numeric_limits<std::uint32_t>::max() && !remove[o] &&
          clusters_[o].tissue == clusters_[c].tissue)
        target = std::min(target, o);
    }
    // A shared particle may have a lower owner of another tissue; look at every cluster of
    // the particle only when the first owner did not match.
    if (target == std::numeric_limits<std::uint32_t>::max()) {
      for (std::size_t o = 0; o < clusters_.size() && target == std::numeric_limits<std::uint32_t>::max(); ++o) {
        if (o == c || remove[o] || clusters_[o].degenerate || clusters_[o].tissue != clusters_[c].tissue)
          continue;
        for (std::uint32_t p : clusters_[c].particles)
          if (std::binary_search(clusters_[o].particles.begin(), clusters_[o].particles.end(), p)) {
            target = static_cast<std::uint32_t>(o);
            break;
          }
      }
    }
    if (target != std::numeric_limits<std::uint32_t>::max()) {
      auto& t = clusters_[target].cells;
      std::vector<std::uint32_t> merged_cells;
      std::set_union(t.begin(), t.end(), clusters_[c].cells.begin(), clusters_[c].cells.end(),
                     std::back_inserter(merged_cells));
      t = std::move(merged_cells);
      refinish[target] = 1;
      ++merged;
    } else {
      ++dropped;
    }
    remove[c] = 1;
    ++counters_.degenerateClusters;
  }
  for (std::size_t c = 0; c < clusters_.size(); ++c)
    if (refinish[c]) refinishKeepingRest(clusters_[c], nullptr);
  if (outRefinished) *outRefinished = refinish;
  if (outDropped) *outDropped = dropped;
  outRemoved = remove;
  return merged;
}

std::vector<std::uint32_t> Solver::compactClusters(const std::vector<std::uint8_t>& remove, bool keepOrder) {
  // Removes the flagged clusters and returns each cluster's new index (none when removed).
  // keepOrder: the survivors close up in order; otherwise each hole takes the last survivor,
  // so only those few clusters change index (the memberships of the rest stay valid).
  constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  const std::size_t n = clusters_.size();
  std::vector<std::uint32_t> finalOf(n, kNone);
  std::size_t end = n;
  if (keepOrder) {
    end = 0;
    for (std::size_t c = 0; c < n; ++c)
      if (!remove[c]) {
        if (end != c) clusters_[end] = std::move(clusters_[c]);
        finalOf[c] = static_cast<std::uint32_t>(end++);
      }
  } else {
    for (std::size_t c = 0; c < n; ++c)
      if (!remove[c]) finalOf[c] = static_cast<std::uint32_t>(c);
    for (std::size_t h = 0; h < end; ++h) {
      if (!remove[h]) continue;
      while (end > h + 1 && remove[end - 1]) --end;
      if (end > h + 1) {
        clusters_[h] = std::move(clusters_[end - 1]);
        finalOf[end - 1] = static_cast<std::uint32_t>(h);
        --end;
      } else {
        end = h;
      }
    }
  }
  clusters_.resize(end);
  return finalOf;
}

void Solver::rebuildMemberships() {
  const std::size_t np = body_->particleCount(), nc = clusters_.size();
  // Blocks of particle ids are filled in parallel; inside a block, clusters are visited in
  // index order, so every particle's list comes out sorted by cluster id whatever the thread
  // count (that order fixes the order of its goal sums). Clusters are compact in space and
  // ids, so each block meets only the clusters whose id range overlaps it.
  std::vector<std::uint32_t> lo(nc), hi(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    const auto& ps = clusters_[c].particles;
    lo[c] = ps.empty() ? 1u : ps.front();
    hi[c] = ps.empty() ? 0u : ps.back();
  }
  constexpr std::size_t kBlock = 4096;
  const std::size_t blocks = (np + kBlock - 1) / kBlock;
  auto visit = [&](std::size_t b, auto&& onMember) {
    const std::uint32_t first = static_cast<std::uint32_t>(b * kBlock);
    const std::uint32_t last = static_cast<std::uint32_t>(std::min(np, (b + 1) * kBlock));
    for (std::size_t c = 0; c < nc; ++c) {
      if (hi[c] < first || lo[c] >= last || lo[c] > hi[c]) continue;
      const auto& ps = clusters_[c].particles;
      for (auto it = std::lower_bound(ps.begin(), ps.end(), first); it != ps.end() && *it < last; ++it)
        onMember(c, static_cast<std::size_t>(it - ps.begin()), *it);
    }
  };
  std::vector<std::uint32_t> offsets(np + 1, 0);
  tbb::parallel_for(std::size_t{0}, blocks, [&](std::size_t b) {
    visit(b, [&](std::size_t, std::size_t, std::uint32_t p) { ++offsets[p + 1]; });
  });
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  memRows_.assignCompact(offsets);
  resizeMemberships();
  tbb::parallel_for(std::size_t{0}, blocks, [&](std::size_t b) {
    const std::size_t first = b * kBlock, last = std::min(np, (b + 1) * kBlock);
    std::vector<std::uint32_t> fill(offsets.begin() + static_cast<std::ptrdiff_t>(first),
                                    offsets.begin() + static_cast<std::ptrdiff_t>(last));
    visit(b, [&](std::size_t c, std::size_t k, std::uint32_t p) {
      const std::uint32_t slot = fill[p - first]++;
      memCluster_[slot] = static_cast<std::uint32_t>(c);
      memLocal_[slot] = static_cast<std::uint32_t>(k);
      memQ_[slot] = clusters_[c].q[k]; // particle-major copy: the goal pass reads it in order
    });
    for (std::size_t p = first; p < last; ++p) normaliseParticle(p);
  });
}

void Solver::normaliseParticle(std::size_t p) {
  // Uniform partition of unity, scaled by each cluster's fade while reclustering.
  double total = 0.0;
  for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
    total += clusters_[memCluster_[m]].fade;
  for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
    memWeight_[m] = total > 0.0 ? clusters_[memCluster_[m]].fade / total : 0.0;
}

void Solver::renormaliseWeights(const std::vector<std::uint32_t>& particles) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, particles.size(), 1024), [&](const auto& r) {
    for (std::size_t k = r.begin(); k != r.end(); ++k) normaliseParticle(particles[k]);
  });
}

std::size_t Solver::membershipCount() const { return memRows_.used(); }

void Solver::resizeMemberships() {
  const std::size_t n = memRows_.extent();
  memCluster_.resize(n);
  memLocal_.resize(n);
  memQ_.resize(n);
  memWeight_.resize(n, 0.0);
}

void Solver::compactMembershipsIfWasteful() {
  if (!memRows_.wasteful()) return;
  std::vector<std::uint32_t> spareU;
  detail::compactArray(memRows_, memCluster_, spareU);
  detail::compactArray(memRows_, memLocal_, spareU);
  std::vector<Eigen::Vector3d> spareQ;
  detail::compactArray(memRows_, memQ_, spareQ);
  std::vector<double> spareW;
  detail::compactArray(memRows_, memWeight_, spareW);
  memRows_.assignCompact(detail::compactOffsets(memRows_));
  reserveMembershipRoom();
}

void Solver::reserveMembershipRoom() {
  for (auto* v : {&memCluster_, &memLocal_}) detail::reserveRoom(*v);
  detail::reserveRoom(memQ_);
  detail::reserveRoom(memWeight_);
}

Solver::MembershipTable Solver::memberships() const {
  MembershipTable t;
  t.offsets = detail::compactOffsets(memRows_);
  for (std::size_t p = 0; p < memRows_.rows(); ++p)
    for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
      t.clusters.push_back(memCluster_[m]);
      t.weights.push_back(memWeight_[m]);
    }
  return t;
}

std::size_t Solver::passesPerStep() const {
  return static_cast<std::size_t>(options_.substeps) *
             static_cast<std::size_t>(2 * options_.iterations) +
         2;
}

// ---------------------------------------------------------------------------------------
// Pins, state, materials

void Solver::setPinned(const std::vector<std::uint32_t>& particles) {
  const std::size_t np = body_->particleCount();
  std::vector<std::uint32_t> ids = particles;
  std::sort(ids.begin(), ids.end());
  for (std::size_t k = 0; k < ids.size(); ++k) {
    if (ids[k] >= np)
      throw InputError("pins: particle id " + std::to_string(ids[k]) +
                       " is out of range (the body has " + std::to_string(np) + " particles)");
    if (k > 0 && ids[k] == ids[k - 1])
      throw InputError("pins: particle " + std::to_string(ids[k]) + " is listed twice");
  }
  if (ids.size() == np)
    throw InputError("pins: every particle of the body is pinned, so nothing can move; pin a "
                     "boundary region instead");
  if (ids.empty())
    warnings_.push_back("pins: the pin list is empty, so no particle is pinned (check the pin "
                        "region against the body)");
  std::vector<std::uint8_t> flag(np, 0);
  for (std::uint32_t p : ids) flag[p] = 1;
  const double elasticBefore = elasticEnergy();
  pinnedFlag_.swap(flag);
  updateFitMasses(flag);
  // Pinned particles carry no elastic energy: re-base so the drift does not jump.
  fitClusters();
  counters_.elasticEnergy = elasticEnergy();
  energy0_ += counters_.elasticEnergy - elasticBefore;
  pinned_ = particles; // the caller's order: targets come in it
  pinTarget_.resize(pinned_.size());
  for (std::size_t k = 0; k < pinned_.size(); ++k) pinTarget_[k] = x_[pinned_[k]];
}

void Solver::updateFitMasses(const std::vector<std::uint8_t>& previousPinned) {
  // Pinned particles weigh pinnedMassScale times their mass in the fits, so a cluster holding
  // pins follows them (the limit of an infinitely heavy particle) instead of the pins being
  // a minority vote in its rigid fit.
  const std::size_t np = body_->particleCount();
  fitMass_.resize(np);
  for (std::size_t p = 0; p < np; ++p)
    fitMass_[p] = body_->masses[p] * (pinnedFlag_[p] ? options_.pinnedMassScale : 1.0);
  bool any = false;
  for (auto& c : clusters_) {
    bool changed = false;
    for (std::uint32_t p : c.particles)
      changed = changed || (p < previousPinned.size() ? previousPinned[p] : 0) != pinnedFlag_[p];
    if (!changed) continue;
    any = true;
    const std::vector<Eigen::Vector3d> rest = c.restPos;
    const std::vector<std::uint32_t> ps = c.particles;
    finishCluster(c, [&](std::uint32_t p) {
      return rest[std::lower_bound(ps.begin(), ps.end(), p) - ps.begin()];
    });
  }
  if (any) rebuildMemberships();
}

void Solver::setPinnedTargets(const std::vector<Eigen::Vector3d>& targets) {
  if (targets.size() != pinned_.size())
    throw InputError("pins: " + std::to_string(targets.size()) + " targets given for " +
                     std::to_string(pinned_.size()) + " pinned particles");
  for (const auto& t : targets)
    if (!t.allFinite()) throw InputError("pins: a pin target is not finite");
  pinTarget_ = targets;
}

void Solver::setPinCallback(PinCallback callback) { pinCallback_ = std::move(callback); }

void Solver::setMaterial(std::size_t tissue, const Material& material) {
  if (tissue >= materials_.size())
    throw InputError("setMaterial: tissue " + std::to_string(tissue) + " does not exist (" +
                     std::to_string(materials_.size()) + " materials)");
  validateMaterial(material, tissue);
  const bool prestrainChanged = material.prestrain != materials_[tissue].prestrain;
  materials_[tissue] = material;
  if (prestrainChanged)
    for (auto& c : clusters_)
      if (c.tissue == tissue) {
        const std::vector<Eigen::Vector3d> rest = c.restPos;
        const std::vector<std::uint32_t> ps = c.particles;
        finishCluster(c, [&](std::uint32_t p) {
          return rest[std::lower_bound(ps.begin(), ps.end(), p) - ps.begin()];
        });
      }
  if (prestrainChanged) rebuildMemberships();
  computeDerived();
}

void Solver::setState(const std::vector<Eigen::Vector3d>& positions,
                      const std::vector<Eigen::Vector3d>& velocities) {
  if (positions.size() != x_.size() || velocities.size() != v_.size())
    throw InputError("setState: expected " + std::to_string(x_.size()) +
                     " positions and velocities");
  x_ = positions;
  v_ = velocities;
}

// ---------------------------------------------------------------------------------------
// The step

Eigen::Matrix3d Solver::currentApq(const Cluster& c, Eigen::Vector3d& outCentre) const {
  // Offsets from a member keep the sums small where positions are far from the origin.
  const Eigen::Vector3d ref = x_[c.particles[0]];
  Eigen::Vector3d sx = Eigen::Vector3d::Zero();
  Eigen::Matrix3d apq = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < c.particles.size(); ++k) {
    const std::uint32_t p = c.particles[k];
    const double m = fitMass_[p];
    const Eigen::Vector3d d = x_[p] - ref;
    sx += m * d;
    apq.noalias() += (m * d) * c.q[k].transpose();
  }
  const Eigen::Vector3d dc = sx / c.mass;
  outCentre = ref + dc;
  apq.noalias() -= dc * c.sumMq.transpose();
  return apq;
}

void Solver::fitClusters() {
  poses_.resize(clusters_.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      Cluster& c = clusters_[ci];
      const std::size_t n = c.particles.size();
      c.fitOk = false;
      c.inverted = false;
      if (n == 0 || !(c.mass > 0.0)) continue;
      c.F = currentApq(c, c.xc) * c.aqqInv;
      const Eigen::Matrix3d fe = c.F * c.FpInv;
      if (!fe.allFinite() || !c.xc.allFinite()) continue;
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(fe, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3d u = svd.matrixU(), v = svd.matrixV();
      Eigen::Vector3d s = svd.singularValues();
      if (u.determinant() < 0.0) {
        u.col(2) *= -1.0;
        s[2] *= -1.0;
      }
      if (v.determinant() < 0.0) {
        v.col(2) *= -1.0;
        s[2] *= -1.0;
      }
      // Now U, V are rotations and Fe = U diag(s) V^T with s[2] < 0 exactly when det Fe < 0:
      // the reflection is carried by the smallest singular value, R = U V^T is proper.
      c.inverted = s[2] < 0.0;
      c.sigma = s;
      c.V = v;
      c.T = (u * v.transpose()) * c.Fp;
      c.fitOk = c.T.allFinite();
    }
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      const Cluster& c = clusters_[ci];
      Pose& pose = poses_[ci];
      pose.T = c.T;
      pose.xc = c.xc;
      pose.alpha = c.fitOk ? materials_[c.tissue].stiffness : 0.0;
    }
  });
}

void Solver::applyGoals() {
  const std::size_t np = x_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      if (pinnedFlag_[p]) continue;
      const Eigen::Vector3d xp = x_[p];
      Eigen::Vector3d dx = Eigen::Vector3d::Zero();
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
        const Pose& c = poses_[memCluster_[m]];
        if (c.alpha == 0.0) continue; // failed fit: no goal
        dx += (memWeight_[m] * c.alpha) * (c.T * memQ_[m] + c.xc - xp);
      }
      x_[p] = xp + dx;
    }
  });
}

void Solver::damp(double h) {
  bool any = false;
  for (const auto& m : materials_) any = any || m.damping > 0.0;
  if (!any) return;
  std::vector<double> factor(materials_.size());
  for (std::size_t t = 0; t < factor.size(); ++t)
    factor[t] = 1.0 - std::pow(1.0 - materials_[t].damping, h / options_.dampingReferenceDt);
  // Rigid velocity of each cluster: linear and angular momentum about its centre.
  poses_.resize(clusters_.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      Cluster& c = clusters_[ci];
      const std::size_t n = c.particles.size();
      if (n == 0 || !(c.mass > 0.0) || !c.xc.allFinite()) {
        c.dampOk = false;
        continue;
      }
      const Eigen::Vector3d ref = c.xc;
      Eigen::Vector3d sd = Eigen::Vector3d::Zero(), sv = Eigen::Vector3d::Zero(),
                      sl = Eigen::Vector3d::Zero();
      Eigen::Matrix3d sdd = Eigen::Matrix3d::Zero();
      for (std::size_t k = 0; k < n; ++k) {
        const std::uint32_t p = c.particles[k];
        const double m = fitMass_[p];
        const Eigen::Vector3d d = x_[p] - ref;
        sd += m * d;
        sv += m * v_[p];
        sl += m * d.cross(v_[p]);
        sdd.noalias() += (m * d) * d.transpose();
      }
      const Eigen::Vector3d off = sd / c.mass;
      c.vc = sv / c.mass;
      c.dampCentre = ref + off;
      // Shift to the true centre: L_c = L - M off x vc, I_c = I - M (|off|^2 I - off off^T).
      const Eigen::Vector3d l = sl - c.mass * off.cross(c.vc);
      const Eigen::Matrix3d dd = sdd - c.mass * off * off.transpose();
      const Eigen::Matrix3d inertia = dd.trace() * Eigen::Matrix3d::Identity() - dd;
      c.omega = pseudoInverseSymmetric(inertia, 1e-8, nullptr) * l;
      c.dampOk = c.vc.allFinite() && c.omega.allFinite();
    }
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      const Cluster& c = clusters_[ci];
      Pose& pose = poses_[ci];
      pose.vc = c.vc;
      pose.omega = c.omega;
      pose.dampCentre = c.dampCentre;
      pose.damp = c.dampOk ? factor[c.tissue] : 0.0;
    }
  });
  const std::size_t np = x_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      if (pinnedFlag_[p]) continue;
      Eigen::Vector3d dv = Eigen::Vector3d::Zero();
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
        const Pose& c = poses_[memCluster_[m]];
        if (c.damp == 0.0) continue;
        const Eigen::Vector3d rigid = c.vc + c.omega.cross(x_[p] - c.dampCentre);
        dv += (memWeight_[m] * c.damp) * (rigid - v_[p]);
      }
      v_[p] += dv;
    }
  });
}

void Solver::plasticity(double h) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 8), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      Cluster& c = clusters_[ci];
      const Material& mat = materials_[c.tissue];
      if (!mat.plastic() || !c.fitOk) continue;
      const Eigen::Vector3d s = c.sigma;
      // Inverted or crushed clusters give no meaningful volume-preserving part.
      if (s.minCoeff() < 1e-4) continue;
      const double det = s.prod();
      const Eigen::Vector3d star = s / std::cbrt(det);
      const double norm = (star - Eigen::Vector3d::Ones()).norm();
      const double threshold = mat.yield + mat.hardening * c.hardening;
      if (!(norm > threshold) || norm <= 0.0) continue;
      // creep is a rate (1/s): the substep's share of it, so the flow over a given time does
      // not depend on how many substeps it is split into.
      const double gamma = std::min(mat.creep * h * (norm - threshold) / norm, 1.0);
      const Eigen::Vector3d powered(std::pow(star[0], gamma), std::pow(star[1], gamma),
                                    std::pow(star[2], gamma));
      Eigen::Matrix3d fp = c.V * powered.asDiagonal() * c.V.transpose() * c.Fp;
      const Eigen::Matrix3d dev = fp - Eigen::Matrix3d::Identity();
      const double devNorm = dev.norm();
      if (devNorm > mat.maxPlastic && devNorm > 0.0)
        fp = Eigen::Matrix3d::Identity() + dev * (mat.maxPlastic / devNorm);
      const double fpDet = fp.determinant();
      if (!(fpDet > 0.0) || !fp.allFinite()) continue;
      fp /= std::cbrt(fpDet);
      c.Fp = fp;
      c.FpInv = fp.inverse();
      // Hardening grows with the plastic flow itself (the share gamma of the deviatoric
      // stretch that flowed), so it too is the same over a given time for any substeps.
      c.hardening += gamma * norm;
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(fp);
      const Eigen::Vector3d fs = svd.singularValues();
      c.condFp = fs[2] > 0.0 ? fs[0] / fs[2] : std::numeric_limits<double>::infinity();
    }
  });
}

bool Solver::runSubsteps(int substeps, double h, std::string* outReason) {
  const std::size_t np = x_.size();
  const Eigen::Vector3d g = options_.gravity;
  const double vmax = speedLimit_;
  const std::size_t nanLimit =
      std::max<std::size_t>(16, static_cast<std::size_t>(options_.nanRerunFraction * static_cast<double>(np)));
  for (int s = 0; s < substeps; ++s) {
    xPrev_ = x_;
    const double frac = static_cast<double>(s + 1) / substeps;
    // Free flight; pins move linearly from where the step started to their targets.
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) {
        if (pinnedFlag_[p]) continue;
        v_[p] += h * g;
        x_[p] += h * v_[p];
      }
    });
    for (std::size_t k = 0; k < pinned_.size(); ++k)
      x_[pinned_[k]] = pinStart_[k] + frac * (pinTarget_[k] - pinStart_[k]);
    std::size_t inverted = 0;
    for (int it = 0; it < options_.iterations; ++it) {
      fitClusters();
      for (const auto& c : clusters_) inverted += c.inverted ? 1 : 0;
      applyGoals();
    }
    counters_.invertedClusters += inverted;
    counters_.clusterFits += clusters_.size() * static_cast<std::size_t>(options_.iterations);
    counters_.particleSubsteps += np;
    const double invH = 1.0 / h;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) v_[p] = (x_[p] - xPrev_[p]) * invH;
    });
    // Damping once per step (its factor is per time, so the total is the same), not per
    // substep: substeps then cost only their fit and goal passes.
    if (s + 1 == substeps) damp(h * substeps);
    // Speed limit and NaN guard, counted per block and summed in block order.
    struct Tally {
      std::size_t hits = 0, nans = 0, firstNan = std::numeric_limits<std::size_t>::max();
    };
    const Tally tally = blockReduce<Tally>(
        np, 4096,
        [&](std::size_t b, std::size_t e) {
          Tally t;
          for (std::size_t p = b; p < e; ++p) {
            if (!x_[p].allFinite() || !v_[p].allFinite()) {
              x_[p] = lastGood_[p];
              v_[p].setZero();
              ++t.nans;
              t.firstNan = std::min(t.firstNan, p);
              continue;
            }
            if (pinnedFlag_[p]) continue;
            const double speed = v_[p].norm();
            if (speed > vmax) {
              v_[p] *= vmax / speed;
              x_[p] = xPrev_[p] + h * v_[p];
              ++t.hits;
            }
          }
          return t;
        },
        [](Tally a, const Tally& b) {
          a.hits += b.hits;
          a.nans += b.nans;
          a.firstNan = std::min(a.firstNan, b.firstNan);
          return a;
        });
    counters_.speedLimitHits += tally.hits;
    counters_.nanCount += tally.nans;
    if (anyPlastic_) plasticity(h);
    if (tally.nans > nanLimit) {
      if (outReason) {
        std::ostringstream m;
        std::size_t badCluster = std::numeric_limits<std::size_t>::max();
        for (std::size_t c = 0; c < clusters_.size() && badCluster == std::numeric_limits<std::size_t>::max(); ++c)
          if (!clusters_[c].fitOk && !clusters_[c].particles.empty()) badCluster = c;
        const std::size_t p = tally.firstNan;
        if (badCluster == std::numeric_limits<std::size_t>::max() && memRows_.size(p) > 0)
          badCluster = memCluster_[memRows_.begin(p)];
        m << tally.nans << " of " << np << " particles went non-finite in substep " << s
          << " (first: particle " << p << "; cluster ";
        if (badCluster == std::numeric_limits<std::size_t>::max()) m << "none";
        else m << badCluster;
        m << ")";
        *outReason = m.str();
      }
      return false;
    }
  }
  return true;
}

void Solver::step() {
  const std::size_t np = x_.size();
  if (pinCallback_) {
    std::vector<Eigen::Vector3d> targets = pinTarget_;
    pinCallback_(time_ + options_.dt, targets);
    setPinnedTargets(targets);
  }
  // Inputs that are already non-finite (setState, a bad cut) are reset before the step so
  // they cannot poison whole clusters.
  for (std::size_t p = 0; p < np; ++p)
    if (!x_[p].allFinite() || !v_[p].allFinite()) {
      x_[p] = lastGood_[p];
      v_[p].setZero();
      ++counters_.nanCount;
    }
  pinStart_.resize(pinned_.size());
  for (std::size_t k = 0; k < pinned_.size(); ++k) pinStart_[k] = x_[pinned_[k]];
  // Kept in members so a step allocates nothing (fresh pages cost more than the copy).
  savedX_ = x_;
  savedV_ = v_;
  const std::vector<Eigen::Vector3d>& x0 = savedX_;
  const std::vector<Eigen::Vector3d>& v0 = savedV_;
  struct Plastic {
    Eigen::Matrix3d fp, fpInv;
    double hardening, cond;
  };
  std::vector<Plastic> plastic0;
  if (anyPlastic_) {
    plastic0.reserve(clusters_.size());
    for (const auto& c : clusters_) plastic0.push_back({c.Fp, c.FpInv, c.hardening, c.condFp});
  }
  std::string reason;
  if (!runSubsteps(options_.substeps, options_.dt / options_.substeps, &reason)) {
    x_ = x0;
    v_ = v0;
    for (std::size_t c = 0; c < plastic0.size(); ++c) {
      clusters_[c].Fp = plastic0[c].fp;
      clusters_[c].FpInv = plastic0[c].fpInv;
      clusters_[c].hardening = plastic0[c].hardening;
      clusters_[c].condFp = plastic0[c].cond;
    }
    ++counters_.stepsRerun;
    std::string reason2;
    if (!runSubsteps(2 * options_.substeps, options_.dt / (2 * options_.substeps), &reason2)) {
      std::ostringstream m;
      m << "solver step " << stepIndex_ << " (t = " << time_ << " s) is unstable: " << reason2
        << ", also after re-running with half the time step; lower dt or stiffness, or check "
           "the body for inverted or degenerate cells";
      throw UnstableError(m.str());
    }
  }
  lastGood_ = x_;
  time_ += options_.dt;
  ++stepIndex_;
  counters_.plasticStageRan = anyPlastic_;
  // Before reclustering changes the clusters: the poses are those of the step's last fit.
  counters_.elasticEnergy = elasticEnergy();
  advanceReclustering();
  counters_.kineticEnergy = kineticEnergy();
  counters_.energyDrift =
      counters_.kineticEnergy + potentialEnergy() + counters_.elasticEnergy - energy0_;
  const double maxSpeed = blockReduce<double>(
      np, 4096,
      [&](std::size_t b, std::size_t e) {
        double s = 0.0;
        for (std::size_t p = b; p < e; ++p) s = std::max(s, v_[p].squaredNorm());
        return s;
      },
      [](double a, double b) { return std::max(a, b); });
  counters_.maxSpeed = std::max(counters_.maxSpeed, std::sqrt(maxSpeed));
}

double Solver::kineticEnergy() const {
  return 0.5 * blockReduce<double>(
                   x_.size(), 4096,
                   [&](std::size_t b, std::size_t e) {
                     double s = 0.0;
                     for (std::size_t p = b; p < e; ++p) s += body_->masses[p] * v_[p].squaredNorm();
                     return s;
                   },
                   [](double a, double b) { return a + b; });
}

double Solver::elasticEnergy() const {
  if (poses_.size() != clusters_.size()) return 0.0;
  const double h = options_.dt / options_.substeps;
  return 0.5 / (h * h) *
         blockReduce<double>(
             x_.size(), 4096,
             [&](std::size_t b, std::size_t e) {
               double s = 0.0;
               for (std::size_t p = b; p < e; ++p) {
                 if (pinnedFlag_[p]) continue;
                 double sp = 0.0;
                 for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
                   const Pose& c = poses_[memCluster_[m]];
                   if (c.alpha == 0.0) continue;
                   sp += memWeight_[m] * c.alpha * (c.T * memQ_[m] + c.xc - x_[p]).squaredNorm();
                 }
                 s += body_->masses[p] * sp;
               }
               return s;
             },
             [](double a, double b) { return a + b; });
}

double Solver::potentialEnergy() const {
  const Eigen::Vector3d g = options_.gravity;
  return blockReduce<double>(
      x_.size(), 4096,
      [&](std::size_t b, std::size_t e) {
        double s = 0.0;
        for (std::size_t p = b; p < e; ++p) s -= body_->masses[p] * g.dot(x_[p]);
        return s;
      },
      [](double a, double b) { return a + b; });
}

std::vector<double> Solver::strain() const {
  const std::vector<Eigen::Matrix3d> f = deformationGradients();
  std::vector<double> out(f.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, f.size(), 2048), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p)
      out[p] = (0.5 * (f[p].transpose() * f[p] - Eigen::Matrix3d::Identity())).norm();
  });
  return out;
}

std::vector<Eigen::Matrix3d> Solver::deformationGradients() const {
  // Each cluster's affine fit of the current positions, F_c = A_pq A_qq^-1, maps the
  // prestrained offsets q = (1 - prestrain) (r - c); times (1 - prestrain) it maps the rest
  // offsets. A particle's F blends its clusters' with the partition weights: the gradient at
  // the scale the solver resolves. (Neighbouring particles in different clusters follow
  // different goals, most of all under prestrain, so a gradient over one ring of neighbours
  // reads those sub-cluster offsets as strains far above 1.) Particles in no cluster take the
  // MLS gradient over their neighbours.
  std::vector<Eigen::Matrix3d> out;
  mls_.deformationGradients(x_, out);
  std::vector<Eigen::Matrix3d> fc(clusters_.size(), Eigen::Matrix3d::Zero());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      const Cluster& c = clusters_[ci];
      if (c.particles.empty() || !(c.mass > 0.0)) continue;
      Eigen::Vector3d centre;
      fc[ci] = (1.0 - materials_[c.tissue].prestrain) * currentApq(c, centre) * c.aqqInv;
    }
  });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, out.size(), 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
      double total = 0.0;
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
        f += memWeight_[m] * fc[memCluster_[m]];
        total += memWeight_[m];
      }
      if (total > 0.0 && f.allFinite()) out[p] = f / total;
    }
  });
  return out;
}

std::uint64_t Solver::stateHash() const {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* data, std::size_t bytes) {
    const auto* c = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) {
      h ^= c[i];
      h *= 1099511628211ull;
    }
  };
  mix(x_.data(), x_.size() * sizeof(Eigen::Vector3d));
  mix(v_.data(), v_.size() * sizeof(Eigen::Vector3d));
  for (const auto& c : clusters_) mix(c.Fp.data(), sizeof(double) * 9);
  return h;
}

std::vector<Eigen::Vector3d> runDisplacements(const BodyDef& body, const SolverOptions& options,
                                              std::size_t steps,
                                              const std::vector<std::uint32_t>& pinned) {
  Solver solver(body, options);
  if (!pinned.empty()) solver.setPinned(pinned);
  for (std::size_t s = 0; s < steps; ++s) solver.step();
  std::vector<Eigen::Vector3d> out(body.particleCount());
  for (std::size_t p = 0; p < out.size(); ++p) out[p] = solver.positions()[p] - body.restPositions[p];
  return out;
}

} // namespace incise::engine
