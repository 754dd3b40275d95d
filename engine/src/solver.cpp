// Clustered shape matching: construction, validation, the step, plasticity, damping.
// Topology changes and reclustering are in solver_topology.cpp.
#include "incise/engine/solver.h"

#include "csr_patch.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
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

// Above this the global step's condition number makes the iterations meaningless; bone is
// held by pins (rigid), not by a modulus.
constexpr double kMaxYoungsModulus = 1e8; // Pa
// The non-affine stiffness k_non = f mu V / a. f = 2 charges the members' motion that no
// affine map explains as shape matching does (for a cluster with isotropic A_qq the whole
// energy is then (k / 2) sum W |d - R q|^2). A strain varying across a cluster is partly
// averaged away by the fit (f = 10 would charge that back: a column's sag within 5 %), but
// the same term also charges a bending cluster's curvature, which f = 10 makes five times
// too stiff; f = 2 keeps bending within 1.9 times Euler-Bernoulli at 1.6 clusters per
// thickness.
constexpr double kNonAffineFactor = 2.0;
// With the cells' gradients (below) a strain varying across a cluster is no longer averaged
// away (a column within 1.5 % at f = 1), so the term need not charge it back: f = 1 brings
// bending within 10 % of Euler-Bernoulli at 2.7 clusters per thickness.
constexpr double kNonAffineFactorCells = 1.0;
// The cells' gradients pass the patch test, but they hand a tissue boundary's traction to the
// particles on it, which a cluster of radius R holds only through its non-affine springs
// (stiffness about 2 mu h^3 / R^2 on a particle, h the cell size): on a rough, prestressed
// boundary those particles would move by about sigma R^2 / (mu h). Clusters up to two cells
// in radius use them; larger ones keep the least-squares fit (which spreads the pull over
// the cluster but does not pass the patch test).
constexpr double kCellGradientRadius = 2.0;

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
  if (!(m.youngsModulus > 0.0 && m.youngsModulus <= kMaxYoungsModulus))
    bad("youngsModulus", m.youngsModulus, "(0, 1e8] Pa",
        "soft tissue is 1e3..1e6 Pa; hold bone with pins instead of a stiffer modulus");
  if (!(m.poissonRatio >= 0.0 && m.poissonRatio <= 0.49))
    bad("poissonRatio", m.poissonRatio, "[0, 0.49]", "soft tissue is about 0.3..0.49");
  if (!(m.viscosity >= 0.0 && m.viscosity <= 1e5))
    bad("viscosity", m.viscosity, "[0, 1e5] Pa s", "soft tissue is about 1..20 Pa s");
  for (int a = 0; a < 3; ++a)
    if (!(m.prestrain[a] >= 0.0 && m.prestrain[a] < 0.5))
      bad("prestrain", m.prestrain[a], "[0, 0.5) on each axis", "skin uses about 0.05..0.2");
  if (!(m.prestrainAlongSurface >= 0.0 && m.prestrainAlongSurface + m.prestrain.maxCoeff() < 0.5))
    bad("prestrainAlongSurface", m.prestrainAlongSurface, "[0, 0.5) together with each axis of prestrain",
        "skin uses about 0.05..0.2, with prestrain 0");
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
  if (o.cgIterations < 1) fail("cgIterations must be >= 1");
  if (!(o.tolerance >= 0.0 && o.tolerance < 1.0)) fail("tolerance must be in [0, 1)");
  if (!(o.aqqClampRatio >= 0.0 && o.aqqClampRatio < 1.0)) fail("aqqClampRatio must be in [0, 1)");
}

} // namespace

Solver::Solver(const BodyDef& body, const SolverOptions& options)
    : body_(&body), materials_(body.materials), options_(options) {
  validateOptions(options_);
  validateBody(*body_);
  const std::size_t normals = options_.cellSurfaceNormals.size();
  if (normals != 0 && normals != body_->cellCount())
    throw InputError("solver options: cellSurfaceNormals has " + std::to_string(normals) + " entries for " +
                     std::to_string(body_->cellCount()) + " cells; give one per cell or none");
  for (std::size_t t = 0; t < materials_.size(); ++t)
    if (materials_[t].prestrainAlongSurface > 0.0 && normals == 0)
      throw InputError("body " + materialLabel(materials_[t], t) +
                       ": prestrainAlongSurface needs the cells' surface normals (cellSurfaceNormals)");
  graph_ = buildCellGraph(*body_);
  particleCells_ = particleCellIncidence(*body_);
  double total = 0.0;
  for (double m : body_->masses) total += m;
  massFloor_ = 1e-9 * total / static_cast<double>(body_->particleCount());
  fitMass_.resize(body_->particleCount());
  for (std::size_t p = 0; p < fitMass_.size(); ++p) fitMass_[p] = fitMassOf(body_->masses[p]);
  const ClusterLayout layout = seedClusters(*body_, graph_, options_.clusters);
  radius_ = layout.radius;
  cellSize_ = characteristicCellSize(*body_);
  cellGradients_ = radius_ <= kCellGradientRadius * cellSize_ * (1.0 + 1e-9);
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
  refreshWeightsIfStale();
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
    c.surfaceNormal = meanSurfaceNormal(c.cells);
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

Eigen::Vector3d Solver::meanSurfaceNormal(const std::vector<std::uint32_t>& cells) const {
  // Normals of one surface may come with either sign: each is turned to agree with the sum so
  // far (in cell order, so the result does not depend on threads).
  if (options_.cellSurfaceNormals.empty()) return Eigen::Vector3d::Zero();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::uint32_t c : cells) {
    if (c >= options_.cellSurfaceNormals.size()) continue;
    const Eigen::Vector3d& n = options_.cellSurfaceNormals[c];
    if (!n.allFinite()) continue;
    sum += sum.dot(n) < 0.0 ? Eigen::Vector3d(-n) : n;
  }
  const double len = sum.norm();
  return len > 0.0 ? Eigen::Vector3d(sum / len) : Eigen::Vector3d::Zero();
}

