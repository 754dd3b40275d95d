// Plausibility of a solver's state, checked after every step: the safety nets of the solver
// (speed limit, NaN reset) keep every value finite, so a run that went wrong would otherwise
// end with finite garbage. Four checks, each a dimensionless value against a limit:
//   displacement      largest displacement of a particle from its rest position, less the
//                     largest displacement of a pinned particle (pins may carry the tissue
//                     that far), over the rest bounding-box diagonal of the body;
//   inverted_share    inverted cluster fits over all cluster fits, in the step;
//   speed_limit_share particle substeps clamped to the speed limit over all, in the step;
//   energy_gain       total energy (kinetic + gravitational + elastic) above its value when
//                     the check started, over M g d (the energy that lifts the whole body by
//                     its diagonal d; g is at least 9810 mm/s^2 so a run without gravity has
//                     a scale too). Pins that move and cuts do work, so this bounds it.
// Loose particles (in no cluster: gravity only) are left out of the displacement: they fall
// freely by design. A body without pins falls as a whole, so its displacements are taken from
// their mean.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "incise/engine/solver.h"

namespace incise::engine {

/// The checks, in the order they are evaluated.
enum class PlausibilityCheck { Displacement, InvertedShare, SpeedLimitShare, EnergyGain };
constexpr std::size_t kPlausibilityChecks = 4;

/// The check's name in reports: "displacement", "inverted_share", ...
const char* plausibilityCheckName(PlausibilityCheck check);
/// The settings to change when the check fails, as a sentence fragment.
const char* plausibilityCheckFix(PlausibilityCheck check);

/// Limits of the checks (dimensionless, see the file comment). A value above its limit fails
/// the run; one above warnFraction of it warns.
struct PlausibilityLimits {
  double displacement = 0.5;       ///< of the body's diagonal, beyond what the pins moved
  double invertedShare = 0.05;     ///< of the step's cluster fits
  double speedLimitShare = 1e-3;   ///< of the step's particle substeps
  double energyGain = 0.5;         ///< of M g d
  double warnFraction = 0.5;       ///< of each limit: above it, the run warns
};

/// One check's value at one step.
struct PlausibilityValue {
  PlausibilityCheck check = PlausibilityCheck::Displacement;
  double value = 0.0;     ///< dimensionless
  double limit = 0.0;     ///< the limit it is held to
  std::size_t step = 0;   ///< solver step index after which it was measured (1 = first step)
};

/// A failed check, with the message a user reads.
struct PlausibilityFailure {
  PlausibilityValue value;
  std::string message; ///< the step, the check, its value and limit, and what to change
};

/// Checks a solver's state after each step against the limits and keeps each check's peak.
/// Construct it once the pins are set, before the first step.
class PlausibilityMonitor {
public:
  /// @param[in] solver  the solver to watch (its rest shape and masses give the scales)
  /// @param[in] limits  the limits
  /// @throws InputError when a limit is not > 0 or warnFraction is outside (0, 1)
  explicit PlausibilityMonitor(const Solver& solver, const PlausibilityLimits& limits = {});

  /// Measures the state after the solver's latest step and updates the peaks.
  /// @return the first check over its limit, if any
  std::optional<PlausibilityFailure> check(const Solver& solver);

  /// Each check's largest value so far (value 0 at step 0 until measured), in check order.
  const std::array<PlausibilityValue, kPlausibilityChecks>& peaks() const { return peaks_; }
  /// One warning for each check whose peak went above warnFraction of its limit.
  std::vector<std::string> nearMisses() const;
  const PlausibilityLimits& limits() const { return limits_; }

private:
  PlausibilityLimits limits_;
  double diagonal_ = 0.0;     // rest bounding-box diagonal, mm
  double energyScale_ = 0.0;  // M g d, g mm^2/s^2
  double drift0_ = 0.0;       // the solver's energy drift when the monitor started
  StabilityCounters last_;    // counters after the previous check
  std::array<PlausibilityValue, kPlausibilityChecks> peaks_{};
};

} // namespace incise::engine
