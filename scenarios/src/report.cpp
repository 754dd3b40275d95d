// report.json: the one writer of a RunReport.

#include "incise/scenarios/report.h"

#include <algorithm>
#include <cmath>

namespace incise::scenarios {
namespace {

using nlohmann::json;

/// A number for JSON: null when not finite.
json num(double v) { return std::isfinite(v) ? json(v) : json(); }

/// The p-quantile (nearest rank) of @p v, 0 when empty.
double percentile(std::vector<double> v, double p) {
  if (v.empty())
    return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, std::size_t(std::ceil(p * double(v.size())) - 1));
  return v[i];
}

json toJson(const StabilitySection& s) {
  const engine::StabilityCounters& c = s.counters;
  json j = {{"nan_count", c.nanCount},
            {"inverted_clusters", c.invertedClusters},
            {"cluster_fits", c.clusterFits},
            {"degenerate_clusters", c.degenerateClusters},
            {"pseudo_inverse_clamps", c.pseudoInverseClamps},
            {"speed_limit_hits", c.speedLimitHits},
            {"particle_substeps", c.particleSubsteps},
            {"max_speed_mm_s", num(c.maxSpeed)},
            {"kinetic_energy_g_mm2_s2", num(c.kineticEnergy)},
            {"elastic_energy_g_mm2_s2", num(c.elasticEnergy)},
            {"energy_drift_g_mm2_s2", num(c.energyDrift)},
            {"residual_max", num(c.maxResidual)},
            {"steps_rerun", c.stepsRerun},
            {"reclusterings", c.reclusterings},
            {"clusters", s.clusters},
            {"memberships", s.memberships},
            {"plastic_stage_ran", c.plasticStageRan}};
  if (s.stopped) {
    j["stopped"] = {{"step", s.stopped->step}, {"reason", s.stopped->reason}};
    if (!s.stopped->check.empty()) {
      j["stopped"]["check"] = s.stopped->check;
      j["stopped"]["value"] = num(s.stopped->value);
      j["stopped"]["limit"] = s.stopped->limit;
      j["stopped"]["fix"] = s.stopped->fix;
    }
  }
  json checks = json::object();
  for (const StabilitySection::Check& k : s.plausibility)
    checks[k.name] = {{"value", num(k.value)}, {"limit", k.limit}, {"step", k.step}};
  j["plausibility"] = checks;
  return j;
}

json toJson(const RenderSection& r) {
  json j = {{"frames", r.frames},
            {"width", r.width},
            {"height", r.height},
            {"topology_uploads", r.topologyUploads},
            {"gl", r.gl},
            {"color_mode", r.colorMode},
            {"warnings", r.warnings},
            {"video", r.video ? json(*r.video) : json()}};
  if (!r.videoNote.empty())
    j["video_note"] = r.videoNote;
  json keys = json::array();
  for (const KeyFrame& k : r.keyFrames)
    keys.push_back({{"label", k.label}, {"frame", k.frame}});
  j["key_frames"] = keys;
  return j;
}

json toJson(const TimingSection& t) {
  const StepTimeStats s = stepTimeStats(t);
  json j;
  j["wall_s"] = t.wallS;
  j["stage_ms"] = json::object();
  for (const auto& [k, v] : t.stageMs)
    j["stage_ms"][k] = v;
  j["steps"] = t.stepMs.size();
  j["step_ms_p50"] = s.p50;
  j["step_ms_p99"] = s.p99;
  j["cut_steps"] = s.cutSteps;
  j["step_ms_p99_cut"] = s.p99Cut;
  j["step_ms_p99_plain"] = s.p99Plain;
  j["step_ms"] = t.stepMs;
  j["step_cut"] = t.stepCut;
  j["threads"] = t.threads;
  if (t.renderFrameMsMean > 0 || t.pngFlushMs > 0) {
    j["render_frame_ms_mean"] = t.renderFrameMsMean;
    j["png_flush_ms"] = t.pngFlushMs;
  }
  return j;
}

} // namespace