namespace {

/// The stretch c of the @p freeAxes principal directions that carry no prestrain, at which the
/// stress along them is zero while the others are stretched to a product @p fixedProduct: the
/// root in (0, 1] of mu (c - 1) + 1.5 lambda c (1 - d^(-1/3)), d = fixedProduct c^freeAxes,
/// the stress of the cluster energy (shape matching's rotation and volume projections) along
/// a free axis for a diagonal fit. 1 when lambda is 0 (no Poisson contraction).
double stressFreeStretch(double fixedProduct, int freeAxes, double mu, double lambda) {
  auto stress = [&](double c) {
    return mu * (c - 1.0) + 1.5 * lambda * c * (1.0 - 1.0 / std::cbrt(fixedProduct * std::pow(c, freeAxes)));
  };
  double lo = 1e-3, hi = 1.0;
  if (stress(hi) <= 0.0) return hi;
  if (stress(lo) >= 0.0) return lo;
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    (stress(mid) > 0.0 ? hi : lo) = mid;
  }
  return 0.5 * (lo + hi);
}

} // namespace

Eigen::Matrix3d Solver::shrinkOf(const Cluster& c) const {
  // S0 = diag(1 - prestrain) - t (I - n n^T): the rest shape shrunk per axis, and by t across
  // the plane of the surface (none where the cluster has no surface normal). The scan shows
  // the tissue as it is in the body, under that tension and free of stress along the
  // directions without prestrain (through the skin): there the rest shape is stretched by
  // 1 / c, c the stress-free stretch, so the tissue as scanned is at rest along them instead
  // of contracting (Poisson) when the run starts.
  const Material& m = materials_[c.tissue];
  Eigen::Matrix3d s = (Eigen::Vector3d::Ones() - m.prestrain).asDiagonal();
  if (m.prestrainAlongSurface > 0.0 && c.surfaceNormal.squaredNorm() > 0.0)
    s -= m.prestrainAlongSurface *
         (Eigen::Matrix3d::Identity() - c.surfaceNormal * c.surfaceNormal.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(s);
  Eigen::Vector3d values = eig.eigenvalues();
  std::array<bool, 3> free{}; // principal directions without prestrain
  double fixedProduct = 1.0;
  int freeAxes = 0;
  for (int i = 0; i < 3; ++i) {
    free[std::size_t(i)] = values[i] >= 1.0 - 1e-12;
    if (free[std::size_t(i)]) ++freeAxes;
    else fixedProduct /= values[i];
  }
  if (freeAxes == 0 || freeAxes == 3) return s;
  const double stretch = stressFreeStretch(fixedProduct, freeAxes, m.shearModulus(), m.lameLambda());
  for (int i = 0; i < 3; ++i)
    if (free[std::size_t(i)]) values[i] = 1.0 / stretch;
  return eig.eigenvectors() * values.asDiagonal() * eig.eigenvectors().transpose();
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
  c.shrink = shrinkOf(c);
  for (std::size_t k = 0; k < n; ++k) c.q[k] = c.shrink * (c.restPos[k] - centre);
  // Until the memberships give the partition weights, every member counts whole.
  c.wm.resize(n);
  for (std::size_t k = 0; k < n; ++k) c.wm[k] = fitMass_[c.particles[k]];
  const int clamped = refreshClusterWeights(c);
  if (outClamps)
    *outClamps += static_cast<std::size_t>(clamped);
  else
    counters_.pseudoInverseClamps += static_cast<std::size_t>(clamped);
}

int Solver::refreshClusterWeights(Cluster& c) const {
  // The cluster's energy is (k / 2) sum_i W_i |x_i - x_c - T (q_i - q_c)|^2 with W_i = w_i m_i
  // (w the partition weight): its mass, centre and A_qq use the same W, so the centre's and
  // the projection's derivatives vanish and the goal pull is the energy's gradient.
  const std::size_t n = c.particles.size();
  c.massW = 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    c.massW += c.wm[k];
    sum += c.wm[k] * c.q[k];
  }
  c.qBar = c.massW > 0.0 ? Eigen::Vector3d(sum / c.massW) : Eigen::Vector3d::Zero();
  Eigen::Matrix3d aqq = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d d = c.q[k] - c.qBar;
    aqq.noalias() += c.wm[k] * d * d.transpose();
  }
  int clamped = 0;
  c.aqqInv = pseudoInverseSymmetric(aqq, options_.aqqClampRatio, &clamped);
  const double cellVolume = cellConsistentGradients(c);
  // The affine part V (mu |F - R|^2 + 1.5 lambda |F - P|^2) is linear elasticity at small
  // strain whatever the cluster's shape (|F - P|^2 is (tr E)^2 / 3 there); the rest of the
  // members' motion, the part no affine map explains, costs (k_non / 2) sum W |d - F q|^2 with
  // k_non = 2 mu V / a (a = tr(A_qq) / 3): what shape matching would charge for it.
  const Material& mat = materials_[c.tissue];
  const double volume = c.massW / mat.density;
  const double a = aqq.trace() / 3.0;
  const double factor = cellGradients_ ? kNonAffineFactorCells : kNonAffineFactor;
  c.kNon = a > 0.0 ? factor * mat.shearModulus() * volume / a : 0.0;
  c.kAff = 2.0 * cellVolume * (mat.shearModulus() + 1.5 * mat.lameLambda());
  c.volShare = mat.shearModulus() + 1.5 * mat.lameLambda() > 0.0
                   ? 1.5 * mat.lameLambda() / (mat.shearModulus() + 1.5 * mat.lameLambda())
                   : 0.0;
  c.volume = cellVolume;
  return clamped;
}

