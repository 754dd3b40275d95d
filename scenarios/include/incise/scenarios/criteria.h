// Pass criteria: thresholds on the metrics of report.json, as a scenario's `criteria` list,
// and their verdict. A metric is a dotted path into report.json (`score`,
// `cut.accuracy.depth_error_mm.max_abs`, `kinematics.time_s`, `cut.accuracy.no_go.touched`);
// a path to a list (`cut.accuracy.profile.lateral_deviation_mm`) tests every entry (nulls
// skipped), so "every station within 2 mm laterally" is one criterion.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace incise::scenarios {

/// One threshold. At least one of min, max, maxAbs, equals is set.
struct Criterion {
  std::string name;              ///< shown in the reports (default: the metric)
  std::string metric;            ///< dotted path into report.json
  std::optional<double> min;     ///< value >= min
  std::optional<double> max;     ///< value <= max
  std::optional<double> maxAbs;  ///< |value| <= maxAbs
  std::optional<bool> equals;    ///< a true/false metric must be this
  std::string where;             ///< "file:line:col" of the entry, for messages
};

/// One criterion's outcome.
struct CriterionResult {
  std::string name, metric;
  bool pass = false;
  std::string reason;      ///< what was measured against what ("2.8 mm at entry 17 > max 2")
  nlohmann::json value;    ///< the measured value (the worst entry for a list), null if missing
};

/// All criteria: pass when every one passes.
struct Verdict {
  bool pass = true;
  std::vector<CriterionResult> results;
};

/// Evaluates @p criteria against @p report (report.json's content). A metric missing from the
/// report (no target, no accuracy) or null fails with that reason.
Verdict evaluateCriteria(const std::vector<Criterion>& criteria, const nlohmann::json& report);

/// JSON: {pass, criteria: [{name, metric, pass, reason, value}]}.
nlohmann::json toJson(const Verdict& verdict);

/// True when @p metric names a key of report.json (checked against a report with every
/// section present); otherwise @p hint gets the nearest known key at the first wrong part.
bool knownMetric(const std::string& metric, std::string& hint);

} // namespace incise::scenarios
