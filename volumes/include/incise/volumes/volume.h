// A medical volume in memory: a sparse OpenVDB float grid plus what the file said about it.
//
// Index space is the file's voxel lattice (i fastest, then j, then k). The grid's transform
// maps index coordinates to scanner world coordinates in millimetres, orientation and shear
// included. Voxel values are HU for CT (after rescale slope/intercept) or raw scanner units.
//
// World frame: NIfTI's RAS+ "scanner" frame in millimetres: +x towards the patient's right,
// +y anterior, +z superior (nifti1.h). Each format maps into it as follows:
//   - NIfTI: the file's sform (sform_code > 0), else qform (qform_code > 0), else pixdim on
//     the axes; kept as is (a qform/sform disagreement is a warning, the sform wins).
//   - DICOM, MetaImage (ITK) and NRRD "left-posterior-superior": LPS, converted to RAS by
//     negating x and y. NRRD "left-anterior-superior" negates x; "3D-left-handed" negates y
//     (a mirror); "right-anterior-superior", "scanner-xyz" and "3D-right-handed" are kept.
// The grid's transform is an AffineMap of the full 4x4 matrix (shear such as a gantry tilt
// is kept), so grid->transform().indexToWorld(ijk) == VolumeInfo::indexToWorld * ijk
// (the grid itself is reached through volumes/src/volume_grid.h, inside volumes/ only).
//
// Background: the smallest finite value in the volume (air for CT, usually 0 for MR); only
// voxels that differ from it are active. NaN/Inf voxels are counted in nonFiniteVoxels, set
// to the background and reported in warnings.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace incise::volumes {

/// The voxels of a Volume: an openvdb::FloatGrid, defined in volumes/src/volume_grid.h so
/// that no public header of volumes/ includes OpenVDB.
struct VolumeGrid;

/// What a reader learnt from the file, beside the voxels.
struct VolumeInfo {
  std::string source;                       ///< path or phantom spec it came from
  std::string format;                       ///< "nifti", "metaimage", "nrrd", "dicom", "vdb", "phantom"
  std::array<int, 3> dims{0, 0, 0};         ///< voxels along i, j, k
  std::array<double, 3> spacing{1, 1, 1};   ///< mm between voxel centres along i, j, k (> 0)
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1}; ///< row-major 3x3, columns are the unit i, j, k axes in world
  std::array<double, 3> origin{0, 0, 0};    ///< world position (mm) of voxel (0,0,0)'s centre
  std::array<double, 16> indexToWorld{};    ///< row-major 4x4 affine, index -> world mm (shear kept)
  /// The index-to-world matrix mirrors (its 3x3 part has a negative determinant: NIfTI
  /// qfac -1, NRRD 3D-left-handed, ...). A surface extracted in index space and mapped to
  /// world then has its winding reversed, so a mesher must flip its triangles to keep
  /// normals pointing outwards.
  bool leftHanded = false;
  std::string dataType;                     ///< on-disk sample type: "int16", "uint8", "float32", ...
  std::string units;                        ///< "HU" or "raw"
  std::string modality;                     ///< "CT", "MR" or "" when the file does not say
  float background = 0.0f;                  ///< the air value used for inactive voxels
  std::int64_t nonFiniteVoxels = 0;         ///< NaN or Inf voxels, treated as background
  std::vector<std::string> warnings;        ///< things the user should know (uneven slices, ...)
};

/// A loaded volume. Only voxels that differ from the background are active in its grid.
/// The grid is opaque outside volumes/: pass the volume to the functions of volumes/ (the
/// grid is never null after a successful read). Copies share the grid.
struct Volume {
  VolumeInfo info;

private:
  friend struct VolumeGrid;
  std::shared_ptr<const VolumeGrid> grid_; ///< null until a reader gives the volume its voxels
};

/// Limits a reader checks before it allocates.
struct ReadOptions {
  std::int64_t maxVoxels = 1'000'000'000; ///< refuse larger volumes (raise with --max-voxels)
  /// Decode DICOM (GDCM) and .vdb (OpenVDB) files in a child process, so that a decoder
  /// that aborts or corrupts memory on a damaged file gives an InputError instead of a crash.
  /// Costs one fork per read (a few ms); turn off only for trusted files.
  bool isolateDecoders = true;
  /// With isolateDecoders, a decode still running after this many seconds is stopped and
  /// the read fails with an InputError (a damaged file can make a decoder loop); 0: no limit.
  int decoderTimeoutSeconds = 300;
};

/// Reads a volume from a file, a DICOM directory or a built-in phantom spec ("phantom:...").
/// The format comes from the extension (.nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr, .vdb) or,
/// for a directory, DICOM (".dcm" or a "DICM" marker: a single DICOM file, one slice or a
/// multi-frame image). "folder?series=UID" picks one series when a folder holds several
/// (otherwise the largest is read and the others are listed in a warning).
/// Throws incise::InputError naming the file, the problem and the fix.
Volume readVolume(const std::string& pathOrSpec, const ReadOptions& options = {});

/// Writes a volume as an OpenVDB file (grid plus metadata so readVolume restores VolumeInfo).
/// The file appears atomically (temporary name, then rename). VolumeInfo is stored as JSON in
/// the grid metadata "incise_volume_info"; reading it back restores every field as written
/// (source and format name the original volume). A VDB file without that metadata is read as
/// format "vdb", with index (0,0,0) at the corner of its active bounding box.
void writeVdb(const Volume& volume, const std::string& path);

} // namespace incise::volumes