namespace {

// A cell's moment matrix with an eigenvalue below this share of the largest is flat (its
// thickness under a tenth of its width), and a cell under this share of a lattice cell's
// volume a sliver: neither gives the cluster's gradient a part of its own.
constexpr double kCellFlatRatio = 1e-2;
constexpr double kCellSliverVolume = 0.05;
// A cluster whose usable cells hold less than this share of its volume (a piece a cut left)
// keeps its least-squares gradient.
constexpr double kCellsKept = 0.95;

bool hasCoincidentVertices(const std::vector<Eigen::Vector3d>& q, const std::uint32_t* local, std::uint32_t count,
                           double tolerance) {
  const double t2 = tolerance * tolerance;
  for (std::uint32_t i = 0; i < count; ++i)
    for (std::uint32_t j = i + 1; j < count; ++j)
      if ((q[local[i]] - q[local[j]]).squaredNorm() < t2) return true;
  return false;
}

} // namespace

double Solver::cellConsistentGradients(Cluster& c) const {
  // The cluster's deformation gradient is the volume-weighted mean of its cells' own: each
  // cell's least-squares gradient of its vertices (for a lattice hexahedron the mean gradient
  // of the trilinear element, for a tetrahedron its exact one), weighted by the cell's volume
  // times its share fade_c / (sum of the fades of the clusters that hold it). Summed over the
  // clusters, these weights integrate the gradient over every cell once, as finite elements
  // do, so a uniform stress is in equilibrium at every particle (the patch test); the
  // least-squares fit over overlapping clusters is not (its weights near a boundary do not
  // sum to the boundary's). A flat cell gives no gradient across its plane: the cluster's
  // least-squares weights make up what the cells leave out, so every affine map is exact.
  // Without the cells' gradients the weights are the fit's, derived where they are needed
  // (memberGradient): only the volume is wanted.
  const std::size_t n = cellGradients_ ? c.particles.size() : 0;
  c.grad.assign(n, Eigen::Vector3d::Zero());
  double total = 0.0, all = 0.0; // the volume of the cells that give a gradient, of all
  std::array<std::uint32_t, 64> local{};
  for (std::uint32_t e : c.cells) {
    const std::uint32_t b = body_->cellOffsets[e], en = body_->cellOffsets[e + 1];
    const double share = e < cellFade_.size() && cellFade_[e] > 0.0 ? c.fade / cellFade_[e] : 1.0;
    const double w = share * body_->cellVolumes[e];
    const std::uint32_t count = en - b;
    if (!(w > 0.0)) continue;
    all += w;
    if (!cellGradients_ || count < 4 || count > local.size()) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    bool members = true;
    for (std::uint32_t k = 0; k < count && members; ++k) {
      const auto it = std::lower_bound(c.particles.begin(), c.particles.end(), body_->cellParticles[b + k]);
      members = it != c.particles.end() && *it == body_->cellParticles[b + k];
      if (members) local[k] = static_cast<std::uint32_t>(it - c.particles.begin());
      if (members) mean += c.q[local[k]];
    }
    if (!members) continue;
    mean /= static_cast<double>(count);
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    for (std::uint32_t k = 0; k < count; ++k) {
      const Eigen::Vector3d d = c.q[local[k]] - mean;
      a.noalias() += d * d.transpose();
    }
    // Slivers (a cut's thin fragments) and cells whose vertices a cut has split apart inside
    // them define no usable gradient: their share is left to the least-squares weights.
    int flat = 0;
    const Eigen::Matrix3d aInv = pseudoInverseSymmetric(a, kCellFlatRatio, &flat);
    if (flat > 0 || body_->cellVolumes[e] < kCellSliverVolume * cellSize_ * cellSize_ * cellSize_ ||
        hasCoincidentVertices(c.q, local.data(), count, 1e-6 * cellSize_))
      continue;
    for (std::uint32_t k = 0; k < count; ++k) c.grad[local[k]] += w * (aInv * (c.q[local[k]] - mean));
    total += w;
  }
  Eigen::Matrix3d reproduced = Eigen::Matrix3d::Zero(); // sum_k q_k grad_k^T, the identity if exact
  if (total > 0.0)
    for (std::size_t k = 0; k < n; ++k) {
      c.grad[k] /= total;
      reproduced.noalias() += c.q[k] * c.grad[k].transpose();
    }
  // sum_k q_k (W_k A^-1 (q_k - qBar))^T is the identity, so adding (I - reproduced)^T times
  // the least-squares weights makes the sum exact (and gives them whole without cells).
  // Where cells were left out (a cut's slivers and split cells), the few that are left would
  // decide the gradient alone: the least-squares weights take the share left out.
  const Eigen::Matrix3d fix = (Eigen::Matrix3d::Identity() - reproduced).transpose();
  const double kept = all > 0.0 && total >= kCellsKept * all ? total / all : 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d ls = c.wm[k] * (c.aqqInv * (c.q[k] - c.qBar));
    c.grad[k] = kept * (c.grad[k] + fix * ls) + (1.0 - kept) * ls;
  }
  return all > 0.0 ? all : c.massW / materials_[c.tissue].density;
}

