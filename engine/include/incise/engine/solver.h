// Elastoplastic solver: clustered shape matching as the local step of projective dynamics
// (implicit Euler), with plasticity (Jones 2016), reclustering (Falkenstein 2017) and strain
// from the cluster fits, over the flat BodyDef arrays. Materials are physical (Young's
// modulus, Poisson ratio, density, Kelvin-Voigt viscosity), so the answer converges to the
// continuum one as dt, cells and clusters are refined, and does not depend on the iterations
// once they converge.
//
// The energy of cluster c is E_c = (k_mu / 2) sum W |x - x_c - R Fp q|^2
//                                 + (k_lambda / 2) sum W |x - x_c - P Fp q|^2
// over its members, W = (partition weight) (mass), x_c the W-weighted centre, q the rest
// offset (prestrained), R and P the nearest rotation and nearest volume-preserving map to the
// elastic part Fe = F Fp^-1 of the cluster's affine fit F = A_pq A_qq^-1. With A_qq's mean
// eigenvalue a and the cluster's share V of the volume, k_mu = 2 mu V / a and
// k_lambda = 3 lambda V / a make E_c the linear elastic energy mu |E|^2 + lambda (tr E)^2 / 2
// times V under a uniform small strain E (mu, lambda the Lame parameters).
//
// One substep of length h = dt / substeps:
//   y = x + h v + h^2 g, x = y                             (inertial target and first guess)
//   repeat `iterations` times:
//     local:  fit every cluster at x, its goals fixed
//     global: cgIterations of Jacobi-preconditioned conjugate gradients on
//             (M / h^2 + K) x = M y / h^2 + (goal pulls), K = sum_c k_c L_c^T W_c L_c
//   v = (x - x_old) / h
//   plasticity per cluster (only when some tissue is plastic): Material::creep is a rate in
//   1/s, so the substep flows creep * h of the strain beyond the yield
// once per step, after the last substep: viscosity damps each cluster's non-rigid velocity
// (rate k_mu eta / mu, applied implicitly). A cluster whose cond(Fp) exceeds its tissue's
// Material::reclusterCondition is replaced.
// Pinned particles follow their targets (linearly over the substeps): boundary conditions of
// the energy. Clusters are single-tissue. Partition weights are uniform (1 / number of the
// particle's clusters), scaled by each cluster's fade while a reclustering fades one cluster
// out and its replacement in.
//
// Determinism: every parallel loop writes only its own cluster's or particle's data and sums
// in a fixed order (per-particle sums in cluster order, reductions in fixed blocks), so the
// state is bit-identical for any thread count.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/engine/clusters.h"
#include "incise/engine/mls.h"
#include "incise/engine/row_slots.h"
#include "incise/engine/topology_change.h"

