// From a loaded volume to the dense field the mesher samples: classification, region of
// interest and resampling to the simulation spacing.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "incise/volumes/volume.h"

namespace incise::volumes {

/// One tissue class: voxels whose value lies in [minValue, maxValue] belong to it.
struct TissueRange {
  std::string name;   ///< "skin", "fat", ...
  float minValue = 0; ///< inclusive, volume units (HU or raw)
  float maxValue = 0; ///< inclusive
};

/// An axis-aligned box in world millimetres.
struct WorldBox {
  std::array<double, 3> min{0, 0, 0};
  std::array<double, 3> max{0, 0, 0};
};

/// A dense scalar field on a lattice of corner samples. Sample (x, y, z) is at
/// values[x + y*nx + z*nx*ny]; its world position is indexToWorld * (x, y, z, 1).
struct SampledField {
  std::array<int, 3> dims{0, 0, 0};       ///< corner samples along x, y, z (cells = dims - 1)
  std::array<double, 12> indexToWorld{};  ///< row-major 3x4 affine, lattice index -> world mm
  std::vector<float> values;              ///< the field in volume units
  std::vector<std::uint8_t> labels;       ///< tissue index per sample (255 = none); empty if no ranges
  float outsideValue = 0;                 ///< value assumed beyond the lattice (air)
  double cellSize() const;                ///< mean edge length of a lattice cell, mm
};

/// How to turn a volume into a sampled field.
struct FieldOptions {
  std::optional<double> spacingMm;   ///< resample to this cell size (mm); unset: the volume's own voxels
  std::optional<WorldBox> roi;       ///< crop to this world box (mm); unset: the whole volume
  std::vector<TissueRange> tissues;  ///< classification; empty: no labels
  std::int64_t maxSamples = 400'000'000; ///< refuse larger fields before allocating
};

/// Samples @p volume (trilinear) on the lattice the options describe. Without a spacing the
/// lattice is the voxel lattice itself (cropped to the ROI), transform and all; with a spacing
/// it is an axis-aligned world lattice of that step over the ROI (or the volume's bounds).
/// A one-sample border of outsideValue is added so that surfaces close at the field's edge.
/// Throws InputError for an empty ROI, a non-positive spacing or a field over maxSamples.
SampledField sampleField(const Volume& volume, const FieldOptions& options);

/// The field at a world point, trilinear between the eight samples of the lattice cell that
/// holds it. A point whose cell is not wholly inside the lattice (lattice coordinate below 0
/// or at least dims - 1 on some axis), a non-finite point or a degenerate field gives
/// field.outsideValue.
/// @param[in] field the lattice; values laid out as SampledField describes
/// @param[in] world the point, world mm
/// @return the interpolated value, volume units
float sampleAt(const SampledField& field, const std::array<double, 3>& world);

/// The world-space bounding box of the volume's voxel centres.
WorldBox worldBounds(const Volume& volume);

} // namespace incise::volumes