void Solver::refreshWeightsIfStale() {
  if (!weightsStale_) return;
  weightsStale_ = false;
  coarseStale_ = true;
  // Scatter the particle-major partition weights into each cluster's member order.
  for (auto& c : clusters_) c.wm.assign(c.particles.size(), 0.0);
  cellFade_.assign(body_->cellCount(), 0.0);
  for (const auto& c : clusters_)
    for (std::uint32_t e : c.cells) cellFade_[e] += c.fade;
  const std::size_t np = x_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p)
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
        clusters_[memCluster_[m]].wm[memLocal_[m]] = memWeight_[m] * fitMass_[p];
  });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 8), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) refreshClusterWeights(clusters_[ci]);
  });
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
  weightsStale_ = true; // the clusters read them at the next step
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
  weightsStale_ = true; // the clusters read them at the next step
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
  return static_cast<std::size_t>(options_.substeps) * static_cast<std::size_t>(options_.iterations) *
             static_cast<std::size_t>(2 + 2 * options_.cgIterations) +
         2;
}

// ---------------------------------------------------------------------------------------
// Pins, state, materials

void Solver::setPinned(const std::vector<std::uint32_t>& particles) {
  coarseStale_ = true; // the coarse level holds only free particles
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
  // The fits (and fit masses) do not depend on pins; re-base the energy at the new fit so
  // the drift does not jump.
  fitClusters();
  counters_.elasticEnergy = elasticEnergy();
  energy0_ += counters_.elasticEnergy - elasticBefore;
  pinned_ = particles; // the caller's order: targets come in it
  pinTarget_.resize(pinned_.size());
  for (std::size_t k = 0; k < pinned_.size(); ++k) pinTarget_[k] = x_[pinned_[k]];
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
  weightsStale_ = true; // the stiffness follows the modulus
  const bool prestrainChanged = material.prestrain != materials_[tissue].prestrain ||
                                material.prestrainAlongSurface != materials_[tissue].prestrainAlongSurface;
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
    const double m = c.wm[k];
    const Eigen::Vector3d d = x_[c.particles[k]] - ref;
    sx += m * d;
    apq.noalias() += (m * d) * c.q[k].transpose();
  }
  const Eigen::Vector3d dc = sx / c.massW;
  outCentre = ref + dc;
  apq.noalias() -= (c.massW * dc) * c.qBar.transpose();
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
      if (n == 0 || !(c.massW > 0.0)) continue;
      c.Fls = currentApq(c, c.xc) * c.aqqInv;
      if (cellGradients_) {
        Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
        const Eigen::Vector3d ref = x_[c.particles[0]]; // the weights sum to zero
        for (std::size_t k = 0; k < n; ++k) f.noalias() += (x_[c.particles[k]] - ref) * c.grad[k].transpose();
        c.F = f;
      } else {
        c.F = c.Fls; // the weights are the fit's
      }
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
      // Two projections of Fe: the nearest rotation R (shear energy) and the nearest
      // volume-preserving map U diag(s / det^(1/3)) V^T (volume energy; R when inverted).
      // Their stiffness-weighted mean is the goal: with the two fixed, the sum of the two
      // energies is k |x - goal|^2 / 2 plus a constant, k = k_mu + k_lambda.
      const Eigen::Matrix3d rot = u * v.transpose();
      const double det = s.prod();
      const Eigen::Matrix3d vol =
          det > 0.0 ? Eigen::Matrix3d(u * (s / std::cbrt(det)).asDiagonal() * v.transpose()) : rot;
      c.rotFp = rot * c.Fp;
      c.volFp = vol * c.Fp;
      c.T = (1.0 - c.volShare) * c.rotFp + c.volShare * c.volFp;
      c.fitOk = c.T.allFinite() && c.F.allFinite() && c.Fls.allFinite() && c.kAff > 0.0;
    }
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      const Cluster& c = clusters_[ci];
      Pose& pose = poses_[ci];
      pose.F = c.Fls;
      pose.B = c.F - c.T;
      pose.aInv = c.aqqInv;
      pose.xc = c.xc;
      pose.qBar = c.qBar;
      pose.kNon = c.fitOk ? c.kNon : 0.0;
      pose.kAff = c.fitOk ? c.kAff : 0.0;
      pose.invMassW = c.massW > 0.0 ? 1.0 / c.massW : 0.0;
    }
  });
}

