// The class report: one row per trainee from its report.json, the distribution, and
// class.json, class.csv and class.html.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "incise/base/atomic_file.h"
#include "incise/scenarios/score_class.h"
#include "score_class_internal.h"
#include "score_class_html.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace incise::scenarios {
namespace {

/// The value at dotted @p path of @p j, or null.
json at(const json& j, const std::string& path) {
  const json* p = &j;
  std::stringstream ss(path);
  std::string part;
  while (std::getline(ss, part, '.')) {
    if (!p->is_object() || !p->contains(part))
      return nullptr;
    p = &(*p)[part];
  }
  return *p;
}

/// Mean and largest magnitude of the numbers of a list (nulls skipped); nulls when none.
std::pair<json, json> meanAndMaxAbs(const json& list) {
  double sum = 0, worst = 0;
  std::size_t n = 0;
  if (list.is_array())
    for (const json& v : list)
      if (v.is_number()) {
        sum += std::abs(v.get<double>());
        worst = std::max(worst, std::abs(v.get<double>()));
        ++n;
      }
  if (n == 0)
    return {nullptr, nullptr};
  return {sum / double(n), worst};
}

/// The last "error:", "unstable:" or "internal error:" line of a log.
std::string failureLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, found;
  while (std::getline(in, line))
    if (line.rfind("error:", 0) == 0 || line.rfind("unstable:", 0) == 0 || line.rfind("internal error:", 0) == 0)
      found = line.substr(0, 400);
  return found;
}

json traineeRow(const std::string& name, const json& r, const std::string& status) {
  json row = {{"name", name}, {"status", status}};
  if (r.is_null())
    return row;
  const json acc = at(r, "cut.accuracy");
  const auto [latMean, latMax] = meanAndMaxAbs(at(acc, "profile.lateral_deviation_mm"));
  row["score"] = at(r, "score");
  row["completeness"] = at(acc, "completeness");
  row["precision"] = at(acc, "precision");
  row["mean_deviation_mm"] = at(acc, "mean_mm");
  row["hd95_mm"] = at(acc, "hd95_mm");
  row["depth_error_mean_mm"] = at(acc, "depth_error_mm.mean");
  row["depth_error_mean_abs_mm"] = at(acc, "depth_error_mm.mean_abs");
  row["depth_error_max_mm"] = at(acc, "depth_error_mm.max");
  row["depth_error_min_mm"] = at(acc, "depth_error_mm.min");
  row["lateral_deviation_mean_abs_mm"] = latMean;
  row["lateral_deviation_max_abs_mm"] = latMax;
  row["length_achieved_mm"] = at(acc, "length_mm.achieved");
  row["no_go_touched"] = at(acc, "no_go.touched");
  row["time_s"] = at(r, "kinematics.time_s");
  row["time_in_tissue_s"] = at(r, "kinematics.time_in_tissue_s");
  row["path_length_mm"] = at(r, "kinematics.path_length_mm");
  row["strokes"] = at(r, "kinematics.strokes");
  row["mean_speed_mm_s"] = at(r, "kinematics.mean_speed_mm_s");
  row["peak_speed_mm_s"] = at(r, "kinematics.peak_speed_mm_s");
  row["idle_s"] = at(r, "kinematics.idle_s");
  row["pass"] = at(r, "verdict.pass");
  json failed = json::array();
  const json criteria = at(r, "verdict.criteria");
  if (criteria.is_array())
    for (const json& c : criteria)
      if (!c.value("pass", false))
        failed.push_back(c.value("name", std::string()) + ": " + c.value("reason", std::string()));
  row["failed_criteria"] = failed;
  row["profile"] = {{"arc_mm", at(acc, "profile.arc_mm")},
                    {"depth_error_mm", at(acc, "profile.depth_error_mm")},
                    {"lateral_deviation_mm", at(acc, "profile.lateral_deviation_mm")}};
  row["warnings"] = r.contains("warnings") ? r["warnings"].size() : 0;
  return row;
}

json distribution(const std::vector<double>& scores, std::size_t passed, std::size_t judged) {
  json d = {{"trainees_scored", scores.size()}, {"passed", passed}, {"judged", judged}};
  if (scores.empty())
    return d;
  std::vector<double> s = scores;
  std::sort(s.begin(), s.end());
  double sum = 0, sq = 0;
  for (double v : s) sum += v;
  const double mean = sum / double(s.size());
  for (double v : s) sq += (v - mean) * (v - mean);
  const std::size_t n = s.size();
  d["score_mean"] = mean;
  d["score_sd"] = n > 1 ? std::sqrt(sq / double(n - 1)) : 0.0;
  d["score_min"] = s.front();
  d["score_median"] = n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
  d["score_max"] = s.back();
  std::vector<int> bins(10, 0); // [0, 10), ..., [90, 100]
  for (double v : s)
    ++bins[std::size_t(std::clamp(int(v / 10.0), 0, 9))];
  d["score_histogram"] = bins;
  return d;
}

