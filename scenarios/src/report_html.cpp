// report.html: one self-contained page (inline CSS and SVG, key frames as data URIs).

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "incise/base/base64.h"
#include "incise/base/format.h"
#include "incise/scenarios/report.h"
#include "criteria_html.h"

namespace incise::scenarios {

std::string pngDataUri(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return "";
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return "data:image/png;base64," + base64(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
}

namespace {

/// A number with @p digits significant digits and a unit; a dash when not finite.
std::string fmt(double v, int digits = 3, const std::string& unit = "") {
  if (!std::isfinite(v))
    return "&ndash;";
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return std::string(b) + (unit.empty() ? "" : " " + unit);
}
std::string fmt(std::size_t v) { return std::to_string(v); }
std::string fmt(bool v) { return v ? "yes" : "no"; }
std::string fmt(const std::string& v) { return htmlEscape(v); }
template <class T>
std::string fmt(const std::optional<T>& v, int digits = 3, const std::string& unit = "") {
  return v ? fmt(double(*v), digits, unit) : "&ndash;";
}

/// A line plot as inline SVG. Each series: name, colour, x and y arrays (nulls skipped).
struct Series {
  std::string name, colour;
  std::vector<double> x, y;
};

/// Round tick positions (steps of 1, 2 or 5 times a power of ten) covering [lo, hi].
std::vector<double> niceTicks(double lo, double hi, int target = 5) {
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  std::vector<double> t;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step)
    t.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
  return t;
}

/// @param[in] minYSpan the y axis spans at least this much (so that noise far below a
///                     tolerance does not fill the plot), centred on the data
std::string svgPlot(const std::string& title, const std::string& xLabel, const std::string& yLabel,
                    const std::vector<Series>& series, bool invertY = false, double minYSpan = 0.0) {
  const double W = 560, H = 240, L = 56, R = 14, T = 28, B = 38;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i)
      if (std::isfinite(s.y[i])) {
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]);
        y1 = std::max(y1, s.y[i]);
      }
  std::ostringstream o;
  o << "<svg viewBox='0 0 " << W << ' ' << H << "' class='plot' role='img' aria-label='" << htmlEscape(title) << "'>";
  o << "<text x='" << L << "' y='18' class='pt'>" << htmlEscape(title) << "</text>";
  if (!std::isfinite(x0)) {
    o << "<text x='" << W / 2 << "' y='" << H / 2 << "' text-anchor='middle' class='muted'>no data</text></svg>";
    return o.str();
  }
  if (x1 - x0 < 1e-12)
    x1 = x0 + 1;
  const double span = std::max({y1 - y0, minYSpan, 1e-12});
  if (y1 - y0 < span) {
    const double mid = 0.5 * (y0 + y1);
    y0 = mid - 0.5 * (span > 1e-12 ? span : 1.0);
    y1 = mid + 0.5 * (span > 1e-12 ? span : 1.0);
  }
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto Y = [&](double y) {
    const double f = (y - y0) / (y1 - y0);
    return invertY ? T + f * (H - T - B) : H - B - f * (H - T - B);
  };
  o << "<rect x='" << L << "' y='" << T << "' width='" << W - L - R << "' height='" << H - T - B << "' class='frame'/>";
  for (double yv : niceTicks(y0, y1)) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", yv);
    o << "<line x1='" << L << "' x2='" << W - R << "' y1='" << Y(yv) << "' y2='" << Y(yv) << "' class='grid'/>";
    o << "<text x='" << L - 4 << "' y='" << Y(yv) + 4 << "' text-anchor='end' class='tick'>" << b << "</text>";
  }
  for (double xv : niceTicks(x0, x1)) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", xv);
    o << "<text x='" << X(xv) << "' y='" << H - B + 14 << "' text-anchor='middle' class='tick'>" << b << "</text>";
  }
  o << "<text x='" << (L + W - R) / 2 << "' y='" << H - 6 << "' text-anchor='middle' class='axis'>" << htmlEscape(xLabel) << "</text>";
  o << "<text x='12' y='" << (T + H - B) / 2 << "' text-anchor='middle' class='axis' transform='rotate(-90 12 "
    << (T + H - B) / 2 << ")'>" << htmlEscape(yLabel) << "</text>";
  double legendX = W - R - 8;
  for (auto it = series.rbegin(); it != series.rend(); ++it) {
    const auto& s = *it;
    std::ostringstream path;
    bool pen = false;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) {
        pen = false;
        continue;
      }
      path << (pen ? 'L' : 'M') << X(s.x[i]) << ',' << Y(s.y[i]) << ' ';
      pen = true;
    }
    o << "<path d='" << path.str() << "' fill='none' stroke='" << s.colour << "' stroke-width='1.8'/>";
    const double w = 7.0 * double(s.name.size()) + 18;
    legendX -= w;
    o << "<line x1='" << legendX << "' x2='" << legendX + 12 << "' y1='16' y2='16' stroke='" << s.colour
      << "' stroke-width='3'/><text x='" << legendX + 15 << "' y='20' class='tick'>" << htmlEscape(s.name) << "</text>";
  }
  o << "</svg>";
  return o.str();
}