namespace incise::engine {

/// What the last applyTopologyChange did to the clusters.
struct TopologyStats {
  std::size_t clustersTouched = 0; ///< clusters holding a changed or removed cell
  std::size_t clustersSplit = 0;   ///< of those, clusters that fell apart into pieces
  std::size_t piecesMerged = 0;    ///< pieces too small or degenerate, merged into a neighbour
  std::size_t piecesDropped = 0;   ///< such pieces with no neighbour cluster, dropped
  std::size_t looseParticles = 0;  ///< particles now in no cluster (gravity only)
};

/// Numerical trouble, counted (cumulative since construction unless stated).
struct StabilityCounters {
  std::size_t nanCount = 0;           ///< particles found non-finite and reset to their last good position
  std::size_t invertedClusters = 0;   ///< cluster fits with det F < 0 (reflection fixed), summed over passes
  std::size_t clusterFits = 0;        ///< cluster fits done, summed over passes (the share's denominator)
  std::size_t degenerateClusters = 0; ///< clusters/pieces that could not define a rotation (merged, dropped or fitted by pseudo-inverse)
  std::size_t pseudoInverseClamps = 0;///< eigenvalues clamped in cluster A_qq and MLS moment pseudo-inverses
  std::size_t speedLimitHits = 0;     ///< particle substeps whose speed was clamped to the limit
  std::size_t particleSubsteps = 0;   ///< particle substeps done (the speed-limit share's denominator)
  std::size_t stepsRerun = 0;         ///< steps re-run with half dt after too many NaNs
  std::size_t reclusterings = 0;      ///< clusters replaced by reclustering
  double maxSpeed = 0.0;              ///< largest particle speed seen at the end of a step, mm/s
  double kineticEnergy = 0.0;         ///< at the end of the last step, g mm^2/s^2 (1e-9 J)
  /// Elastic energy at the end of the last step, g mm^2/s^2 (1e-9 J): the sum of the
  /// clusters' energies E_c against the step's last fit.
  double elasticEnergy = 0.0;
  /// How far the last step's iterations left the implicit step from converged: the force
  /// imbalance after the last iteration relative to before the first (the worst substep;
  /// preconditioned norm). 0 is converged, 1 no progress.
  double residual = 0.0;
  double maxResidual = 0.0;           ///< the largest residual of any step so far
  double energyDrift = 0.0;           ///< (kinetic + gravitational + elastic) now minus at construction, g mm^2/s^2; pins and cuts do work
  bool plasticStageRan = false;       ///< whether the last step ran the plasticity stage
};

/// Solver settings. Units: mm, s, g.
struct SolverOptions {
  double dt = 1.0 / 60.0;                            ///< step length, s (> 0)
  int substeps = 1;                                  ///< substeps per step (>= 1)
  int iterations = 3;                                ///< local-global iterations per substep (>= 1)
  int cgIterations = 4;                              ///< conjugate-gradient iterations per global step (>= 1)
  double tolerance = 0.0;                            ///< relative residual that ends a global step early, [0, 1); 0: all cgIterations
  Eigen::Vector3d gravity{0.0, 0.0, -9810.0};        ///< mm/s^2
  ClusterOptions clusters;                           ///< cluster seeding
  MlsOptions mls;                                    ///< MLS strain settings
  double aqqClampRatio = 1e-8;                       ///< relative eigenvalue clamp of A_qq's pseudo-inverse
  double speedLimit = 0.0;                           ///< mm/s; 0: the larger of the body's bounding-box diagonal per substep and 2e4 mm/s
  double nanRerunFraction = 0.01;                    ///< more NaN particles than this fraction (or than 16) re-runs the step with half dt
  int reclusterFadeSteps = 30;                       ///< steps over which the old cluster fades out and the new one in (>= 1)
  /// How applyTopologyChange updates the cell graph, MLS rows and memberships: only what the
  /// change touched (true), or rebuilt over the whole body (false; the reference the
  /// incremental update is tested against). Both give the same clusters and state.
  bool incrementalTopology = true;
  /// Per cell of the body at construction, the direction across the tissue's outer surface
  /// there (any length; zero where it is not known, for example the gradient of the volume's
  /// values). Each cluster takes the mean over its cells, and keeps it through cuts. Needed by
  /// Material::prestrainAlongSurface; empty otherwise.
  std::vector<Eigen::Vector3d> cellSurfaceNormals;
};

/// Clustered shape matching solver for one body. Construction validates the body and options
/// (InputError with the field and the fix); step() advances by options.dt.
///
/// The solver reads the body through a pointer and does not own it: the BodyDef (usually
/// TissueMap::body()) must outlive the solver, and whoever edits it in place hands the edit
/// over with applyTopologyChange before the next step. Materials are copied (setMaterial
/// changes the solver's copy only).
class Solver {
public:
  /// Validates `body` (sizes, masses > 0, ids in range, materials in range) and `options`,
  /// seeds clusters and precomputes rest data. Positions start at the rest positions.
  /// @param[in] body    the body; kept by reference, it must outlive the solver
  /// @throws InputError on any invalid value
  Solver(const BodyDef& body, const SolverOptions& options = SolverOptions{});
  /// A temporary body would dangle: keep the body in a variable that outlives the solver.
  Solver(const BodyDef&& body, const SolverOptions& options = SolverOptions{}) = delete;
  ~Solver();
  Solver(const Solver&) = delete;
  Solver& operator=(const Solver&) = delete;

  /// Advances one step of options.dt. A particle that goes NaN is reset to its last good
  /// position (counted); if more than nanRerunFraction of them do, the step is re-run from
  /// its start with half the substep length; if that fails too, throws UnstableError naming
  /// the step, the cluster and the reason.
  void step();

