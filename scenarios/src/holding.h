// What the instruments that touch the tissue do besides cutting: forceps that grasp (the
// tissue between their jaws held in the instrument's moving frame) and the force each such
// instrument applies, per step, for the report.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/simulation.h"
#include "incise/scenarios/report.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

/// The pose at time @p t of a box in @p ins's blade-local frame: [lo, hi] along the blade's
/// direction and across it, centred on the blade's plane.
engine::ObstaclePose instrumentBoxPose(const Instrument& ins, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                       double t);
/// That box's half extents: half of [lo, hi] along the blade and across it, half @p depthMm
/// along its normal.
Eigen::Vector3d instrumentBoxHalfExtents(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, double depthMm);

/// Closes and opens the forceps' jaws as the run reaches their times, and keeps each touching
/// instrument's force for the report.
class Holding {
public:
  /// @param[in] sc  the scenario (kept by reference: it must outlive this object)
  explicit Holding(const Scenario& sc);

  /// Before the step [ta, tb] (physics only): jaws whose close_s falls before tb close on the
  /// particles between them now, jaws whose open_s does open. Warns when jaws close on nothing.
  void beforeStep(engine::Simulation& sim, double ta, double tb, RunReport& report);
  /// After it: each instrument's force (its contact body's, in instrumentObstacles' order,
  /// and its grasp's) at tb.
  void afterStep(const engine::Simulation& sim, const engine::StepResult& step, double tb);
  /// The report's sections, one per instrument with a contact body or a grasp.
  std::vector<InstrumentForceSection> sections() const;

private:
  struct Held {
    std::size_t instrument = 0;
    std::optional<std::size_t> obstacle; ///< index among the step's obstacles
    bool grasping = false;
    InstrumentForceSection section;
  };
  const Scenario& sc_;
  std::vector<Held> held_;
};

} // namespace incise::scenarios
