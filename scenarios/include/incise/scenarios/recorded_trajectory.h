// Recorded instrument motion: a tracked or haptic scalpel's poses read from a CSV or JSON
// file, registered into the scenario's world frame, checked row by row and turned into the
// keyframes of a linear Trajectory (every usable sample a keyframe, so no sample is skipped:
// the sweep is split at every keyframe and the cut between two samples is the surface the
// edge sweeps between both).
//
// CSV: a header row naming the columns, then one sample a row, comma separated; lines starting
// with '#' are comments. Columns (case-insensitive, any order):
//   time   `t`, `time` or `time_s` (s)
//   tip    `x`, `y`, `z` or `tip_x`, `tip_y`, `tip_z` (the file's length unit)
//   orientation, one of
//          `qw`, `qx`, `qy`, `qz`: the rotation of the rest blade (direction (0, 0, -1), normal
//          +y, as `rotation` keyframes use), unit length;
//          `dx`, `dy`, `dz`, `nx`, `ny`, `nz`: heel-to-tip direction and blade-plane normal.
// Other columns are ignored (a warning names them).
// JSON: {"samples": [{"t": s, "tip": [x, y, z], "quaternion": [w, x, y, z]} ...]} (or the
// array alone), orientation as "quaternion" or as "direction" and "normal".
//
// Jitter. A tracker's noise and a hand's tremor move the blade back and forth by a fraction of
// a millimetre. The poses pass through a play operator (backlash) before they become keyframes:
// the tip follows a sample only by what lies beyond jitterMm / 2 along each world axis, the
// orientation only by the rotation beyond the angle that moves the edge's far end by
// jitterMm / 2. So back-and-forth below jitterMm leaves the blade still (it sweeps nothing
// new), and a steady motion passes with a lag of at most jitterMm / 2 per axis. A run of equal
// filtered poses keeps its first and last keyframe, so a pause stays a pause.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "incise/scenarios/trajectory.h"

namespace incise::scenarios {

/// How a recorded file is read (the scenario's `trajectory` section).
struct RecordedSpec {
  std::string file;             ///< resolved path
  std::string fileAsWritten;    ///< as in the scenario, for messages
  double mmPerUnit = 1.0;       ///< 1 (`units: mm`) or 1000 (`units: m`)
  bool unitsGiven = false;      ///< `units` was set: no metres guess
  Eigen::Isometry3d trackerToWorld = Eigen::Isometry3d::Identity(); ///< mm to mm, rigid
  double jitterMm = 0.1;        ///< dead band of the play operator, mm (>= 0; 0 keeps every sample as it is)
  double startS = 0.0;          ///< simulated time of the first sample, s (>= 0)
  double gapS = 0.1;            ///< a step between samples longer than this (and 10x the median) is reported
};

/// The file as read, and what was kept.
struct RecordedTrajectory {
  std::vector<Keyframe> keyframes;   ///< world frame, start at startS, strictly increasing t
  std::vector<std::size_t> keyRows;  ///< the file row (CSV line, JSON sample index + 1) of each keyframe
  std::size_t samples = 0;           ///< data rows in the file
  std::size_t skippedRows = 0;       ///< rows with NaN (or empty) values, or a repeated time
  std::size_t heldSamples = 0;       ///< samples that left the filtered pose where it was
  double durationS = 0;              ///< last minus first usable time, s
  std::vector<std::string> warnings; ///< "file:row: ..." findings that leave the file usable
};

/// Reads, checks, registers and filters a recorded trajectory. @p edge sets the angle of the
/// orientation's dead band. Throws InputError naming the file and row (and the fix) when the file cannot be
/// used: missing or wrong columns, a field that is not a number, time going backwards, a
/// quaternion that is not unit length (beyond 1 %), a zero direction or a normal parallel to
/// it, positions that look like metres, fewer than two usable rows, or more than half the
/// rows unusable.
RecordedTrajectory readRecordedTrajectory(const RecordedSpec& spec, const BladeEdge& edge);

/// The rigid transform (rotation and translation, no scale) that maps @p from onto @p to in
/// the least-squares sense (Kabsch, through Eigen's SVD, reflection excluded).
/// @param[in]  from,to   corresponding points (same size, >= 3, not all on one line)
/// @param[out] rmsMm     root-mean-square residual of the fit (the fiducial registration error)
/// @throws std::invalid_argument for fewer than 3 pairs, different sizes or collinear points
Eigen::Isometry3d rigidFit(const std::vector<Eigen::Vector3d>& from,
                           const std::vector<Eigen::Vector3d>& to, double& rmsMm);

/// Checks that the 4x4 matrix @p m (row-major) is a rigid transform: last row 0 0 0 1, the 3x3
/// part orthonormal within 1e-3 and not a reflection. Returns "" when it is, else the problem.
std::string rigidMatrixProblem(const Eigen::Matrix4d& m);

/// Warnings for the keyframes of @p trajectory whose blade tip lies outside @p bounds (world
/// mm; the run passes the volume grown by the blade's length, so a blade held above the
/// tissue is no finding), naming the first few rows of @p rows (the keyframes' file rows).
std::vector<std::string> posesOutside(const Trajectory& trajectory, const std::vector<std::size_t>& rows,
                                      const std::string& file, const Aabb& bounds);

} // namespace incise::scenarios