  /// Pins particles (replaces the previous set). Their targets start at their current
  /// positions. An empty list unpins all and adds a warning; pinning every particle throws
  /// InputError; an id out of range throws InputError.
  void setPinned(const std::vector<std::uint32_t>& particles);
  /// Targets for the pinned particles at the end of the next step (same order as setPinned),
  /// mm. The pins move linearly over the substeps. @throws InputError on size mismatch or NaN.
  void setPinnedTargets(const std::vector<Eigen::Vector3d>& targets);
  /// A callback called at the start of every step with the time at the step's end (s) and the
  /// targets to fill (pre-filled with the current targets, same order as setPinned).
  using PinCallback = std::function<void(double endTime, std::vector<Eigen::Vector3d>& ioTargets)>;
  void setPinCallback(PinCallback callback);
  /// A projection called after every global step of every substep with the positions and
  /// the fraction of the step reached (0, 1]: it moves particles out of obstacles and names
  /// them in @p held. Held particles keep their place, like pins, for the rest of the
  /// substep's iterations (static friction); when a round of iterations found new ones, the
  /// iterations start again from the substep's guess with them held (at most three rounds),
  /// so the whole body answers the contacts from the first global step on. They are free
  /// again at the next substep. Empty: none.
  using Projector = std::function<void(std::vector<Eigen::Vector3d>& x, double fraction,
                                       std::vector<std::uint32_t>& held)>;
  void setProjector(Projector projector) { projector_ = std::move(projector); }

  /// Replaces the material of one tissue mid-run (validated like the body's). A prestrain
  /// change rebuilds the rest offsets of that tissue's clusters.
  void setMaterial(std::size_t tissue, const Material& material);

  /// Overwrites positions and velocities (mm, mm/s; one per particle), e.g. to start from a
  /// deformed shape. Non-finite values are caught by the NaN guard of the next step.
  void setState(const std::vector<Eigen::Vector3d>& positions,
                const std::vector<Eigen::Vector3d>& velocities);

  /// Takes a cut or excision that edited the solver's body in place; `change` says what
  /// changed (see TopologyChange). New particles copy their source's state and pin. Only
  /// clusters touching changed or removed cells are rebuilt: each splits into its connected
  /// pieces; pieces with fewer than 4 particles or coplanar/collinear ones are merged into a
  /// neighbour cluster or dropped. With options.incrementalTopology the cell graph, the MLS
  /// rows and the memberships are updated only where the change reached.
  /// @throws InputError when the body is inconsistent with `change`
  void applyTopologyChange(const TopologyChange& change);

  /// Starts replacing cluster `cluster` now (finishing a fade in progress first); for tests
  /// and benchmarks. Reclustering normally starts by itself when cond(Fp) exceeds the
  /// tissue's Material::reclusterCondition.
  void forceRecluster(std::size_t cluster);