const char* const kScoreFormula =
    "100*(0.30*completeness + 0.20*precision + 0.20*(1-min(1,mean/tol)) + "
    "0.20*(1-min(1,mean|depth error|/tol)) + 0.10*(1-min(1,damage/planned area))); "
    "0 for no cut; at most 40 if a no-go structure was touched";

UncutArea uncutArea(const SurfaceDistance& fidelity) {
  const DirectedDistance& swept = fidelity.referenceToAchieved;
  UncutArea u;
  u.areaMm2 = std::max(0.0, swept.areaMm2 - swept.areaWithinFixedMm2);
  u.fraction = swept.areaMm2 > 0 ? u.areaMm2 / swept.areaMm2 : 0.0;
  return u;
}

StepTimeStats stepTimeStats(const TimingSection& t) {
  StepTimeStats s;
  std::vector<double> cut, plain;
  for (std::size_t i = 0; i < t.stepMs.size(); ++i)
    (i < t.stepCut.size() && t.stepCut[i] ? cut : plain).push_back(t.stepMs[i]);
  s.p50 = percentile(t.stepMs, 0.5);
  s.p99 = percentile(t.stepMs, 0.99);
  s.p99Cut = percentile(cut, 0.99);
  s.p99Plain = percentile(plain, 0.99);
  s.cutSteps = cut.size();
  s.plainSteps = plain.size();
  return s;
}