std::string csvField(const json& v) {
  if (v.is_null())
    return "";
  if (v.is_string()) {
    std::string s = v.get<std::string>(), o = "\"";
    for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
    return o + "\"";
  }
  if (v.is_array()) {
    std::string joined;
    for (const json& e : v) joined += (joined.empty() ? "" : "; ") + (e.is_string() ? e.get<std::string>() : e.dump());
    return csvField(json(joined));
  }
  return v.dump();
}

const std::vector<std::string> kCsvColumns{
    "name", "status", "pass", "score", "completeness", "precision", "mean_deviation_mm", "hd95_mm",
    "depth_error_mean_mm", "depth_error_mean_abs_mm", "depth_error_max_mm", "depth_error_min_mm",
    "lateral_deviation_mean_abs_mm", "lateral_deviation_max_abs_mm", "length_achieved_mm", "no_go_touched",
    "time_s", "time_in_tissue_s", "path_length_mm", "strokes", "mean_speed_mm_s", "peak_speed_mm_s", "idle_s",
    "wall_s", "failed_criteria"};

} // namespace

json classSummary(const std::vector<std::string>& names, const std::vector<json>& reports,
                  const std::vector<std::string>& status) {
  json rows = json::array();
  std::vector<double> scores;
  std::size_t passed = 0, judged = 0;
  for (std::size_t i = 0; i < names.size(); ++i) {
    json row = traineeRow(names[i], reports[i], status[i]);
    if (row.contains("score") && row["score"].is_number())
      scores.push_back(row["score"].get<double>());
    if (row.contains("pass") && row["pass"].is_boolean()) {
      ++judged;
      passed += row["pass"].get<bool>() ? 1 : 0;
    }
    rows.push_back(row);
  }
  return {{"trainees", rows}, {"distribution", distribution(scores, passed, judged)}};
}

int writeClassReport(const ClassRun& run, const fs::path& staging) {
  std::vector<json> reports;
  std::vector<std::string> status;
  int code = 0;
  for (std::size_t i = 0; i < run.names.size(); ++i) {
    const int rc = run.outcomes[i].exitCode;
    const fs::path report = staging / "trainees" / run.names[i] / "report.json";
    json r = nullptr;
    std::ifstream in(report);
    if (in)
      try {
        r = json::parse(in);
      } catch (const json::exception&) {
        r = nullptr;
      }
    status.push_back(rc == 0 && !r.is_null() ? "ok" : rc == 3 ? "unstable" : "failed");
    code = std::max(code, status.back() == "ok" ? 0 : rc == 3 ? 3 : 1);
    reports.push_back(std::move(r));
  }
  json cls = classSummary(run.names, reports, status);
  double runWall = 0, runCpu = 0;
  for (std::size_t i = 0; i < run.names.size(); ++i) {
    json& row = cls["trainees"][i];
    row["file"] = run.files[i];
    row["exit_code"] = run.outcomes[i].exitCode;
    row["wall_s"] = run.outcomes[i].wallS;
    row["cpu_s"] = run.outcomes[i].cpuS;
    if (status[i] != "ok")
      row["reason"] = failureLine(staging / "trainees" / (run.names[i] + ".log"));
    runWall += run.outcomes[i].wallS;
    runCpu += run.outcomes[i].cpuS;
  }
  cls["scenario"] = run.scenario;
  cls["timing"] = {{"wall_s", run.wallS},     {"mesh_ms", run.meshMs}, {"mesh_shared", run.meshShared},
                   {"jobs", run.jobs},        {"runs_wall_s", runWall}, {"runs_cpu_s", runCpu}};
  writeFileAtomically(staging / "class.json", [&](std::ostream& o) { o << cls.dump(2) << '\n'; });
  writeFileAtomically(staging / "class.csv", [&](std::ostream& o) {
    for (std::size_t c = 0; c < kCsvColumns.size(); ++c)
      o << (c ? "," : "") << kCsvColumns[c];
    o << '\n';
    for (const json& row : cls["trainees"]) {
      for (std::size_t c = 0; c < kCsvColumns.size(); ++c)
        o << (c ? "," : "") << csvField(row.contains(kCsvColumns[c]) ? row[kCsvColumns[c]] : json(nullptr));
      o << '\n';
    }
  });
  writeFileAtomically(staging / "class.html", [&](std::ostream& o) { o << classHtml(cls, staging); });
  return code;
}

} // namespace incise::scenarios
