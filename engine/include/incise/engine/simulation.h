// One simulated body: the tissue map, the cutter that edits it and the solver that moves it.
//
// A Simulation owns every datum of the body once. The map holds the topology and the
// physical embedding (particles on vertex orbits, edges, cells: the BodyDef it exposes);
// the cutter edits the map through the map's own operations; the solver reads the map's
// BodyDef and keeps only the dynamic state (positions, velocities, clusters). A step runs, in
// this order:
//   1. cut:      the instruments' cutting edges, sampled from the step's start to its end,
//                sweep quads; the cutter splits and dissociates what they complete;
//   2. topology: the cutter's TopologyChange (remap tables: new particle <- source, new cell
//                <- source, removed cells) goes to the solver, which rebuilds only the
//                clusters and MLS rows that the change touched;
//   3. physics:  one solver step of dt (skipped when the body is rigid);
//   4. collision: only in steps that have obstacles (instruments that push): the tissue is
//                pushed out of them by position projection (contact.h) over the boundary's
//                hierarchy (SurfaceBvh), which is built at the first such step and mended by
//                every topology change after it; then the walls of the cuts are kept from
//                passing into each other (self_contact.h).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/contact.h"
#include "incise/engine/cutter.h"
#include "incise/engine/self_contact.h"
#include "incise/engine/solver.h"
#include "incise/engine/tissue_map.h"

namespace incise::engine {

/// The cutting edge of an instrument at one instant, world mm.
struct EdgePose {
  Eigen::Vector3d heel{0, 0, 0}; ///< mm
  Eigen::Vector3d tip{0, 0, 0};  ///< mm
};

/// One instrument's cutting edge over one step: poses from the step's start to its end, in
/// time order (at least two to sweep anything). Consecutive poses bound one bilinear quad.
struct InstrumentMotion {
  std::vector<EdgePose> poses;
};

/// A group of particles held on a prescribed path: target(p, t) = rest(p) + offset(t), or,
/// for a group that an instrument holds (a grasp), target_i(t) = centre(t) + axes(t) anchor_i:
/// each particle keeps its place in the instrument's moving frame.
struct PinGroup {
  std::vector<std::uint32_t> particles;                 ///< particle ids
  std::function<Eigen::Vector3d(double)> offset;        ///< mm at time t (s); empty: zero
  /// The holder's frame at time t (s); when set, it and `anchors` give the targets.
  std::function<ObstaclePose(double)> frame;
  std::vector<Eigen::Vector3d> anchors;                 ///< per particle, mm in `frame`'s axes
  std::string name;                                     ///< for reports; may be empty
};

/// How a simulation is set up.
struct SimulationOptions {
  CutSettings cut;                        ///< cutter settings
  std::optional<SolverOptions> physics;   ///< none: the tissue is rigid and no solver exists
  /// Cut where the tissue is: the instruments' edges (world mm) are mapped back to rest
  /// coordinates through the tissue's current displacement (RestMapper) before they cut.
  /// Off: they cut in rest coordinates as given (the tissue as it was at rest). No effect
  /// on rigid tissue, whose current and rest positions are the same.
  bool cutWhereTissueIs = false;
  /// In steps with the collision stage, keep the two walls of every cut from passing into
  /// each other (self_contact.h). Off by default: on a long open wound it costs more than the
  /// rest of the collision stage (the pairs of opposite wall triangles within reach).
  bool selfCollision = false;
};

/// What one step did.
struct StepResult {
  CutChange cut;               ///< the cutter's change (counts, ids)
  bool touchedTissue = false;  ///< the blade changed or entered a cell this step
  double cutMs = 0;            ///< time in the cutter
  double topologyMs = 0;       ///< time the solver spent taking the topology change
  double physicsMs = 0;        ///< time in the solver step
  std::string unstable;        ///< non-empty when the solver gave up (UnstableError text)
  /// With cutWhereTissueIs: the largest distance between an edge's end and its rest place
  /// this step (mm), and the tips whose mapping did not settle.
  double restShiftMm = 0;
  std::size_t restUnsettled = 0;
  bool collided = false;       ///< the collision stage ran (the step had obstacles and physics)
  /// What it did: the most particles in contact, paths caught crossing a box and deepest
  /// penetration over the projections of the step (inside the solver's iterations and after
  /// them), the edges and triangles pushed off after them, and the velocity change the
  /// final settling made (impulse; the iterations' share is in the solver's answer).
  ContactResult contact;
  SelfContactResult selfContact; ///< what keeping the cut walls apart did (collision steps)
  double collisionMs = 0;      ///< time in it
  /// With physics: the force each obstacle (in the order given) and each pin group that an
  /// instrument holds (pins() order; zero for groups without a frame, and empty when no
  /// group has one) applied to the tissue over the step, g mm/s^2 (1e-6 N). For the
  /// particles it holds (a box: the candidates left on its surface), the momentum balance
  /// m (v - v_start) / dt - m g - (the tissue's elastic force on them).
  std::vector<Eigen::Vector3d> obstacleForces;
  std::vector<Eigen::Vector3d> pinForces;
};

class Simulation {
public:
  /// Takes the map; builds the cutter and, when options.physics is set, the solver.
  /// @throws InputError on invalid solver options or body
  Simulation(TissueMap map, const SimulationOptions& options);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  /// Holds particle groups on their paths (replaces earlier pins). Particles that a later cut
  /// splits off a pinned one stay pinned, on the same group's path (with its source's anchor
  /// in a held group). A particle in two groups belongs to the first. No-op without physics.
  /// @throws InputError when the groups hold every particle, name one out of range, or a
  ///         group with a frame has not one anchor per particle
  void setPins(std::vector<PinGroup> groups);

  /// Advances by one step of the solver's dt, ending at time @p endTime (s): the instruments'
  /// motions over the step sweep quads (heel_k, tip_k, tip_k+1, heel_k+1, two triangles
  /// each), then cut, topology change and physics as above. With cutWhereTissueIs each edge
  /// is first taken to rest coordinates: its tip mapped back through the tissue's current
  /// displacement, the edge turned back by the tissue's rotation there, so the quads follow
  /// the tissue's current place. A quad that sweeps no area in the world (a plunge along the
  /// edge) is left out.
  /// @p obstacles (world mm, posed at the step's start and end) push the tissue after the
  /// physics; none: no collision stage.
  StepResult step(double endTime, const std::vector<InstrumentMotion>& instruments,
                  const std::vector<Obstacle>& obstacles = {});
  /// The same step from swept triangles already built by the caller (rest coordinates, mm).
  StepResult step(double endTime, const std::vector<SweptTriangle>& swept,
                  const std::vector<Obstacle>& obstacles = {});

  /// Removes cells (excision) and hands the change to the solver (pins follow as in step).
  CutChange excise(const std::vector<std::uint32_t>& cells);

  const TissueMap& map() const;
  const Cutter& cutter() const;
  /// Null when the tissue is rigid.
  const Solver* solver() const;
  /// Current particle positions: the solver's, or the rest positions when rigid. mm.
  const std::vector<Eigen::Vector3d>& positions() const;
  /// The pin groups, each with the particles split off its pinned ones appended.
  const std::vector<PinGroup>& pins() const;
  /// Time at the end of the last step, s.
  double time() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace incise::engine