  // --- accessors ---------------------------------------------------------------------
  const std::vector<Eigen::Vector3d>& positions() const { return x_; }   ///< mm
  const std::vector<Eigen::Vector3d>& velocities() const { return v_; }  ///< mm/s
  const BodyDef& body() const { return *body_; }
  /// The solver's materials (the body's, as changed by setMaterial).
  const std::vector<Material>& materials() const { return materials_; }
  /// Pinned particles in the order their targets are given (setPinned's list, then the
  /// particles that topology changes split off pinned ones, in the order they appeared).
  const std::vector<std::uint32_t>& pinnedParticles() const { return pinned_; }
  /// The cell adjacency in use (for tests).
  const CellGraph& cellGraph() const { return graph_; }
  /// Per-particle cluster memberships, particle-major and compact (for tests): clusters of
  /// particle p are clusters[offsets[p] .. offsets[p+1]), sorted, with their weights.
  struct MembershipTable {
    std::vector<std::uint32_t> offsets, clusters;
    std::vector<double> weights;
  };
  MembershipTable memberships() const;
  /// Number of clusters that hold particle @p p (0: a loose particle).
  std::size_t membershipCount(std::size_t p) const { return memRows_.size(p); }
  /// Green strain magnitude |E|_F, E = (F^T F - I) / 2, per particle, against the body's
  /// rest shape, with F from deformationGradients (computed on call, parallel).
  std::vector<double> strain() const;
  /// Deformation gradient per particle against the body's rest shape (computed on call): the
  /// partition-weighted blend of its clusters' affine fits of the current positions (a rigid
  /// motion gives the rotation, a uniform stretch the stretch, a prestrained body held at its
  /// rest shape the identity); the MLS gradient for particles in no cluster.
  std::vector<Eigen::Matrix3d> deformationGradients() const;
  const StabilityCounters& counters() const { return counters_; }
  /// The elastic force the body exerts on each pinned particle (pinnedParticles() order) at
  /// the current positions, with the last fit's goals: g mm/s^2 (1e-6 N). The pins' reaction
  /// on the body is its negative; a pinned face's sum is what a load cell on it would read.
  std::vector<Eigen::Vector3d> pinForces() const;
  /// The same for any particles (in the order given; zero for an id out of range).
  std::vector<Eigen::Vector3d> elasticForces(const std::vector<std::uint32_t>& particles) const;
  const TopologyStats& lastTopologyStats() const { return topoStats_; }
  /// Warnings collected so far (pins that pin nothing, clusters dropped at construction...).
  const std::vector<std::string>& warnings() const { return warnings_; }
  std::size_t clusterCount() const { return clusters_.size(); }
  /// Cells of cluster c, sorted.
  const std::vector<std::uint32_t>& clusterCells(std::size_t c) const { return clusters_[c].cells; }
  /// Particles of cluster c, sorted.
  const std::vector<std::uint32_t>& clusterParticles(std::size_t c) const { return clusters_[c].particles; }
  /// Plastic deformation of cluster c.
  const Eigen::Matrix3d& clusterPlastic(std::size_t c) const { return clusters_[c].Fp; }
  /// Total particle-cluster memberships (the work per solver pass).
  std::size_t membershipCount() const;
  /// Passes over the memberships per step: per substep and iteration, a fit and a residual
  /// pass and two per conjugate-gradient iteration, plus a cluster and a particle pass for
  /// damping once per step: substeps * iterations * (2 + 2 cgIterations) + 2.
  std::size_t passesPerStep() const;
  /// The cluster radius in use, mm.
  double clusterRadius() const { return radius_; }
  /// The speed limit in use, mm/s.
  double speedLimit() const { return speedLimit_; }
  double time() const { return time_; }             ///< s
  std::size_t stepIndex() const { return stepIndex_; }
  const SolverOptions& options() const { return options_; }
  /// FNV-1a hash of positions, velocities and cluster plastic states (bitwise), for
  /// determinism checks.
  std::uint64_t stateHash() const;

private:
  struct Cluster {
    std::vector<std::uint32_t> cells;      // sorted
    std::vector<std::uint32_t> particles;  // sorted
    std::vector<Eigen::Vector3d> q;        // rest offsets from the centre, prestrained
    std::vector<Eigen::Vector3d> restPos;  // rest (or embedded) position per member, mm
    std::uint32_t seedCell = 0;
    std::uint8_t tissue = 0;
    Eigen::Vector3d surfaceNormal = Eigen::Vector3d::Zero(); // unit, or zero where unknown
    Eigen::Matrix3d shrink = Eigen::Matrix3d::Identity();    // rest offsets q = shrink (r - c)
    double mass = 0.0;
    Eigen::Vector3d restCentre = Eigen::Vector3d::Zero();
    std::vector<double> wm;                // W per member: partition weight times fit mass
    double massW = 0.0;                    // sum of W
    Eigen::Vector3d qBar = Eigen::Vector3d::Zero(); // W-weighted mean of q
    double kNon = 0.0;                     // stiffness of the non-affine motion per unit W, 1/s^2
    double kAff = 0.0;                     // 2 V (mu + 1.5 lambda), g mm^2/s^2
    double volShare = 0.0;                 // 1.5 lambda / (mu + 1.5 lambda): P's share of the goal map
    double volume = 0.0;                   // the cluster's share of the body's volume, mm^3
    Eigen::Matrix3d aqqInv = Eigen::Matrix3d::Identity(); // of sum W (q - qBar)(q - qBar)^T
    // Gradient weights per member: the cluster's deformation gradient is sum_k x_k grad_k^T,
    // the volume-weighted mean of its cells' own gradients in small clusters (empty where the
    // clusters keep the least-squares fit; see cellConsistentGradients).
    std::vector<Eigen::Vector3d> grad;
    Eigen::Matrix3d Fp = Eigen::Matrix3d::Identity();
    Eigen::Matrix3d FpInv = Eigen::Matrix3d::Identity();
    double hardening = 0.0;
    double condFp = 1.0;
    double fade = 1.0;      // weight factor while reclustering
    bool degenerate = false;
    // results of the last pass
    Eigen::Matrix3d T = Eigen::Matrix3d::Identity(); // the goal map: (k_mu R + k_lambda P) Fp / k
    Eigen::Matrix3d rotFp = Eigen::Matrix3d::Identity(), volFp = Eigen::Matrix3d::Identity();
    Eigen::Vector3d xc = Eigen::Vector3d::Zero();
    Eigen::Matrix3d F = Eigen::Matrix3d::Identity();   // sum_k x_k grad_k^T: the strain's fit
    Eigen::Matrix3d Fls = Eigen::Matrix3d::Identity(); // least-squares affine fit (non-affine term)
    Eigen::Vector3d sigma = Eigen::Vector3d::Ones(); // singular values of Fe, sign-fixed
    Eigen::Matrix3d V = Eigen::Matrix3d::Identity();
    Eigen::Vector3d vc = Eigen::Vector3d::Zero();
    Eigen::Vector3d omega = Eigen::Vector3d::Zero();
    Eigen::Vector3d dampCentre = Eigen::Vector3d::Zero();
    bool fitOk = false, inverted = false, dampOk = false;
  };
  // Compact per-cluster results read by the particle passes (kept apart from Cluster so the
  // gathers touch a small, cache-resident array).
  struct Pose {
    Eigen::Matrix3d F = Eigen::Matrix3d::Identity();    // the least-squares affine fit
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();        // F_grad - T: the affine term's pull
    Eigen::Matrix3d aInv = Eigen::Matrix3d::Identity(); // A_qq^-1
    Eigen::Vector3d xc = Eigen::Vector3d::Zero(), qBar = Eigen::Vector3d::Zero();
    double kNon = 0.0, kAff = 0.0; // the cluster's; 0 when the fit failed
    double invMassW = 0.0;         // 1 / sum of W
    Eigen::Vector3d vc = Eigen::Vector3d::Zero(), omega = Eigen::Vector3d::Zero();
    Eigen::Vector3d dampCentre = Eigen::Vector3d::Zero();
    double damp = 0.0;  // damping fraction this substep, 0 when not available
  };
  using RestLookup = std::function<Eigen::Vector3d(std::uint32_t)>;