/// A counter that should stay zero: shown in red with a mark when it did not.
std::string flag(std::size_t v) {
  return v == 0 ? "0" : "<span class='bad'>&#9888; " + std::to_string(v) + "</span>";
}

std::string row(const std::string& k, const std::string& v) {
  return "<tr><th>" + htmlEscape(k) + "</th><td>" + v + "</td></tr>";
}


std::string headlineCards(const RunReport& r) {
  std::ostringstream o;
  const std::optional<AccuracyResult>& acc = r.cut.accuracy;
  const std::optional<SurfaceDistance>& fid = r.cut.fidelity;
  o << "<div class='cards'>";
  std::string cls = "mid";
  if (r.score)
    cls = *r.score >= 80 ? "good" : *r.score >= 50 ? "mid" : "bad";
  o << "<div class='card score'><div class='k'>score (0&ndash;100)</div><div class='v " << cls << "'>"
    << fmt(r.score) << "</div></div>";
  auto card = [&](const std::string& k, std::optional<double> v, const std::string& unit) {
    o << "<div class='card'><div class='k'>" << htmlEscape(k) << "</div><div class='v'>" << fmt(v, 3, unit) << "</div></div>";
  };
  card("completeness", acc ? std::optional<double>(acc->distance.completeness) : std::nullopt, "");
  card("precision", acc ? std::optional<double>(acc->distance.precision) : std::nullopt, "");
  card("mean deviation", acc ? std::optional<double>(acc->distance.meanMm) : std::nullopt, "mm");
  card("depth error (mean |e|)", acc ? std::optional<double>(acc->depthError.meanAbsMm) : std::nullopt, "mm");
  card("too deep (mean)", acc ? std::optional<double>(acc->depthError.tooDeepMm) : std::nullopt, "mm");
  card("too shallow (mean)", acc ? std::optional<double>(acc->depthError.tooShallowMm) : std::nullopt, "mm");
  card("simulator error (HD95)", fid ? std::optional<double>(fid->hd95Mm) : std::nullopt, "mm");
  card("run time", r.timing.wallS, "s");
  o << "</div>";
  if (!r.completeness.stable) {
    const auto& stop = r.stability ? r.stability->stopped : std::nullopt;
    o << "<p class='bad'><b>Unstable run</b>: the physics stopped after step " << r.completeness.stepsDone
      << " of " << r.completeness.stepsPlanned << (stop ? ": " + htmlEscape(stop->reason) : std::string())
      << ". The figures cover the steps done and are not to be trusted.</p>";
  } else if (!r.completeness.complete) {
    o << "<p class='bad'><b>Incomplete run</b>: stopped by a signal after step " << r.completeness.stepsDone
      << " of " << r.completeness.stepsPlanned << "; the figures cover the steps done.</p>";
  }
  if (acc && acc->noGo.touched)
    o << "<p class='bad'><b>A no-go structure was cut</b> (" << fmt(acc->noGo.areaMm2, 3, "mm&sup2;")
      << ", first at " << fmt(acc->noGo.firstTimeS, 3, "s") << "): the score is capped at 40.</p>";
  return o.str();
}

