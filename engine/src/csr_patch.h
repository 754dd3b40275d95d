// Replacing some rows of a CSR array in one linear pass (untouched rows are copied as they
// are), for the body's cell lists; and room and first-touch helpers for the whole-body
// buffers that topology changes write, so a cut step neither reallocates nor faults in pages.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace incise::engine::detail {

/// Rewrites CSR (@p ioOffsets, @p ioData) to @p rowCount rows: row r becomes newRows[k] when
/// replacedRows[k] == r, else keeps its old content (rows past the old count start empty).
/// @param[in]     rowCount      rows after the patch (>= the old count)
/// @param[in]     replacedRows  sorted, unique row ids
/// @param[in]     newRows       the replacement of each, same order
/// @param[in,out] ioOffsets     size rows + 1
/// @param[in,out] ioData        entries
/// @param[in,out] ioSpareOffsets, ioSpareData  buffers written and swapped in (the old arrays
///                become the spares): kept between calls, they spare the fresh pages a new
///                allocation of this size would fault in
template <class T>
void patchCsr(std::size_t rowCount, const std::vector<std::uint32_t>& replacedRows,
              const std::vector<std::vector<T>>& newRows, std::vector<std::uint32_t>& ioOffsets,
              std::vector<T>& ioData, std::vector<std::uint32_t>& ioSpareOffsets,
              std::vector<T>& ioSpareData) {
  const std::size_t oldRows = ioOffsets.size() - 1;
  std::size_t total = ioData.size();
  for (const auto& r : newRows) total += r.size();
  std::vector<std::uint32_t>& offsets = ioSpareOffsets;
  offsets.assign(rowCount + 1, 0);
  std::vector<T>& data = ioSpareData;
  data.clear();
  if (data.capacity() < total) data.reserve(total + total / 4);
  std::size_t k = 0;
  std::size_t r = 0;
  while (r < rowCount) {
    if (k < replacedRows.size() && replacedRows[k] == r) {
      data.insert(data.end(), newRows[k].begin(), newRows[k].end());
      offsets[r + 1] = static_cast<std::uint32_t>(data.size());
      ++k;
      ++r;
      continue;
    }
    // A run of untouched rows: one block copy.
    const std::size_t stop = std::min(rowCount, k < replacedRows.size() ? std::size_t(replacedRows[k]) : rowCount);
    const std::size_t copyStop = std::min(stop, oldRows);
    if (r < copyStop) {
      const std::uint32_t base = ioOffsets[r];
      const std::uint32_t shift = static_cast<std::uint32_t>(data.size()) - base;
      data.insert(data.end(), ioData.begin() + ioOffsets[r], ioData.begin() + ioOffsets[copyStop]);
      for (std::size_t q = r; q < copyStop; ++q) offsets[q + 1] = ioOffsets[q + 1] + shift;
      r = copyStop;
    }
    for (; r < stop; ++r) offsets[r + 1] = static_cast<std::uint32_t>(data.size());
  }
  ioOffsets.swap(offsets);
  ioData.swap(data);
}

/// Gives the array in use the same room as its spare: the two are swapped by every patch, so
/// without it the second cut step would reallocate (and fault in) a whole array.
template <class T>
void reserveRoom(std::vector<T>& v) {
  v.reserve(v.size() + v.size() / 4 + 64);
}

/// Gives @p v room for @p n elements and touches its pages now (construction time), so the
/// first cut step does not pay their faults.
template <class T>
void prewarm(std::vector<T>& v, std::size_t n) {
  v.resize(n);
  // resize() leaves Eigen vectors uninitialised, so it would not touch their pages: write one
  // byte a page.
  char* bytes = reinterpret_cast<char*>(v.data());
  for (std::size_t b = 0; b < n * sizeof(T); b += 4096)
    static_cast<volatile char*>(bytes)[b] = 0;
  v.clear();
}

/// Buffers that patchCsr writes into and swaps with the patched arrays.
template <class T>
struct CsrSpare {
  std::vector<std::uint32_t> offsets;
  std::vector<T> data;
};

} // namespace incise::engine::detail