  void validateBody(const BodyDef& body) const;
  void buildClustersFromLayout(const ClusterLayout& layout);
  // outClamps: where to count A_qq clamps (null: the counters), for parallel callers.
  void finishCluster(Cluster& c, const RestLookup& restOf, std::size_t* outClamps = nullptr);
  Eigen::Vector3d meanSurfaceNormal(const std::vector<std::uint32_t>& cells) const;
  Eigen::Matrix3d shrinkOf(const Cluster& c) const;
  /// Membership m's gradient weight: its cluster's grad entry, or (least-squares fit) its
  /// W A_qq^-1 q, given as w and aq.
  Eigen::Vector3d memberGradient(std::uint32_t m, double w, const Eigen::Vector3d& aq) const {
    return cellGradients_ ? clusters_[memCluster_[m]].grad[memLocal_[m]] : Eigen::Vector3d(w * aq);
  }
  /// Fills c.grad (from the cells' own gradients where cellGradients_); returns the
  /// cluster's share of its cells' volume.
  double cellConsistentGradients(Cluster& c) const;
  // The part of finishCluster that depends on fit masses (same members, same rest shape).
  void refreshClusterMasses(Cluster& c, std::size_t* outClamps);
  /// Mass, centre, A_qq and stiffness of @p c from its member weights c.wm; returns the
  /// eigenvalues clamped in A_qq's pseudo-inverse.
  int refreshClusterWeights(Cluster& c) const;
  /// Brings every cluster's member weights up to date with the memberships when they changed.
  void refreshWeightsIfStale();
  double fitMassOf(double mass) const { return std::max(mass, massFloor_); }
  // Merges each degenerate candidate into a neighbour (or drops it) and flags it in
  // outRemoved; compactClusters then removes the flagged ones. ownerOf(p): the lowest-index
  // non-degenerate cluster holding p (null: scan every cluster).
  std::size_t mergeOrDropDegenerate(const std::vector<std::uint8_t>& candidate,
                                    std::vector<std::uint8_t>& outRemoved, std::size_t* outDropped,
                                    const std::function<std::uint32_t(std::uint32_t)>* ownerOf = nullptr,
                                    std::vector<std::uint8_t>* outRefinished = nullptr);
  void rebuildMemberships();
  /// Sizes the membership arrays to memRows_'s extent.
  void resizeMemberships();
  /// Rewrites the memberships back to back when moved rows left too many gaps.
  void compactMembershipsIfWasteful();
  /// Gives the membership arrays room to grow (a cut step then does not reallocate them).
  void reserveMembershipRoom();
  void patchMemberships(std::int64_t removed, bool appended,
                        const std::vector<std::uint32_t>& renormalise);
  void normaliseParticle(std::size_t p);
  void renormaliseWeights(const std::vector<std::uint32_t>& particles);
  bool runSubsteps(int substeps, double h, std::string* outReason);
  /// A_pq = sum m (x - x_c) q^T of cluster @p c (non-empty, mass > 0) at the current
  /// positions, with its mass centre x_c in @p outCentre.
  Eigen::Matrix3d currentApq(const Cluster& c, Eigen::Vector3d& outCentre) const;
  void fitClusters();
  /// Residual of the global step at the current x into res_, its diagonal into diag_.
  void residual(double h);
  /// Fills memS_, memZ_ (and memZg_) from the memberships and the clusters' rest shapes.
  void prepareApply();
  /// out = A u for the free particles (0 on pinned ones); needs prepareApply since the last
  /// change of memberships or clusters.
  void applyMatrix(const std::vector<Eigen::Vector3d>& u, std::vector<Eigen::Vector3d>& out, double h);
  /// One global step; returns the preconditioned squared residual before and after.
  std::pair<double, double> solveGlobal(double h);
  struct Coarse;
  /// The coarse level of the global step's preconditioner, for substep length @p h.
  void buildCoarse(double h);
  /// pre_ = preconditioned res_ (zero on pinned particles); returns res_ . pre_.
  double precondition();
  double dot(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) const;
  void damp(double h);
  /// Plastic flow of every plastic cluster over a substep of length @p h (s).
  void plasticity(double h);
  void advanceReclustering();
  void finishRecluster();
  void startRecluster(std::size_t c);
  double potentialEnergy() const;
  double kineticEnergy() const;
  /// StabilityCounters::elasticEnergy of the current positions against the last fit's goals.
  double elasticEnergy() const;
  void computeDerived();

