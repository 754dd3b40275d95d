// Where each row of a table lives in a set of parallel flat arrays, with room for rows to be
// rewritten in place. A row is the run [begin(r), end(r)) of every array; a row rewritten with
// no more entries than its room stays where it is, a longer one moves to the end of the
// arrays with some headroom. Replacing a few rows then costs those rows, not a copy of the
// whole table (the point of it: the solver patches a handful of rows on every cut).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace incise::engine {

class RowSlots {
public:
  /// A compact layout: row r gets offsets[r] .. offsets[r + 1] (a CSR offsets array, size
  /// rows + 1) and no room beyond it.
  void assignCompact(const std::vector<std::uint32_t>& offsets) {
    const std::size_t rows = offsets.empty() ? 0 : offsets.size() - 1;
    begin_.assign(offsets.begin(), offsets.begin() + static_cast<std::ptrdiff_t>(rows));
    end_.assign(offsets.begin() + 1, offsets.end());
    room_ = end_;
    extent_ = offsets.empty() ? 0 : offsets.back();
    used_ = extent_;
  }
  /// Appends empty rows (with no room) up to @p rows in all.
  void growRows(std::size_t rows) {
    if (rows <= begin_.size()) return;
    const auto at = static_cast<std::uint32_t>(extent_);
    begin_.resize(rows, at);
    end_.resize(rows, at);
    room_.resize(rows, at);
  }
  /// Sets row @p r to @p n entries and returns where they start: in place when they fit its
  /// room, else at the end of the arrays (extent() grows; the caller resizes its arrays).
  std::uint32_t place(std::size_t r, std::uint32_t n) {
    used_ = used_ - (end_[r] - begin_[r]) + n;
    if (begin_[r] + n > room_[r]) {
      begin_[r] = static_cast<std::uint32_t>(extent_);
      room_[r] = static_cast<std::uint32_t>(extent_ + n + n / 2 + 2); // headroom for the next growth
      extent_ = room_[r];
    }
    end_[r] = begin_[r] + n;
    return begin_[r];
  }
  /// Reserves capacity for @p rows rows (no new rows).
  void reserve(std::size_t rows) {
    begin_.reserve(rows);
    end_.reserve(rows);
    room_.reserve(rows);
  }

  std::uint32_t begin(std::size_t r) const { return begin_[r]; }
  std::uint32_t end(std::size_t r) const { return end_[r]; }
  std::uint32_t size(std::size_t r) const { return end_[r] - begin_[r]; }
  std::size_t rows() const { return begin_.size(); }
  /// Entries the arrays must hold (rows' room and the gaps moved rows left).
  std::size_t extent() const { return extent_; }
  /// Entries in use (the sum of row sizes).
  std::size_t used() const { return used_; }
  /// Whether the gaps have grown large enough that compacting pays.
  bool wasteful() const { return extent_ > 2 * used_ + 1024; }

private:
  std::vector<std::uint32_t> begin_, end_, room_;
  std::size_t extent_ = 0, used_ = 0;
};

namespace detail {

/// The compact layout of @p slots, to assign once every array was compacted.
inline std::vector<std::uint32_t> compactOffsets(const RowSlots& slots) {
  std::vector<std::uint32_t> offsets(slots.rows() + 1, 0);
  for (std::size_t r = 0; r < slots.rows(); ++r) offsets[r + 1] = offsets[r] + slots.size(r);
  return offsets;
}


/// Rewrites @p array in the compact order of @p slots (rows back to back, no room).
template <class T>
void compactArray(const RowSlots& slots, std::vector<T>& array, std::vector<T>& spare) {
  spare.resize(slots.used());
  std::size_t o = 0;
  for (std::size_t r = 0; r < slots.rows(); ++r)
    for (std::uint32_t m = slots.begin(r); m < slots.end(r); ++m) spare[o++] = array[m];
  array.swap(spare);
}

/// Compacts one table (slots and its only array), leaving the array room to grow.
template <class T>
void compactTable(RowSlots& ioSlots, std::vector<T>& ioData) {
  std::vector<T> spare;
  compactArray(ioSlots, ioData, spare);
  const std::vector<std::uint32_t> offsets = compactOffsets(ioSlots);
  ioSlots.assignCompact(offsets);
  ioData.reserve(ioData.size() + ioData.size() / 4 + 64);
}

/// Grows @p slots to @p rowCount rows and sets row replacedRows[k] to newRows[k] (in place
/// where it fits); every other row stays as it is.
template <class T>
void patchRows(std::size_t rowCount, const std::vector<std::uint32_t>& replacedRows,
               const std::vector<std::vector<T>>& newRows, RowSlots& ioSlots, std::vector<T>& ioData) {
  ioSlots.growRows(rowCount);
  for (std::size_t k = 0; k < replacedRows.size(); ++k)
    ioSlots.place(replacedRows[k], static_cast<std::uint32_t>(newRows[k].size()));
  ioData.resize(ioSlots.extent());
  for (std::size_t k = 0; k < replacedRows.size(); ++k)
    std::copy(newRows[k].begin(), newRows[k].end(), ioData.begin() + ioSlots.begin(replacedRows[k]));
  if (ioSlots.wasteful()) compactTable(ioSlots, ioData);
}

} // namespace detail
} // namespace incise::engine