double Solver::dot(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) const {
  return blockReduce<double>(
      a.size(), 4096,
      [&](std::size_t lo, std::size_t hi) {
        double s = 0.0;
        for (std::size_t p = lo; p < hi; ++p) s += a[p].dot(b[p]);
        return s;
      },
      [](double u, double w) { return u + w; });
}

void Solver::residual(double h) {
  // r = b - A x for the free particles: the inertial pull m (y - x) / h^2 plus every
  // cluster's pull k W (goal - x), with the goals of the last fit; and the diagonal of A.
  const double ih2 = 1.0 / (h * h);
  const std::size_t np = x_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      if (pinnedFlag_[p]) {
        res_[p].setZero();
        diag_[p] = 1.0;
        continue;
      }
      const Eigen::Vector3d xp = x_[p];
      const double m = body_->masses[p];
      Eigen::Vector3d f = (m * ih2) * (y_[p] - xp);
      double d = m * ih2;
      for (std::uint32_t k = memRows_.begin(p); k < memRows_.end(p); ++k) {
        const Pose& c = poses_[memCluster_[k]];
        if (c.kAff == 0.0) continue; // failed fit: no force
        const double w = memWeight_[k] * fitMass_[p];
        const Eigen::Vector3d q = memQ_[k] - c.qBar;
        const Eigen::Vector3d aq = c.aInv * q;
        const Eigen::Vector3d g = memberGradient(k, w, aq);
        f -= (w * c.kNon) * (xp - c.xc - c.F * q) + c.kAff * (c.B * g);
        d += c.kNon * w * std::max(0.0, 1.0 - w * c.invMassW - w * q.dot(aq)) + c.kAff * g.squaredNorm();
      }
      res_[p] = f;
      diag_[p] = d > 0.0 ? d : 1.0;
    }
  });
}

void Solver::prepareApply() {
  // Per membership of particle i in cluster c, with q = q_i - qBar_c and W = w_ic m_i:
  //   A u gets  s (u_i - mean_c(u)) + F_c(u) z  (+ G_c(u) zg with cell gradients),
  //   s = W k_non,  z = W k_aff A_qq^-1 q - s q  (zg = 0),  or with cell gradients
  //   z = -s q and zg = k_aff grad_ic. Constant within a substep.
  const std::size_t n = memCluster_.size();
  memS_.resize(n);
  memZ_.resize(n);
  if (cellGradients_) memZg_.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, x_.size(), 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p)
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
        const Cluster& c = clusters_[memCluster_[m]];
        const double w = memWeight_[m] * fitMass_[p];
        const Eigen::Vector3d q = memQ_[m] - c.qBar;
        const double sNon = w * c.kNon;
        memS_[m] = sNon;
        if (cellGradients_) {
          memZ_[m] = -sNon * q;
          memZg_[m] = c.kAff * memberGradient(m, w, Eigen::Vector3d::Zero());
        } else {
          memZ_[m] = (w * c.kAff) * (c.aqqInv * q) - sNon * q;
        }
      }
  });
}

void Solver::applyMatrix(const std::vector<Eigen::Vector3d>& u, std::vector<Eigen::Vector3d>& out, double h) {
  // A u = M u / h^2 + sum_c W [k_non (u - mean_c(u) - F_c(u) q) + k_aff F_c(u) A_qq^-1 q], with
  // mean_c the W-weighted mean and F_c(u) = sum W (u - mean) q^T A_qq^-1 the affine fit of u.
  const double ih2 = 1.0 / (h * h);
  clusterF_.resize(clusters_.size());
  clusterG_.resize(clusters_.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      const Cluster& c = clusters_[ci];
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Matrix3d g = Eigen::Matrix3d::Zero(), fg = Eigen::Matrix3d::Zero();
      for (std::size_t k = 0; k < c.particles.size(); ++k) {
        const Eigen::Vector3d uk = u[c.particles[k]];
        const Eigen::Vector3d wu = c.wm[k] * uk;
        sum += wu;
        g.noalias() += wu * (c.q[k] - c.qBar).transpose();
        if (cellGradients_) fg.noalias() += uk * c.grad[k].transpose();
      }
      clusterMean_[ci] = sum * poses_[ci].invMassW;
      clusterF_[ci] = g * c.aqqInv; // sum W (u - mean) q^T = sum W u q^T, as sum W q = 0
      if (cellGradients_) clusterG_[ci] = fg;
    }
  });
  const std::size_t np = x_.size();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      if (pinnedFlag_[p]) {
        out[p].setZero();
        continue;
      }
      const Eigen::Vector3d up = u[p];
      Eigen::Vector3d a = (body_->masses[p] * ih2) * up;
      for (std::uint32_t k = memRows_.begin(p); k < memRows_.end(p); ++k) {
        const std::uint32_t c = memCluster_[k];
        if (poses_[c].kAff == 0.0) continue; // failed fit
        a += memS_[k] * (up - clusterMean_[c]) + clusterF_[c] * memZ_[k];
        if (cellGradients_) a += clusterG_[c] * memZg_[k];
      }
      out[p] = a;
    }
  });
}