  void countNewMlsClamps(const std::vector<std::uint32_t>* rows);
  // applyTopologyChange's parts, in order (solver_topology.cpp)
  struct ChangeIndex;
  struct ClusterPass;
  void checkChange(const TopologyChange& change, ChangeIndex& out);
  void copyNewParticles(const TopologyChange& change);
  void updateFitMassesAfter(const TopologyChange& change);
  void updateNeighbourhoods(const TopologyChange& change);
  void rebuildTouchedClusters(const TopologyChange& change, const ChangeIndex& index,
                              ClusterPass& pass);
  std::vector<std::uint32_t> cellsAfterChange(const Cluster& c, const ChangeIndex& index, bool* outTouched) const;
  void refinishKeepingRest(Cluster& c, std::size_t* ioClamps);
  Cluster pieceOf(const Cluster& c, const std::vector<std::uint32_t>& piece, const TopologyChange& change,
                  const ChangeIndex& index, bool whole, std::size_t* ioClamps);
  void settleClusters(const ChangeIndex& index, ClusterPass& pass);
  struct MembershipPatch;
  void patchMembershipsAfterTopology(MembershipPatch& patch);
  std::vector<std::uint32_t> compactClusters(const std::vector<std::uint8_t>& remove, bool keepOrder);

  const BodyDef* body_;              // not owned; outlives the solver
  std::vector<Material> materials_;  // the solver's copy (setMaterial)
  SolverOptions options_;
  CellGraph graph_;
  ParticleCells particleCells_;      // particle -> cells, kept with graph_
  std::vector<std::uint8_t> mlsClampCounted_; // MLS rows already counted as clamped
  // Whole-body buffers of applyTopologyChange, kept so that a cut step touches no fresh pages.
  struct TopologyScratch {
    std::vector<std::uint8_t> removed, changed, maybe, massChanged;
    std::vector<std::uint32_t> rowOf;
  } scratch_;
  MlsModel mls_;
  std::vector<Cluster> clusters_;
  // particle-major memberships, each row sorted by cluster: entries (cluster, member index)
  // in the parallel arrays below, at the rows memRows_ gives
  RowSlots memRows_;
  std::vector<std::uint32_t> memCluster_;
  std::vector<std::uint32_t> memLocal_;
  std::vector<double> memWeight_;
  std::vector<Eigen::Vector3d> memQ_; // rest offset of each membership, particle-major
  // The global matrix's constant part per membership, for applyMatrix (prepareApply fills it
  // once a substep): s = W k_non, and the vectors that the cluster's fit of u (z) and, with
  // cell gradients, the cluster's gradient of u (zg) multiply.
  std::vector<double> memS_;
  std::vector<Eigen::Vector3d> memZ_, memZg_;
  std::vector<Pose> poses_;

