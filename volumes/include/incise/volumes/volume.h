// A medical volume in memory: a sparse OpenVDB float grid plus what the file said about it.
//
// Index space is the file's voxel lattice (i fastest, then j, then k). The grid's transform
// maps index coordinates to scanner world coordinates in millimetres, orientation and shear
// included. Voxel values are HU for CT (after rescale slope/intercept) or raw scanner units.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>

namespace incise::volumes {

/// What a reader learnt from the file, beside the voxels.
struct VolumeInfo {
  std::string source;                       ///< path or phantom spec it came from
  std::string format;                       ///< "nifti", "metaimage", "nrrd", "dicom", "vdb", "phantom"
  std::array<int, 3> dims{0, 0, 0};         ///< voxels along i, j, k
  std::array<double, 3> spacing{1, 1, 1};   ///< mm between voxel centres along i, j, k (> 0)
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1}; ///< row-major 3x3, columns are the unit i, j, k axes in world
  std::array<double, 3> origin{0, 0, 0};    ///< world position (mm) of voxel (0,0,0)'s centre
  std::array<double, 16> indexToWorld{};    ///< row-major 4x4 affine, index -> world mm (shear kept)
  std::string dataType;                     ///< on-disk sample type: "int16", "uint8", "float32", ...
  std::string units;                        ///< "HU" or "raw"
  std::string modality;                     ///< "CT", "MR" or "" when the file does not say
  float background = 0.0f;                  ///< the air value used for inactive voxels
  std::int64_t nonFiniteVoxels = 0;         ///< NaN or Inf voxels, treated as background
  std::vector<std::string> warnings;        ///< things the user should know (uneven slices, ...)
};

/// A loaded volume. Only voxels that differ from the background are active in the grid.
struct Volume {
  openvdb::FloatGrid::Ptr grid; ///< never null after a successful read
  VolumeInfo info;
};

/// Limits a reader checks before it allocates.
struct ReadOptions {
  std::int64_t maxVoxels = 1'000'000'000; ///< refuse larger volumes (raise with --max-voxels)
};

/// Reads a volume from a file, a DICOM directory or a built-in phantom spec ("phantom:...").
/// The format comes from the extension (.nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr, .vdb) or,
/// for a directory, DICOM. Throws incise::InputError naming the file, the problem and the fix.
Volume readVolume(const std::string& pathOrSpec, const ReadOptions& options = {});

/// Writes a volume as an OpenVDB file (grid plus metadata so readVolume restores VolumeInfo).
/// The file appears atomically (temporary name, then rename).
void writeVdb(const Volume& volume, const std::string& path);

} // namespace incise::volumes