// The coarse space of the two-level preconditioner: one function per cluster, its partition
// weight w_ic on the free particles. Together they hold every translation (the weights sum
// to one), which the Jacobi part cannot move when K >> M / h^2, and smooth fields at the
// cluster scale (bending). A_H = Phi^T A Phi, with A's terms written per particle and per
// cluster e, t_e(c) = sum_{i in e} W_ie w_ic, g_e(c) = sum_{i in e} W_ie w_ic q_i and
// a_e(c) = sum_{i in e} w_ic grad_ie:
//   A_H = sum_i s_i phi(i) phi(i)^T
//       - sum_e k_non,e (t_e t_e^T / M_e + g_e^T A_e^-1 g_e) + sum_e k_aff,e a_e^T a_e,
//   s_i = m_i / h^2 + sum_e k_non,e W_ie.
struct Solver::Coarse {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt;
  double h = 0.0;
  bool ok = false;
  Eigen::VectorXd rhs;
};

Solver::~Solver() = default;

namespace {

// Sparse rows gathered through a dense scratch (per thread), in ascending column order.
struct CoarseEntry {
  std::uint32_t col;
  double t;
  Eigen::Vector3d g, a;
};
using CoarseRow = std::vector<CoarseEntry>;

template <class Each>
void gatherRow(std::size_t n, Each each, CoarseRow& out) {
  thread_local std::vector<double> dense;
  thread_local std::vector<Eigen::Vector3d> denseG, denseA;
  thread_local std::vector<std::uint8_t> seenFlag;
  thread_local std::vector<std::uint32_t> seen;
  dense.resize(n, 0.0);
  denseG.resize(n, Eigen::Vector3d::Zero());
  denseA.resize(n, Eigen::Vector3d::Zero());
  seenFlag.resize(n, 0);
  seen.clear();
  each([&](std::uint32_t d, double v, const Eigen::Vector3d& g, const Eigen::Vector3d& a) {
    if (!seenFlag[d]) {
      seenFlag[d] = 1;
      seen.push_back(d);
    }
    dense[d] += v;
    denseG[d] += g;
    denseA[d] += a;
  });
  std::sort(seen.begin(), seen.end());
  out.clear();
  for (std::uint32_t d : seen) {
    out.push_back({d, dense[d], denseG[d], denseA[d]});
    dense[d] = 0.0;
    denseG[d].setZero();
    denseA[d].setZero();
    seenFlag[d] = 0;
  }
}

} // namespace

void Solver::buildCoarse(double h) {
  if (!coarse_) coarse_ = std::make_unique<Coarse>();
  Coarse& co = *coarse_;
  const std::size_t nc = clusters_.size(), np = x_.size();
  const double ih2 = 1.0 / (h * h);
  std::vector<double> sdiag(np, 0.0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      if (pinnedFlag_[p]) continue;
      double sp = body_->masses[p] * ih2;
      for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
        sp += clusters_[memCluster_[m]].kNon * memWeight_[m] * fitMass_[p];
      sdiag[p] = sp;
    }
  });
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  std::vector<CoarseRow> t(nc); // t_e and g_e over the clusters that share a free member with e
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nc, 4), [&](const auto& r) {
    for (std::size_t e = r.begin(); e != r.end(); ++e) {
      const Cluster& ce = clusters_[e];
      gatherRow(nc, [&](auto&& add) {
        for (std::size_t k = 0; k < ce.particles.size(); ++k) {
          const std::uint32_t p = ce.particles[k];
          if (pinnedFlag_[p]) continue;
          const Eigen::Vector3d q = ce.q[k] - ce.qBar;
          for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
            const double v = ce.wm[k] * memWeight_[m];
            const Eigen::Vector3d a =
                cellGradients_ ? Eigen::Vector3d(memWeight_[m] * ce.grad[k]) : Eigen::Vector3d(ce.aqqInv * (v * q));
            add(memCluster_[m], v, Eigen::Vector3d(v * q), a);
          }
        }
      }, t[e]);
    }
  });
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> inv(nc); // (e, index in t[e])
  for (std::size_t e = 0; e < nc; ++e)
    for (std::size_t k = 0; k < t[e].size(); ++k)
      inv[t[e][k].col].emplace_back(static_cast<std::uint32_t>(e), static_cast<std::uint32_t>(k));
  std::vector<CoarseRow> rows(nc);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nc, 4), [&](const auto& r) {
    for (std::size_t c = r.begin(); c != r.end(); ++c) {
      const Cluster& cc = clusters_[c];
      gatherRow(nc, [&](auto&& add) {
        for (std::size_t k = 0; k < cc.particles.size(); ++k) {
          const std::uint32_t p = cc.particles[k];
          if (pinnedFlag_[p]) continue;
          const double wc = cc.wm[k] / fitMass_[p];
          for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m)
            add(memCluster_[m], wc * memWeight_[m] * sdiag[p], zero, zero);
        }
        for (const auto& [e, at] : inv[c]) {
          const Cluster& ce = clusters_[e];
          if (!(ce.massW > 0.0)) continue;
          const CoarseEntry& ec = t[e][at];
          const Eigen::Vector3d gi = ce.aqqInv * ec.g;
          for (const CoarseEntry& ed : t[e])
            add(ed.col, -ce.kNon * (ec.t * ed.t / ce.massW + gi.dot(ed.g)) + ce.kAff * ec.a.dot(ed.a), zero, zero);
        }
      }, rows[c]);
    }
  });
  std::vector<Eigen::Triplet<double>> entries;
  for (std::size_t c = 0; c < nc; ++c) {
    bool diagonal = false;
    for (const CoarseEntry& en : rows[c]) {
      if (en.col == c) {
        diagonal = en.t > 0.0;
        if (!diagonal) continue;
      }
      entries.emplace_back(static_cast<int>(c), static_cast<int>(en.col), en.t);
    }
    if (!diagonal) entries.emplace_back(static_cast<int>(c), static_cast<int>(c), 1.0); // no free member
  }
  Eigen::SparseMatrix<double> a(static_cast<Eigen::Index>(nc), static_cast<Eigen::Index>(nc));
  a.setFromTriplets(entries.begin(), entries.end());
  co.ldlt.compute(a);
  co.ok = co.ldlt.info() == Eigen::Success;
  co.h = h;
  co.rhs.resize(static_cast<Eigen::Index>(nc));
}

