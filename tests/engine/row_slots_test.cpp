// RowSlots: rows rewritten in place when they fit, moved with headroom when they grow, and
// compacted back to back.
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "incise/engine/row_slots.h"

using namespace incise::engine;

namespace {

std::vector<std::vector<int>> rowsOf(const RowSlots& slots, const std::vector<int>& data) {
  std::vector<std::vector<int>> rows(slots.rows());
  for (std::size_t r = 0; r < rows.size(); ++r)
    rows[r].assign(data.begin() + slots.begin(r), data.begin() + slots.end(r));
  return rows;
}

} // namespace

TEST(RowSlots, AShorterRowStaysInPlaceAndALongerOneMovesToTheEnd) {
  RowSlots slots;
  slots.assignCompact({0, 2, 5, 6});
  std::vector<int> data{1, 2, 3, 4, 5, 6};
  EXPECT_EQ(slots.place(1, 2), 2u); // fits its room of 3
  EXPECT_EQ(slots.extent(), 6u);
  EXPECT_EQ(slots.place(0, 4), 6u); // room 2: moves to the end
  EXPECT_GT(slots.extent(), 10u);   // with headroom
  EXPECT_EQ(slots.used(), 4u + 2u + 1u);
  const std::uint32_t at = slots.begin(0);
  EXPECT_EQ(slots.place(0, 5), at); // the headroom takes the next growth in place
}

TEST(RowSlots, PatchRowsLeavesOtherRowsAloneAndAddsRows) {
  RowSlots slots;
  slots.assignCompact({0, 2, 3, 5});
  std::vector<int> data{1, 2, 3, 4, 5};
  detail::patchRows<int>(5, {1, 4}, {{7, 8, 9}, {10}}, slots, data);
  const std::vector<std::vector<int>> want{{1, 2}, {7, 8, 9}, {4, 5}, {}, {10}};
  EXPECT_EQ(rowsOf(slots, data), want);
  EXPECT_EQ(slots.begin(0), 0u);
  EXPECT_EQ(slots.begin(2), 3u); // untouched rows were not moved
}

TEST(RowSlots, CompactingKeepsEveryRow) {
  RowSlots slots;
  std::vector<std::uint32_t> offsets{0};
  for (int r = 0; r < 200; ++r) offsets.push_back(offsets.back() + 3);
  slots.assignCompact(offsets);
  std::vector<int> data(offsets.back());
  for (std::size_t k = 0; k < data.size(); ++k) data[k] = static_cast<int>(k);
  // Grow every row: each moves, leaving gaps, until the table is wasteful and compacts.
  std::vector<std::uint32_t> all;
  std::vector<std::vector<int>> grown;
  for (int r = 0; r < 200; ++r) {
    all.push_back(static_cast<std::uint32_t>(r));
    grown.push_back({r, r, r, r, r, r, r});
  }
  detail::patchRows(200, all, grown, slots, data);
  EXPECT_EQ(rowsOf(slots, data), grown);
  detail::compactTable(slots, data);
  EXPECT_EQ(slots.extent(), 200u * 7u);
  EXPECT_EQ(rowsOf(slots, data), grown);
}
