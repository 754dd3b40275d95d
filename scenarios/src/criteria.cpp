// Criteria: evaluation of thresholds on report.json metrics.
#include "incise/scenarios/criteria.h"

#include <cmath>
#include <sstream>

#include "incise/base/format.h"
#include "incise/scenarios/kinematics.h"
#include "incise/scenarios/report.h"
#include "scenario_tree.h"

namespace incise::scenarios {
namespace {

std::vector<std::string> parts(const std::string& metric) {
  std::vector<std::string> out;
  std::stringstream ss(metric);
  std::string p;
  while (std::getline(ss, p, '.'))
    out.push_back(p);
  return out;
}

/// The value at @p metric, or nullptr.
const nlohmann::json* lookup(const nlohmann::json& j, const std::string& metric) {
  const nlohmann::json* at = &j;
  for (const std::string& p : parts(metric)) {
    if (!at->is_object() || !at->contains(p))
      return nullptr;
    at = &(*at)[p];
  }
  return at;
}

/// "" when @p v meets @p c, else why not.
std::string violation(const Criterion& c, double v) {
  if (c.min && v < *c.min)
    return fmt(v) + " < min " + fmt(*c.min);
  if (c.max && v > *c.max)
    return fmt(v) + " > max " + fmt(*c.max);
  if (c.maxAbs && std::abs(v) > *c.maxAbs)
    return "|" + fmt(v) + "| > max_abs " + fmt(*c.maxAbs);
  return "";
}

std::string bounds(const Criterion& c) {
  std::string s;
  if (c.min)
    s += " >= " + fmt(*c.min);
  if (c.max)
    s += std::string(s.empty() ? "" : " and") + " <= " + fmt(*c.max);
  if (c.maxAbs)
    s += std::string(s.empty() ? "" : " and") + " |.| <= " + fmt(*c.maxAbs);
  return s;
}

CriterionResult evaluate(const Criterion& c, const nlohmann::json& report) {
  CriterionResult r{c.name.empty() ? c.metric : c.name, c.metric, false, "", nullptr};
  const nlohmann::json* v = lookup(report, c.metric);
  if (!v || v->is_null()) {
    r.reason = c.metric + " is not in this report (no target, or nothing was measured)";
    return r;
  }
  if (c.equals) {
    r.value = *v;
    r.pass = v->is_boolean() && v->get<bool>() == *c.equals;
    r.reason = std::string(v->is_boolean() ? (v->get<bool>() ? "true" : "false") : v->dump()) +
               (r.pass ? ", as required" : ", required " + std::string(*c.equals ? "true" : "false"));
    return r;
  }
  if (v->is_number()) {
    r.value = *v;
    const std::string why = violation(c, v->get<double>());
    r.pass = why.empty();
    r.reason = r.pass ? fmt(v->get<double>()) + bounds(c) : why;
    return r;
  }
  if (v->is_array()) {
    // Every entry must pass; report the worst (the one farthest past its bound, else the largest magnitude).
    std::size_t failed = 0, counted = 0, worst = 0;
    double worstExcess = -INFINITY;
    for (std::size_t i = 0; i < v->size(); ++i) {
      if (!(*v)[i].is_number())
        continue;
      ++counted;
      const double x = (*v)[i].get<double>();
      double excess = -INFINITY;
      if (c.min) excess = std::max(excess, *c.min - x);
      if (c.max) excess = std::max(excess, x - *c.max);
      if (c.maxAbs) excess = std::max(excess, std::abs(x) - *c.maxAbs);
      failed += violation(c, x).empty() ? 0 : 1;
      if (excess > worstExcess) {
        worstExcess = excess;
        worst = i;
      }
    }
    if (counted == 0) {
      r.reason = c.metric + " has no entries to test";
      return r;
    }
    r.value = (*v)[worst];
    r.pass = failed == 0;
    const double x = (*v)[worst].get<double>();
    r.reason = r.pass ? "all " + std::to_string(counted) + " entries" + bounds(c) + " (worst " + fmt(x) + " at entry " +
                            std::to_string(worst) + ")"
                      : std::to_string(failed) + " of " + std::to_string(counted) + " entries fail; worst " +
                            violation(c, x) + " at entry " + std::to_string(worst);
    return r;
  }
  r.value = *v;
  r.reason = c.metric + " is " + v->dump() + ", not a number";
  return r;
}

/// report.json with every section present, for checking metric names.
const nlohmann::json& skeleton() {
  static const nlohmann::json j = [] {
    RunReport r;
    r.score = 0.0;
    r.cut.fidelity = SurfaceDistance{};
    r.cut.accuracy = AccuracyResult{};
    r.excision = ExcisionSection{};
    r.stability = StabilitySection{};
    r.render = RenderSection{};
    r.kinematics.push_back(KinematicsSection{});
    return toJson(r);
  }();
  return j;
}

} // namespace

Verdict evaluateCriteria(const std::vector<Criterion>& criteria, const nlohmann::json& report) {
  Verdict v;
  for (const Criterion& c : criteria) {
    v.results.push_back(evaluate(c, report));
    v.pass = v.pass && v.results.back().pass;
  }
  return v;
}

nlohmann::json toJson(const Verdict& verdict) {
  nlohmann::json list = nlohmann::json::array();
  for (const CriterionResult& r : verdict.results)
    list.push_back({{"name", r.name}, {"metric", r.metric}, {"pass", r.pass}, {"reason", r.reason}, {"value", r.value}});
  return {{"pass", verdict.pass}, {"criteria", list}};
}

bool knownMetric(const std::string& metric, std::string& hint) {
  const nlohmann::json* at = &skeleton();
  std::string path;
  for (const std::string& p : parts(metric)) {
    if (!at->is_object() || !at->contains(p)) {
      std::vector<std::string> keys;
      if (at->is_object())
        for (auto it = at->begin(); it != at->end(); ++it)
          keys.push_back(it.key());
      const std::string near = detail::nearest(p, keys);
      hint = (path.empty() ? "" : path + ".") + p + " is not a report key" +
             (near.empty() ? "" : "; did you mean " + (path.empty() ? "" : path + ".") + near + "?");
      return false;
    }
    path += (path.empty() ? "" : ".") + p;
    at = &(*at)[p];
  }
  return true;
}

} // namespace incise::scenarios