std::string keyFrameSection(const RunReport& r, const std::string& outDir) {
  if (!r.render || r.render->keyFrames.empty())
    return "";
  std::ostringstream o;
  o << "<section><h2>Key frames</h2><div class='frames'>";
  for (const KeyFrame& k : r.render->keyFrames) {
    char name[32];
    std::snprintf(name, sizeof name, "frame_%05d.png", k.frame);
    const std::string uri = pngDataUri((std::filesystem::path(outDir) / "frames" / name).string());
    if (uri.empty())
      continue;
    o << "<figure><img alt='" << htmlEscape(k.label) << "' src='" << uri << "'><figcaption>" << htmlEscape(k.label)
      << " (frame " << k.frame << ")</figcaption></figure>";
  }
  o << "</div></section>";
  return o.str();
}

std::string plotSection(const RunReport& r) {
  std::ostringstream o;
  o << "<section><h2>Along the incision and over the run</h2><div class='grid2'>";
  std::vector<double> arc, lateral, planned, achieved;
  const double tol = r.cut.accuracy ? r.cut.accuracy->distance.toleranceMm : 0.0;
  if (r.cut.accuracy) {
    const DepthProfile& p = r.cut.accuracy->profile;
    arc = p.arcMm;
    planned = p.plannedDepthMm;
    for (std::size_t k = 0; k < p.arcMm.size(); ++k) {
      lateral.push_back(p.hasSamples[k] ? p.lateralDeviationMm[k] : NAN);
      achieved.push_back(p.hasCut[k] ? p.achievedDepthMm[k] : 0.0);
    }
  }
  o << svgPlot("Deviation from the plan along the incision", "arc length along the planned path (mm)",
               "sideways deviation (mm)", {{"deviation", "#c2410c", arc, lateral}}, false, 2 * tol);
  o << svgPlot("Depth along the incision", "arc length along the planned path (mm)", "depth (mm)",
               {{"planned", "#2563eb", arc, planned}, {"achieved", "#b3261e", arc, achieved}}, true, 2 * tol);
  const std::vector<double>& stepMs = r.timing.stepMs;
  std::vector<double> stepIdx(stepMs.size());
  for (std::size_t i = 0; i < stepIdx.size(); ++i)
    stepIdx[i] = double(i + 1);
  if (r.wound)
    o << svgPlot("Wound gape at the skin along the incision", "arc length along the planned path (mm)",
                 "gape (mm)", {{"gape", "#b3261e", r.wound->arcMm, r.wound->gapeMm}}, false, 2 * tol);
  if (!r.instrumentForces.empty()) {
    static const char* const colours[] = {"#2563eb", "#b3261e", "#15803d", "#7c3aed", "#c2410c"};
    std::vector<Series> series;
    for (std::size_t i = 0; i < r.instrumentForces.size(); ++i) {
      const InstrumentForceSection& f = r.instrumentForces[i];
      std::vector<double> n;
      for (const auto& v : f.forceN)
        n.push_back(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
      series.push_back({f.name, colours[i % 5], f.timeS, n});
    }
    o << svgPlot("Force each instrument applies to the tissue", "time (s)", "force (N)", series);
  }
  o << svgPlot("Milliseconds per step", "step", "ms", {{"step time", "#334155", stepIdx, stepMs}});
  o << "</div></section>";
  return o.str();
}

std::string metricTables(const RunReport& r) {
  std::ostringstream o;
  o << "<section class='grid2'><div><h2>Accuracy (against the plan)</h2><table>";
  if (const auto& acc = r.cut.accuracy) {
    const SurfaceDistance& d = acc->distance;
    o << row("Hausdorff", fmt(d.hausdorffMm, 3, "mm")) << row("HD95", fmt(d.hd95Mm, 3, "mm"))
      << row("mean deviation", fmt(d.meanMm, 3, "mm")) << row("RMS deviation", fmt(d.rmsMm, 3, "mm"))
      << row("completeness", fmt(d.completeness)) << row("precision", fmt(d.precision))
      << row("depth error mean |e| / signed mean / worst", fmt(acc->depthError.meanAbsMm, 3, "mm") + " / " +
                                                              fmt(acc->depthError.meanMm, 3, "mm") + " / " +
                                                              fmt(acc->depthError.maxAbsMm, 3, "mm"))
      << row("too deep / too shallow (mean over those stations)",
             fmt(acc->depthError.tooDeepMm, 3, "mm") + " at " + fmt(acc->depthError.tooDeepStations) + " / " +
                 fmt(acc->depthError.tooShallowMm, 3, "mm") + " at " + fmt(acc->depthError.tooShallowStations) +
                 " of " + fmt(acc->depthError.stations) + " stations")
      << row("completeness at " + fmt(d.fixedToleranceMm, 3, "mm"), fmt(d.completenessFixed))
      << row("length planned / achieved", fmt(acc->plannedLengthMm, 3, "mm") + " / " + fmt(acc->achievedLengthMm, 3, "mm"))
      << row("damage outside tolerance", fmt(acc->damageAreaMm2, 3, "mm&sup2;"))
      << row("no-go touched", fmt(acc->noGo.touched));
    if (const auto& w = r.wound)
      o << row("wound gape at the skin mean / max / mid-length",
               fmt(w->meanMm, 3, "mm") + " / " + fmt(w->maxMm, 3, "mm") + " / " + fmt(w->midMm, 3, "mm") + " (" +
                   fmt(w->stations) + " stations)")
        << row("skin sag 5 to 20 mm from the path, 95th percentile / max",
               fmt(w->sagP95Mm, 3, "mm") + " / " + fmt(w->sagMaxMm, 3, "mm") + " (" + fmt(w->sagVertices) +
                   " vertices)");
  } else {
    o << row("accuracy", "no target in the scenario");
  }
  o << "</table><p class='muted'>Score formula: " << (r.score ? htmlEscape(kScoreFormula) : "&ndash;") << "</p></div>";
  o << "<div><h2>Fidelity (simulated cut against the blade's sweep)</h2><table>";
  if (const auto& fid = r.cut.fidelity)
    o << row("Hausdorff", fmt(fid->hausdorffMm, 3, "mm")) << row("HD95", fmt(fid->hd95Mm, 3, "mm"))
      << row("mean", fmt(fid->meanMm, 3, "mm")) << row("RMS", fmt(fid->rmsMm, 3, "mm"))
      << row("swept area in tissue left uncut", fmt(uncutArea(*fid).areaMm2, 4, "mm&sup2;") + " (" +
                                                     fmt(100 * uncutArea(*fid).fraction, 3, "%") + ")")
      << row("completeness at " + fmt(fid->fixedToleranceMm, 3, "mm"), fmt(fid->completenessFixed))
      << row("cut mode", fmt(r.cut.mode)) << row("cells split", fmt(r.cut.splitCells))
      << row("faces dissociated", fmt(r.cut.dissociatedFaces))
      << row("cells cut along lattice faces (pattern not supported)", fmt(r.cut.unsupportedCells))
      << row("slivers cut along their faces", fmt(r.cut.sliverCells))
      << row("blade followed the tissue",
             r.cut.followTissue ? "yes, up to " + fmt(r.cut.restShiftMaxMm, 3, "mm") + " from where it was at rest"
                                : std::string("no (cut in rest coordinates)"))
      << row("run time", fmt(r.timing.wallS, 3, "s"));
  else
    o << row("fidelity", "no cut was made");
  o << "</table></div></section>";
  return o.str();
}

std::string stateTables(const RunReport& r) {
  std::ostringstream o;
  o << "<section class='grid2'><div><h2>Stability</h2><table>";
  if (const auto& st = r.stability) {
    const engine::StabilityCounters& c = st->counters;
    o << row("NaN particles reset", flag(c.nanCount)) << row("inverted cluster fits", flag(c.invertedClusters))
      << row("degenerate clusters", fmt(c.degenerateClusters))
      << row("pseudo-inverse clamps", fmt(c.pseudoInverseClamps))
      << row("speed-limit hits", flag(c.speedLimitHits))
      << row("max speed", c.speedLimitHits ? "<span class='bad'>&#9888; " + fmt(c.maxSpeed, 4, "mm/s") + "</span>"
                                           : fmt(c.maxSpeed, 4, "mm/s"))
      << row("kinetic energy", fmt(c.kineticEnergy, 4, "g mm&sup2;/s&sup2;"))
      << row("elastic energy", fmt(c.elasticEnergy, 4, "g mm&sup2;/s&sup2;"))
      << row("energy drift", fmt(c.energyDrift, 4, "g mm&sup2;/s&sup2;"))
      << row("steps re-run", flag(c.stepsRerun)) << row("reclusterings", fmt(c.reclusterings))
      << row("clusters", fmt(st->clusters)) << row("memberships", fmt(st->memberships))
      << row("plastic stage ran", fmt(c.plasticStageRan));
    if (const auto& b = r.boundary) {
      std::string faces;
      for (const auto& [face, n] : b->cropFaces)
        faces += (faces.empty() ? " (" : ", ") + face + " " + fmt(n);
      o << row("held: scenario pins / crop faces / rigid / bone gap / support",
               fmt(b->scenarioPinParticles) + " / " + fmt(b->cropFaceParticles) + (faces.empty() ? "" : faces + ")") +
                   " / " + fmt(b->rigidParticles) + " / " + fmt(b->boneGapParticles) + " / " +
                   fmt(b->supportParticles) + " particles");
    }
    if (const auto& k = r.collision)
      o << row("contact: most particles touching / crossings caught",
               fmt(k->maxContacts) + " / " + fmt(k->crossings) + " over " + fmt(k->steps) + " steps")
        << row("contact: deepest before resolved", fmt(k->maxPenetrationMm, 3, "mm"))
        << row("contact: edges / triangles pushed off corners", fmt(k->edgePushes) + " / " + fmt(k->trianglePushes))
        << row("cut walls kept apart: vertices pushed back / deepest",
               fmt(k->wallContacts) + " / " + fmt(k->wallMaxPenetrationMm, 3, "mm"));
    for (const InstrumentForceSection& f : r.instrumentForces) {
      std::string held;
      if (f.type == "forceps")
        held = f.closedAtS ? ", grasped " + fmt(f.graspedParticles) + " particles at " + fmt(*f.closedAtS, 3, "s") +
                                 (f.openedAtS ? ", released at " + fmt(*f.openedAtS, 3, "s") : std::string())
                           : std::string(", never closed");
      o << row("force of " + htmlEscape(f.name) + ": peak / mean",
               fmt(f.peakN, 3, "N") + " at " + fmt(f.peakAtS, 3, "s") + " / " + fmt(f.meanN, 3, "N") + held);
    }
    for (const StabilitySection::Check& k : st->plausibility)
      o << row("peak " + k.name, fmt(k.value, 3, "") + " (limit " + fmt(k.limit, 3, "") + ", step " + fmt(k.step) + ")");
    if (st->stopped)
      o << row("stopped at step", fmt(st->stopped->step) + ": " + htmlEscape(st->stopped->reason));
  } else {
    o << row("physics", "did not run");
  }
  o << "</table></div><div><h2>Topology and timing</h2><table>";
  const TopologySection& t = r.topology;
  o << row("cells", fmt(t.cells)) << row("darts", fmt(t.darts)) << row("particles", fmt(t.particles))
    << row("edges", fmt(t.edges)) << row("boundary faces", fmt(t.boundaryFaces))
    << row("pieces", t.pieces > 1 ? "<span class='bad'>" + fmt(t.pieces) + " (pieces were cut free)</span>" : fmt(t.pieces))
    << row("pieces cut free and removed", flag(r.freedPieces.size()))
    << row("valid", fmt(t.valid)) << row("mass", fmt(t.massG, 6, "g"))
    << row("mass change (relative)", fmt(t.massRelativeChange(), 3));
  const StepTimeStats s = stepTimeStats(r.timing);
  o << row("step ms p50 / p99", fmt(s.p50) + " / " + fmt(s.p99))
    << row("step ms p99, cut / plain steps", fmt(s.p99Cut) + " / " + fmt(s.p99Plain));
  o << "</table></div></section>";
  return o.str();
}

std::string stageTable(const RunReport& r) {
  std::ostringstream o;
  o << "<section><h2>Stages</h2><table><tr><th>stage</th><th>ran</th><th>ms</th><th>note</th></tr>";
  for (const StageRecord& s : r.stages) {
    const auto ms = r.timing.stageMs.find(s.name);
    o << "<tr><td>" << htmlEscape(s.name) << "</td><td class='" << (s.ran ? "ran'>ran" : "skip'>skipped") << "</td><td>"
      << (ms != r.timing.stageMs.end() ? fmt(ms->second, 4) : "&ndash;") << "</td><td>" << htmlEscape(s.reason) << "</td></tr>";
  }
  o << "</table></section>";
  if (!r.warnings.empty()) {
    o << "<section><h2>Warnings</h2><ul class='warn'>";
    for (const std::string& w : r.warnings)
      o << "<li>" << htmlEscape(w) << "</li>";
    o << "</ul></section>";
  }
  return o.str();
}

} // namespace