json toJson(const RunReport& r) {
  json j;
  j["schema_version"] = kReportSchemaVersion;
  j["complete"] = r.completeness.complete;
  j["stable"] = r.completeness.stable;
  j["steps_planned"] = r.completeness.stepsPlanned;
  j["steps_done"] = r.completeness.stepsDone;
  if (r.completeness.stopSignal != 0) {
    j["stopped_by"] = r.completeness.stopSignal == 2 ? "SIGINT" : "SIGTERM";
  }
  j["scenario"] = {{"name", r.scenario.name},
                   {"description", r.scenario.description},
                   {"file", r.scenario.file},
                   {"volume", r.scenario.volume}};
  const VolumeSection& v = r.volume;
  j["volume"] = {{"dims", v.dims},         {"spacing_mm", v.spacingMm},
                 {"units", v.units},       {"lattice", v.lattice},
                 {"cell_size_mm", v.cellSizeMm}};
  if (v.cropMm)
    j["volume"]["crop_mm"] = *v.cropMm;
  j["score"] = r.score ? json(*r.score) : json();
  if (r.score)
    j["score_formula"] = kScoreFormula;
  const CutSection& c = r.cut;
  json cut = {{"mode", c.mode},
              {"split_cells", c.splitCells},
              {"dissociated_faces", c.dissociatedFaces},
              {"unsupported_cells", c.unsupportedCells},
              {"sliver_cells", c.sliverCells},
              {"follow_tissue", c.followTissue},
              {"achieved_area_mm2", c.achievedAreaMm2},
              {"swept_area_in_tissue_mm2", c.sweptAreaInTissueMm2}};
  if (c.followTissue) {
    cut["rest_shift_max_mm"] = c.restShiftMaxMm;
    cut["rest_unsettled_points"] = c.restUnsettled;
  }
  if (c.fidelity) {
    const UncutArea u = uncutArea(*c.fidelity);
    cut["fidelity"] = toJson(*c.fidelity);
    cut["fidelity"]["uncut_area_mm2"] = u.areaMm2;
    cut["fidelity"]["uncut_fraction"] = u.fraction;
  }
  if (c.accuracy)
    cut["accuracy"] = toJson(*c.accuracy);
  j["cut"] = cut;
  if (r.excision)
    j["excision"] = {{"removed_cells", r.excision->removedCells},
                     {"removed_volume_mm3", r.excision->removedVolumeMm3},
                     {"removed_mass_g", r.excision->removedMassG}};
  if (r.collision) {
    const CollisionSection& k = *r.collision;
    j["collision"] = {{"steps", k.steps},
                      {"max_contacts", k.maxContacts},
                      {"crossings_caught", k.crossings},
                      {"max_penetration_mm", k.maxPenetrationMm},
                      {"edge_pushes", k.edgePushes},
                      {"triangle_pushes", k.trianglePushes},
                      {"wall_contacts", k.wallContacts},
                      {"wall_max_penetration_mm", k.wallMaxPenetrationMm}};
  }
  json forces = json::array();
  for (const InstrumentForceSection& f : r.instrumentForces) {
    json e = {{"name", f.name},       {"type", f.type},         {"peak_n", f.peakN},
              {"peak_at_s", f.peakAtS}, {"mean_n", f.meanN}, {"time_s", f.timeS}, {"force_n", f.forceN}};
    if (f.type == "forceps") {
      e["grasped_particles"] = f.graspedParticles;
      e["closed_at_s"] = f.closedAtS ? json(*f.closedAtS) : json();
      e["opened_at_s"] = f.openedAtS ? json(*f.openedAtS) : json();
    }
    forces.push_back(std::move(e));
  }
  if (!r.instrumentForces.empty())
    j["instrument_forces"] = forces;
  if (r.boundary) {
    const BoundarySection& b = *r.boundary;
    j["boundary"] = {{"anatomical", b.anatomical},
                     {"held_particles", b.heldParticles()},
                     {"scenario_pin_particles", b.scenarioPinParticles},
                     {"crop_face_particles", b.cropFaceParticles},
                     {"crop_faces", b.cropFaces},
                     {"rigid_particles", b.rigidParticles},
                     {"bone_gap_particles", b.boneGapParticles},
                     {"support_particles", b.supportParticles}};
  }
  json freed = json::array();
  for (const FreedPiece& f : r.freedPieces)
    freed.push_back({{"time_s", f.timeS}, {"cells", f.cells}, {"volume_mm3", f.volumeMm3}, {"mass_g", f.massG}});
  j["pieces_removed"] = freed;
  if (r.wound) {
    const WoundSection& w = *r.wound;
    j["wound"] = {{"stations", w.stations}, {"gape_mean_mm", w.meanMm}, {"gape_max_mm", w.maxMm},
                  {"gape_mid_mm", w.midMm}, {"arc_mm", w.arcMm}, {"gape_mm", w.gapeMm},
                  {"sag_p95_mm", w.sagP95Mm}, {"sag_max_mm", w.sagMaxMm}, {"sag_vertices", w.sagVertices}};
  }
  const TopologySection& t = r.topology;
  j["topology"] = {{"cells", t.cells},
                   {"darts", t.darts},
                   {"particles", t.particles},
                   {"edges", t.edges},
                   {"boundary_faces", t.boundaryFaces},
                   {"pieces", t.pieces},
                   {"valid", t.valid},
                   {"mass_g", t.massG},
                   {"mass_initial_g", t.massInitialG},
                   {"mass_relative_change", t.massRelativeChange()}};
  if (r.stability)
    j["stability"] = toJson(*r.stability);
  if (r.render)
    j["render"] = toJson(*r.render);
  json stages = json::array();
  for (const StageRecord& s : r.stages) {
    json e = {{"name", s.name}, {"ran", s.ran}};
    if (!s.reason.empty())
      e["reason"] = s.reason;
    stages.push_back(e);
  }
  j["stages"] = stages;
  j["timing"] = toJson(r.timing);
  j["warnings"] = r.warnings;
  // The first instrument's kinematics under "kinematics" (what criteria name), all of them in a list.
  if (!r.kinematics.empty()) {
    j["kinematics"] = toJson(r.kinematics.front());
    j["kinematics_all"] = nlohmann::json::array();
    for (const KinematicsSection& k : r.kinematics)
      j["kinematics_all"].push_back(toJson(k));
  }
  if (r.verdict)
    j["verdict"] = toJson(*r.verdict);
  return j;
}

} // namespace incise::scenarios
