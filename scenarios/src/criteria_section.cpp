// criteria: [{name, metric, min | max | max_abs | equals}]
#include "criteria_section.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace incise::scenarios::detail {
namespace {

const std::vector<std::string> kKeys{"name", "metric", "min", "max", "max_abs", "equals"};

void readOne(const TreeNode& n, const std::string& p, std::vector<Criterion>& out, std::vector<std::string>& errors) {
  auto error = [&](const TreeNode& at, const std::string& msg) { errors.push_back(at.where + ": " + msg); };
  if (n.kind != TreeNode::Kind::Map) {
    error(n, p + ": expected a map {metric, max (or min, max_abs, equals)}, got " + describe(n));
    return;
  }
  Criterion c;
  c.where = n.where;
  for (const auto& [key, value] : n.entries) {
    const std::string& k = key.scalar;
    const std::string kp = p + "." + k;
    if (std::find(kKeys.begin(), kKeys.end(), k) == kKeys.end()) {
      const std::string near = nearest(k, kKeys);
      error(key, kp + " is not a known key; " + (near.empty() ? "known keys are name, metric, min, max, max_abs, equals"
                                                              : "did you mean " + near + "?"));
      continue;
    }
    if (value.kind != TreeNode::Kind::Scalar) {
      error(value, kp + ": expected a single value, got " + describe(value));
      continue;
    }
    if (k == "name" || k == "metric") {
      (k == "name" ? c.name : c.metric) = value.scalar;
      continue;
    }
    if (k == "equals") {
      if (value.scalar == "true" || value.scalar == "false")
        c.equals = value.scalar == "true";
      else
        error(value, kp + ": expected true or false, got " + describe(value));
      continue;
    }
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(value.scalar.c_str(), &end);
    if (end == value.scalar.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
      error(value, kp + ": expected a number, got " + describe(value));
      continue;
    }
    (k == "min" ? c.min : k == "max" ? c.max : c.maxAbs) = v;
  }
  if (c.metric.empty()) {
    error(n, p + ".metric is missing; give a report.json key such as cut.accuracy.depth_error_mm.max_abs");
    return;
  }
  std::string hint;
  if (!knownMetric(c.metric, hint)) {
    error(*n.find("metric"), p + ".metric: " + hint);
    return;
  }
  if (!c.min && !c.max && !c.maxAbs && !c.equals) {
    error(n, p + " gives no threshold; add min, max, max_abs or equals");
    return;
  }
  if (c.equals && (c.min || c.max || c.maxAbs)) {
    error(n, p + ": equals cannot be combined with min, max or max_abs; keep one kind");
    return;
  }
  if (c.min && c.max && *c.min > *c.max) {
    error(n, p + ": min (" + std::to_string(*c.min) + ") is above max (" + std::to_string(*c.max) + ")");
    return;
  }
  out.push_back(c);
}

} // namespace

void readCriteriaSection(const TreeNode& node, std::vector<Criterion>& out, std::vector<std::string>& errors) {
  if (node.kind == TreeNode::Kind::Null)
    return;
  if (node.kind != TreeNode::Kind::Sequence) {
    errors.push_back(node.where + ": criteria: expected a list of {metric, max (or min, max_abs, equals)}, got " +
                     describe(node));
    return;
  }
  for (std::size_t i = 0; i < node.items.size(); ++i)
    readOne(node.items[i], "criteria[" + std::to_string(i) + "]", out, errors);
}

} // namespace incise::scenarios::detail