std::string reportHtml(const RunReport& r, const std::string& outDir) {
  std::ostringstream o;
  const std::string title = r.scenario.name.empty() ? "run" : r.scenario.name;
  o << "<!doctype html><html lang='en'><head><meta charset='utf-8'><title>incise report: "
    << htmlEscape(title) << "</title><style>"
       "body{font:15px/1.45 system-ui,sans-serif;margin:0;background:#f5f6f8;color:#1d2330}"
       "header{background:#1d2330;color:#fff;padding:18px 32px}header h1{margin:0;font-size:22px}"
       "header p{margin:4px 0 0;color:#b8c0d0}main{padding:20px 32px;max-width:1240px}"
       ".cards{display:flex;gap:14px;flex-wrap:wrap}.card{background:#fff;border-radius:8px;padding:14px 18px;"
       "box-shadow:0 1px 3px #0002;min-width:150px}.card .v{font-size:28px;font-weight:600}.card .k{color:#5b6475;font-size:13px}"
       ".score .v{font-size:44px}.good{color:#1b7f3b}.mid{color:#b26a00}.bad{color:#b3261e}"
       "section{margin-top:22px}h2{font-size:17px;margin:0 0 8px}"
       "table{border-collapse:collapse;background:#fff;box-shadow:0 1px 3px #0002;border-radius:6px}"
       "th,td{padding:5px 12px;border-bottom:1px solid #e6e8ec;text-align:left;font-size:14px}th{color:#5b6475;font-weight:500}"
       ".grid2{display:grid;grid-template-columns:repeat(auto-fit,minmax(520px,1fr));gap:14px}"
       ".plot{background:#fff;border-radius:8px;box-shadow:0 1px 3px #0002;width:100%}"
       ".plot .pt{font-size:13px;font-weight:600;fill:#1d2330}.plot .tick{font-size:10px;fill:#5b6475}"
       ".plot .axis{font-size:11px;fill:#5b6475}.plot .grid{stroke:#eceef2}.plot .frame{fill:none;stroke:#c9ced8}"
       ".muted{color:#5b6475;fill:#5b6475}.frames{display:flex;gap:12px;flex-wrap:wrap}"
       "figure{margin:0;background:#fff;padding:8px;border-radius:8px;box-shadow:0 1px 3px #0002}"
       "figure img{display:block;max-width:380px;border-radius:4px}figcaption{font-size:13px;color:#5b6475;padding-top:4px}"
       ".ran{color:#1b7f3b}.skip{color:#8a909c}ul.warn li{color:#8a4b00}"
       "</style></head><body>";
  o << "<header><h1>" << htmlEscape(r.scenario.name) << "</h1><p>" << htmlEscape(r.scenario.description) << "</p></header><main>";
  o << headlineCards(r) << verdictAndKinematicsHtml(r) << keyFrameSection(r, outDir) << plotSection(r) << metricTables(r) << stateTables(r)
    << stageTable(r);
  o << "<p class='muted'>report.json schema " << kReportSchemaVersion << "</p></main></body></html>\n";
  return o.str();
}

} // namespace incise::scenarios
