// The scenario's `criteria` section: a list of thresholds on report.json metrics.
#pragma once

#include <string>
#include <vector>

#include "incise/scenarios/criteria.h"
#include "scenario_tree.h"

namespace incise::scenarios::detail {

/// Reads @p node (a list of {name, metric, min, max, max_abs, equals}) into @p out; problems
/// go to @p errors as "file:line:col: criteria[i].key ...".
void readCriteriaSection(const TreeNode& node, std::vector<Criterion>& out, std::vector<std::string>& errors);

} // namespace incise::scenarios::detail