  std::vector<Eigen::Vector3d> x_, v_, xPrev_, lastGood_;
  std::vector<Eigen::Vector3d> savedX_, savedV_; // state at the start of the step, for a re-run
  std::vector<double> fitMass_; // mass in the fits: the mass, at least massFloor_
  std::vector<double> cellFade_; // per cell: the sum of the fades of the clusters that hold it
  double massFloor_ = 0.0;       // a sliver's massless particle still follows its clusters
  // global-step buffers: inertial target, residual, search direction, A times it, the
  // preconditioned residual, the diagonal and the clusters' weighted means
  std::vector<Eigen::Vector3d> y_, res_, dir_, adir_, pre_, clusterMean_;
  std::vector<Eigen::Matrix3d> clusterF_, clusterG_;
  std::vector<double> diag_;
  bool weightsStale_ = true;
  bool coarseStale_ = true;
  std::unique_ptr<Coarse> coarse_;
  std::vector<std::uint8_t> pinnedFlag_;
  std::vector<std::uint32_t> pinned_;
  std::vector<Eigen::Vector3d> pinStart_, pinTarget_;
  PinCallback pinCallback_;
  Projector projector_;

  StabilityCounters counters_;
  TopologyStats topoStats_;
  std::vector<std::string> warnings_;
  double radius_ = 0.0;
  double cellSize_ = 1.0; // characteristicCellSize of the body at construction, mm
  bool cellGradients_ = true; // clusters take their gradient from their cells (see solver.cpp)
  double speedLimit_ = 0.0;
  double energy0_ = 0.0;
  double time_ = 0.0;
  std::size_t stepIndex_ = 0;
  bool anyPlastic_ = false;
  int reclusterOld_ = -1, reclusterNew_ = -1; // clusters fading out / in, -1 when none
};

/// Runs a copy of `body` for `steps` steps with `options` (iterations, substeps as given)
/// and returns every particle's displacement from rest, mm: compare coarse settings against
/// a fine reference.
/// @param[in] body     the body
/// @param[in] options  solver settings
/// @param[in] steps    number of steps
/// @param[in] pinned   particles held at rest (may be empty)
std::vector<Eigen::Vector3d> runDisplacements(const BodyDef& body, const SolverOptions& options,
                                              std::size_t steps,
                                              const std::vector<std::uint32_t>& pinned);

} // namespace incise::engine
