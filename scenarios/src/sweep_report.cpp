// Sweeps: sweep.csv (one row per run) and sweep.html (error against CPU seconds on log axes,
// one series per varied key, the Pareto front, the recommendation and the table).
#include <algorithm>
#include <cmath>
#include <sstream>

#include "incise/base/format.h"
#include "sweep_internal.h"

namespace incise::scenarios {
namespace {

std::string cell(const nlohmann::json& v) {
  if (v.is_null()) return "";
  if (v.is_number_float()) return fmt(v.get<double>(), 6);
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c == '\n' ? ' ' : c);
    return q + "\"";
  }
  return v.dump();
}

const char* const kOwn[] = {"score", "fidelity_hd95_mm", "uncut_fraction", "depth_error_mean_abs_mm",
                            "depth_error_max_abs_mm", "cut_ms_per_step", "particles", "nan_count",
                            "inverted_clusters", "speed_limit_hits", "steps_rerun"};
const char* const kVs[] = {"surface_mean_mm", "surface_hausdorff_mm", "displacement_rms_mm", "displacement_max_mm",
                           "area_relative_error", "volume_relative_error"};

/// A log-axis mapping of [lo, hi] onto [a, b] pixels.
struct LogAxis {
  double lo, hi, a, b;
  double operator()(double v) const {
    return a + (b - a) * (std::log10(v) - std::log10(lo)) / (std::log10(hi) - std::log10(lo));
  }
};

LogAxis spanOf(std::vector<double> v, double a, double b) {
  if (v.empty()) return {0.1, 10, a, b};
  const auto [mn, mx] = std::minmax_element(v.begin(), v.end());
  double lo = std::pow(10.0, std::floor(std::log10(*mn))), hi = std::pow(10.0, std::ceil(std::log10(*mx)));
  if (hi <= lo) hi = lo * 10;
  return {lo, hi, a, b};
}

std::string plot(const nlohmann::json& sweep) {
  const auto& rows = sweep["rows"];
  std::vector<std::size_t> shown;
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (!rows[i]["reference"].get<bool>() && !rows[i]["vs_reference"].is_null() &&
        rows[i]["vs_reference"]["surface_mean_mm"].get<double>() > 1e-9 && rows[i]["cpu_s"].get<double>() > 0)
      shown.push_back(i);
  std::vector<double> xs, ys;
  for (std::size_t i : shown) {
    xs.push_back(rows[i]["cpu_s"].get<double>());
    ys.push_back(rows[i]["vs_reference"]["surface_mean_mm"].get<double>());
  }
  std::size_t refIndex = 0;
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (rows[i]["reference"].get<bool>()) refIndex = i;
  const double refCpu = rows[refIndex]["cpu_s"].get<double>();
  std::vector<double> xsAll = xs;
  if (refCpu > 0) xsAll.push_back(refCpu);
  const LogAxis X = spanOf(xsAll, 70, 620), Y = spanOf(ys, 340, 20);
  std::ostringstream s;
  s << "<svg width='660' height='390' xmlns='http://www.w3.org/2000/svg' font-family='sans-serif' font-size='11'>"
    << "<rect x='70' y='20' width='550' height='320' fill='none' stroke='#888'/>";
  for (double t = X.lo; t <= X.hi * 1.0001; t *= 10)
    s << "<text x='" << X(t) << "' y='355' text-anchor='middle'>" << fmt(t, 3) << "</text>";
  for (double t = Y.lo; t <= Y.hi * 1.0001; t *= 10)
    s << "<text x='64' y='" << Y(t) + 4 << "' text-anchor='end'>" << fmt(t, 3) << "</text>";
  s << "<text x='345' y='378' text-anchor='middle'>CPU seconds per run (log)</text>"
    << "<text x='14' y='180' transform='rotate(-90 14 180)' text-anchor='middle'>final surface, mean distance to the "
       "reference, mm (log)</text>";
  // One series per varied key: the runs whose other keys sit at the reference's values.
  const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"};
  const auto& axes = sweep["spec"]["axes"];
  if (refCpu > 0)
    s << "<line x1='" << X(refCpu) << "' x2='" << X(refCpu) << "' y1='20' y2='340' stroke='#555' stroke-dasharray='4 3'/>"
      << "<text x='" << X(refCpu) - 4 << "' y='334' text-anchor='end' fill='#555'>reference's cost</text>";
  for (std::size_t a = 0; a < axes.size(); ++a) {
    const std::string key = axes[a]["key"].get<std::string>();
    std::string points;
    for (std::size_t i : shown) {
      bool slice = true;
      for (const auto& other : axes)
        if (other["key"] != key)
          slice = slice && rows[i]["values"][other["key"].get<std::string>()] ==
                               rows[refIndex]["values"][other["key"].get<std::string>()];
      if (slice)
        points += std::to_string(X(rows[i]["cpu_s"].get<double>())) + "," +
                  std::to_string(Y(rows[i]["vs_reference"]["surface_mean_mm"].get<double>())) + " ";
    }
    const char* c = colours[a % 6];
    s << "<polyline fill='none' stroke='" << c << "' stroke-width='1.5' points='" << points << "'/>"
      << "<text x='80' y='" << 36 + 14 * a << "' fill='" << c << "'>" << htmlEscape(key) << "</text>";
  }
  for (std::size_t i : shown) {
    const bool pareto = rows[i].value("pareto", false);
    s << "<circle cx='" << X(rows[i]["cpu_s"].get<double>()) << "' cy='"
      << Y(rows[i]["vs_reference"]["surface_mean_mm"].get<double>()) << "' r='" << (pareto ? 5 : 3)
      << "' fill='" << (pareto ? "#000" : "#999") << "'><title>" << htmlEscape(rows[i]["id"].get<std::string>() + " " + rows[i]["values"].dump())
      << "</title></circle>";
  }
  s << "</svg>";
  return s.str();
}

} // namespace

