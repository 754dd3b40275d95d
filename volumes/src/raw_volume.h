// Private helpers shared by the readers: the decoded-but-not-converted voxel buffer, the
// conversion into a sparse FloatGrid, and small parsing and file utilities.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "incise/volumes/volume.h"
#include "volume_grid.h"

namespace incise::volumes::detail {

/// On-disk sample types the readers understand.
enum class SampleType { u8, i8, i16, u16, i32, u32, f32, f64 };

/// Bytes per sample of @p t.
int sampleSize(SampleType t);
/// "uint8", "int16", ... as stored in VolumeInfo::dataType.
const char* sampleTypeName(SampleType t);

/// One volume's voxels exactly as the file stores them (the only dense copy a reader holds),
/// plus the geometry in world (RAS) millimetres.
/// Voxel (i, j, k) starts at byte ((k*dims[1] + j)*dims[0] + i) * sampleSize(type).
struct RawVolume {
  std::array<int, 3> dims{0, 0, 0};          ///< voxels along i, j, k
  SampleType type = SampleType::u8;          ///< on-disk sample type
  bool swapBytes = false;                    ///< file byte order differs from this machine's
  std::vector<unsigned char> bytes;          ///< dims product * sampleSize(type) bytes
  double slope = 1.0;                        ///< value = slope * stored + intercept
  double intercept = 0.0;                    ///< volume units
  std::array<double, 16> indexToWorld{};     ///< row-major 4x4, index -> world (RAS) mm
  VolumeInfo info;                           ///< source, format, modality, warnings so far
};

/// Throws InputError unless dims are positive and their product is within the limit.
/// @return the voxel count
std::int64_t checkDims(const std::string& path, const std::array<std::int64_t, 3>& dims,
                       const ReadOptions& options);

/// Sane limits for a header's geometry, in mm: outside them the header is corrupt.
constexpr double kMinSpacingMm = 1e-4;
constexpr double kMaxSpacingMm = 1e4;
constexpr double kMaxOriginMm = 1e6;

/// Validates the matrix (finite, non-singular, spacing within kMinSpacingMm..kMaxSpacingMm,
/// origin within kMaxOriginMm), fills the geometry fields of @p info (leftHanded included)
/// and returns an OpenVDB transform for it. Throws InputError naming @p path.
openvdb::math::Transform::Ptr makeTransform(const std::string& path,
                                            const std::array<double, 16>& indexToWorld,
                                            VolumeInfo& info);

/// Converts @p raw into a sparse grid (background = the smallest finite value), counting and
/// warning about non-finite voxels. Frees the raw bytes as soon as the grid is built.
Volume buildVolume(RawVolume&& raw);

/// Builds a volume from a voxel functor value(i, j, k) with the given geometry; used by the
/// phantoms and the DICOM reader. The functor is called twice per voxel in i-fastest order.
template <class F>
Volume buildVolumeFromFunction(VolumeInfo info, const std::array<double, 16>& indexToWorld,
                               F&& value);

/// Decides whether values look like Hounsfield units (also used by inspect).
/// @param[in] airFraction fraction of voxels in [-1100, -900]
bool looksLikeHounsfield(const std::string& modality, double minValue, double maxValue,
                         double airFraction);

/// Multiplies two row-major 4x4 matrices: a * b.
std::array<double, 16> mul4(const std::array<double, 16>& a, const std::array<double, 16>& b);
/// Negates world x and y: converts an LPS matrix to RAS (and back).
void lpsToRas(std::array<double, 16>& m);

// --- text and file helpers ---
std::string trim(const std::string& s);
/// @p s with every byte that is not part of a well-formed UTF-8 sequence replaced by '?':
/// file headers (DICOM strings above all) may hold any bytes, and JSON output needs UTF-8.
std::string validUtf8(const std::string& s);
std::string lower(std::string s);
/// Parses every whitespace/comma separated number in @p s; throws InputError naming @p what.
std::vector<double> parseNumbers(const std::string& path, const std::string& what,
                                 const std::string& s);
/// The first number of @p s as an integer in [lo, hi]; throws InputError naming @p path and
/// @p what when the field is empty, not a whole number or out of range.
std::int64_t parseInteger(const std::string& path, const std::string& what, const std::string& s,
                          std::int64_t lo, std::int64_t hi);
/// @p v (a size read from a header) as a voxel count along one axis; throws InputError naming
/// @p what unless it is a whole number in [1, 2^31).
std::int64_t toDim(const std::string& path, const std::string& what, double v);
/// Size of the file in bytes; throws InputError if it cannot be opened.
std::uint64_t fileSizeOf(const std::string& path);
/// zlib's largest compression ratio is about 1032:1, so @p packedBytes of deflate data can
/// hold at most this many bytes; a header declaring more is refused before allocation.
std::uint64_t maxInflatedSize(std::uint64_t packedBytes);
/// Bytes a reader allocates at once for data it has not seen yet; larger buffers grow as the
/// compressed stream delivers bytes, so a lying header costs no more than the real data.
constexpr std::size_t kGrowChunk = std::size_t(64) << 20;
/// The whole file (or the part from @p offset) in memory; throws InputError if missing.
std::vector<unsigned char> readFileBytes(const std::string& path, std::uint64_t offset = 0);
/// Inflates zlib or gzip data and appends exactly @p expected bytes to @p out, growing it as
/// the data arrives (never more than kGrowChunk ahead of what was inflated); throws
/// InputError on short or corrupt data (naming @p path), and when more data follows than the
/// header describes (unless @p allowExtra).
void inflateAppend(const std::string& path, const unsigned char* in, std::size_t inSize,
                   std::vector<unsigned char>& out, std::size_t expected, bool allowExtra = false);
/// "header says 64x64x93 int16 (761856 bytes)".
std::string describeSize(const std::array<int, 3>& dims, SampleType t);
/// Resolves a data file named in a header relative to the header's folder.
std::string relativeTo(const std::string& headerPath, const std::string& file);
/// Expands a printf pattern such as "slice%03d.raw" for one index.
std::string formatPattern(const std::string& path, const std::string& pattern, long index);

/// Where a header's voxel data lies (MetaImage and NRRD).
struct DataFiles {
  std::vector<std::string> files; ///< one or more files, read in order and concatenated
  std::int64_t byteSkip = 0;      ///< bytes to skip in each file; -1: the data ends the file
  int lineSkip = 0;               ///< text lines to skip before byteSkip
  bool compressed = false;        ///< zlib or gzip stream
  bool attached = false;          ///< the data follows the header in the same file
  bool allowExtra = false;        ///< more data than one volume is fine (4-D: first volume)
};
/// Fills raw.bytes with the dims * sampleSize(type) bytes @p where describes. Every file's
/// size is checked against the header before anything is allocated (compressed data grows as
/// it inflates), with errors that name the file and compare the header's size with the file.
void readDataFiles(const std::string& headerPath, const DataFiles& where, RawVolume& raw);

// --- readers (each in its own source file) ---
Volume readNifti(const std::string& path, const ReadOptions& options);
Volume readMetaImage(const std::string& path, const ReadOptions& options);
Volume readNrrd(const std::string& path, const ReadOptions& options);
Volume readDicom(const std::string& pathAndQuery, const ReadOptions& options);
Volume readVdb(const std::string& path, const ReadOptions& options);
/// True if the file carries the DICOM "DICM" marker at byte 128.
bool hasDicomMarker(const std::string& path);

} // namespace incise::volumes::detail

#include "raw_volume_impl.h"