double Solver::precondition() {
  // pre = D^-1 r + Phi A_H^-1 Phi^T r; returns r . pre.
  const std::size_t np = x_.size();
  const bool coarse = coarse_ && coarse_->ok;
  Eigen::VectorXd y;
  if (coarse) {
    Coarse& co = *coarse_;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
      for (std::size_t c = r.begin(); c != r.end(); ++c) {
        const Cluster& cl = clusters_[c];
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (std::size_t k = 0; k < cl.particles.size(); ++k)
          sum += (cl.wm[k] / fitMass_[cl.particles[k]]) * res_[cl.particles[k]];
        clusterMean_[c] = sum; // reused as the coarse right-hand side
      }
    });
    y.resize(static_cast<Eigen::Index>(3 * clusters_.size()));
    for (int axis = 0; axis < 3; ++axis) {
      for (std::size_t c = 0; c < clusters_.size(); ++c) co.rhs[static_cast<Eigen::Index>(c)] = clusterMean_[c][axis];
      y.segment(static_cast<Eigen::Index>(axis * clusters_.size()), static_cast<Eigen::Index>(clusters_.size())) =
          co.ldlt.solve(co.rhs);
    }
  }
  const std::size_t nc = clusters_.size();
  return blockReduce<double>(
      np, 4096,
      [&](std::size_t b, std::size_t e) {
        double s = 0.0;
        for (std::size_t p = b; p < e; ++p) {
          if (pinnedFlag_[p]) {
            pre_[p].setZero();
            continue;
          }
          Eigen::Vector3d z = res_[p] / diag_[p];
          if (coarse)
            for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
              const std::size_t c = memCluster_[m];
              z += memWeight_[m] * Eigen::Vector3d(y[static_cast<Eigen::Index>(c)],
                                                   y[static_cast<Eigen::Index>(nc + c)],
                                                   y[static_cast<Eigen::Index>(2 * nc + c)]);
            }
          pre_[p] = z;
          s += res_[p].dot(z);
        }
        return s;
      },
      [](double u, double w) { return u + w; });
}

std::pair<double, double> Solver::solveGlobal(double h) {
  // Preconditioned conjugate gradients on A x = b with the local step's goals fixed (the
  // global step of projective dynamics), from the current x, Jacobi preconditioned. A does
  // not change within a step and needs no factorisation, so cuts cost nothing here.
  const std::size_t np = x_.size();
  for (auto* v : {&res_, &dir_, &adir_, &pre_}) v->resize(np);
  diag_.resize(np);
  clusterMean_.resize(clusters_.size());
  if (!coarse_ || !coarse_->ok || coarse_->h != h || coarseStale_) {
    buildCoarse(h);
    coarseStale_ = false;
  }
  residual(h);
  double rz = precondition();
  dir_ = pre_;
  const double rz0 = rz;
  for (int it = 0; it < options_.cgIterations && rz > 0.0; ++it) {
    applyMatrix(dir_, adir_, h);
    const double pap = dot(dir_, adir_);
    if (!(pap > 0.0) || !std::isfinite(pap)) break;
    const double alpha = rz / pap;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) {
        x_[p] += alpha * dir_[p];
        res_[p] -= alpha * adir_[p];
      }
    });
    const double next = precondition();
    if (next <= options_.tolerance * options_.tolerance * rz0) {
      rz = next;
      break;
    }
    const double beta = next / rz;
    rz = next;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) dir_[p] = pre_[p] + beta * dir_[p];
    });
  }
  return {rz0, std::max(rz, 0.0)};
}