std::string sweepCsv(const nlohmann::json& sweep) {
  std::ostringstream o;
  const auto& axes = sweep["spec"]["axes"];
  o << "id,status,reference,pareto";
  for (const auto& a : axes) o << ',' << cell(a["key"]);
  o << ",wall_s,cpu_s,peak_mb";
  for (const char* k : kOwn) o << ',' << k;
  for (const char* k : kVs) o << ",vs_reference." << k;
  o << ",reason\n";
  for (const auto& r : sweep["rows"]) {
    o << cell(r["id"]) << ',' << cell(r["status"]) << ',' << r["reference"].dump() << ',' << (r.value("pareto", false) ? "true" : "false");
    for (const auto& a : axes) o << ',' << cell(r["values"][a["key"].get<std::string>()]);
    o << ',' << cell(r["wall_s"]) << ',' << cell(r["cpu_s"]) << ',' << cell(r["peak_mb"]);
    for (const char* k : kOwn) o << ',' << (r["own"].is_null() ? "" : cell(r["own"].value(k, nlohmann::json())));
    for (const char* k : kVs) o << ',' << (r["vs_reference"].is_null() ? "" : cell(r["vs_reference"].value(k, nlohmann::json())));
    o << ',' << cell(r["reason"]) << '\n';
  }
  return o.str();
}

std::string sweepHtml(const nlohmann::json& sweep) {
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset='utf-8'><title>incise sweep</title><style>"
    << "body{font-family:sans-serif;margin:24px}table{border-collapse:collapse;font-size:12px}"
    << "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}th{background:#f3f3f3}"
    << ".bad{color:#b00}.ref{background:#eef6ff}</style></head><body>"
    << "<h1>Sweep of " << htmlEscape(sweep["spec"]["scenario"].get<std::string>()) << "</h1>"
    << "<p><b>" << htmlEscape(sweep["recommendation"]["text"].get<std::string>()) << "</b></p>"
    << "<p>Reference: " << htmlEscape(sweep["reference"].get<std::string>())
    << (sweep["reference_ok"].get<bool>() ? "" : " (failed: " + htmlEscape(sweep.value("reference_problem", "")) + ")")
    << ". Errors are against the reference run; large dots are the Pareto front (no other run is both cheaper and "
       "closer).</p>"
    << plot(sweep) << "<table><tr><th>run</th><th>status</th>";
  for (const auto& a : sweep["spec"]["axes"]) h << "<th>" << htmlEscape(a["key"].get<std::string>()) << "</th>";
  h << "<th>CPU s</th><th>peak MB</th>";
  for (const char* k : kVs) h << "<th>" << k << "</th>";
  for (const char* k : kOwn) h << "<th>" << k << "</th>";
  h << "<th>reason</th></tr>";
  for (const auto& r : sweep["rows"]) {
    h << "<tr" << (r["reference"].get<bool>() ? " class='ref'" : "") << "><td>" << htmlEscape(r["id"].get<std::string>())
      << "</td><td" << (r["status"] == "ok" ? "" : " class='bad'") << ">" << htmlEscape(r["status"].get<std::string>()) << "</td>";
    for (const auto& a : sweep["spec"]["axes"]) h << "<td>" << htmlEscape(cell(r["values"][a["key"].get<std::string>()])) << "</td>";
    h << "<td>" << cell(r["cpu_s"]) << "</td><td>" << cell(r["peak_mb"]) << "</td>";
    for (const char* k : kVs)
      h << "<td>" << (r["vs_reference"].is_null() ? "" : htmlEscape(cell(r["vs_reference"].value(k, nlohmann::json())))) << "</td>";
    for (const char* k : kOwn)
      h << "<td>" << (r["own"].is_null() ? "" : htmlEscape(cell(r["own"].value(k, nlohmann::json())))) << "</td>";
    h << "<td>" << htmlEscape(r["reason"].get<std::string>()) << "</td></tr>";
  }
  h << "</table></body></html>\n";
  return h.str();
}

} // namespace incise::scenarios