void Solver::damp(double h) {
  bool any = false;
  for (const auto& m : materials_) any = any || m.viscosity > 0.0;
  if (!any) return;
  // Kelvin-Voigt viscosity: the viscous stress 2 eta (strain rate) beside the elastic 2 mu
  // (strain) gives each cluster a damping rate k_mu eta / mu (1/s) on its non-rigid velocity,
  // applied implicitly over the step (v_rigid + (v - v_rigid) / (1 + rate h)).
  // Rigid velocity of each cluster: linear and angular momentum about its centre.
  poses_.resize(clusters_.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, clusters_.size(), 4), [&](const auto& r) {
    for (std::size_t ci = r.begin(); ci != r.end(); ++ci) {
      Cluster& c = clusters_[ci];
      const std::size_t n = c.particles.size();
      if (n == 0 || !(c.mass > 0.0) || !c.xc.allFinite() || !(c.kNon > 0.0)) {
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
      const Material& mat = materials_[c.tissue];
      const double rate = c.kNon * mat.viscosity / mat.shearModulus();
      pose.damp = c.dampOk ? 1.0 - 1.0 / (1.0 + rate * h) : 0.0;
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
    // Implicit Euler: x minimises |x - y|_M^2 / (2 h^2) + E(x) with y = x + h v + h^2 g the
    // inertial target, from the guess x + h v; pins move linearly to their targets.
    y_.resize(np);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 4096), [&](const auto& r) {
      for (std::size_t p = r.begin(); p != r.end(); ++p) {
        if (pinnedFlag_[p]) continue;
        // The guess leaves gravity out: a stiff body resists h^2 g almost entirely, and a
        // guess that carries it hands the iterations a large smooth residual to undo.
        x_[p] += h * v_[p];
        y_[p] = x_[p] + (h * h) * g;
      }
    });
    for (std::size_t k = 0; k < pinned_.size(); ++k)
      x_[pinned_[k]] = pinStart_[k] + frac * (pinTarget_[k] - pinStart_[k]);
    std::size_t inverted = 0;
    double first = 0.0, last = 0.0;
    prepareApply();
    std::vector<std::uint32_t> held; // particles the projector holds for this substep
    int rounds = 0;
    auto iterate = [&] {
      const std::size_t before = held.size();
      for (int it = 0; it < options_.iterations; ++it) {
        fitClusters(); // local step: each cluster's goals at the current x
        for (const auto& c : clusters_) inverted += c.inverted ? 1 : 0;
        const auto [r0, r1] = solveGlobal(h);
        if (it == 0 && rounds == 0) first = r0;
        last = r1;
        if (projector_) {
          std::vector<std::uint32_t> touched;
          projector_(x_, frac, touched);
          for (std::uint32_t p : touched)
            if (!pinnedFlag_[p]) {
              pinnedFlag_[p] = 1;
              held.push_back(p);
            }
        }
      }
      ++rounds;
      return held.size() > before;
    };
    // With contacts, the iterations run again from the guess once the contacts are known
    // (held where they touched), so the rest of the body answers them from the first
    // global step on (an active set; at most three rounds).
    std::vector<Eigen::Vector3d> guess;
    if (projector_) guess = x_;
    while (iterate() && rounds < 3) {
      for (std::size_t p = 0; p < np; ++p)
        if (!pinnedFlag_[p]) x_[p] = guess[p];
    }
    for (std::uint32_t p : held)
      pinnedFlag_[p] = 0;
    counters_.residual = std::max(counters_.residual, first > 0.0 ? std::sqrt(last / first) : 0.0);
    counters_.invertedClusters += inverted;
    counters_.clusterFits += clusters_.size() * static_cast<std::size_t>(options_.iterations * rounds);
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
  refreshWeightsIfStale();
  counters_.residual = 0.0;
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
  counters_.maxResidual = std::max(counters_.maxResidual, counters_.residual);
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
  return blockReduce<double>(
      clusters_.size(), 64,
      [&](std::size_t b, std::size_t e) {
        double s = 0.0;
        for (std::size_t ci = b; ci < e; ++ci) {
          const Cluster& c = clusters_[ci];
          if (!c.fitOk) continue;
          double rest = 0.0;
          for (std::size_t k = 0; k < c.particles.size(); ++k) {
            const Eigen::Vector3d d = x_[c.particles[k]] - c.xc, q = c.q[k] - c.qBar;
            rest += c.wm[k] * (d - c.Fls * q).squaredNorm();
          }
          const Material& mat = materials_[c.tissue];
          s += 0.5 * c.kNon * rest + c.volume * (mat.shearModulus() * (c.F - c.rotFp).squaredNorm() +
                                                 1.5 * mat.lameLambda() * (c.F - c.volFp).squaredNorm());
        }
        return s;
      },
      [](double u, double w) { return u + w; });
}

std::vector<Eigen::Vector3d> Solver::pinForces() const { return elasticForces(pinned_); }

std::vector<Eigen::Vector3d> Solver::elasticForces(const std::vector<std::uint32_t>& particles) const {
  std::vector<Eigen::Vector3d> out(particles.size(), Eigen::Vector3d::Zero());
  if (poses_.size() != clusters_.size()) return out;
  for (std::size_t k = 0; k < particles.size(); ++k) {
    const std::uint32_t p = particles[k];
    if (p >= x_.size()) continue;
    for (std::uint32_t m = memRows_.begin(p); m < memRows_.end(p); ++m) {
      const Pose& c = poses_[memCluster_[m]];
      if (c.kAff == 0.0) continue;
      const Eigen::Vector3d q = memQ_[m] - c.qBar;
      const double w = memWeight_[m] * fitMass_[p];
      out[k] -= (w * c.kNon) * (x_[p] - c.xc - c.F * q) + c.kAff * (c.B * memberGradient(m, w, c.aInv * q));
    }
  }
  return out;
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
  // prestrained offsets q = S (r - c), S the cluster's shrink (shrinkOf); F_c S maps the rest offsets. A particle's F blends its clusters' with the partition weights: the gradient at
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
      if (c.particles.empty() || !(c.massW > 0.0)) continue;
      Eigen::Vector3d centre;
      fc[ci] = currentApq(c, centre) * c.aqqInv * c.shrink;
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
