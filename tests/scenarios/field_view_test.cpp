// latticeView: the mesher's view of a sampled field points into the field.
#include "incise/scenarios/field_view.h"

#include <gtest/gtest.h>

namespace incise::scenarios {
namespace {

TEST(LatticeView, PointsIntoTheField) {
  volumes::SampledField f;
  f.dims = {2, 3, 4};
  f.indexToWorld = {0.5, 0, 0, 1, 0, 0.5, 0, 2, 0, 0, 0.5, 3};
  f.values.assign(24, 1.0f);
  f.labels.assign(24, 7);
  const engine::LatticeFieldView v = latticeView(f);
  EXPECT_EQ(v.dims, f.dims);
  EXPECT_EQ(v.indexToWorld, f.indexToWorld);
  EXPECT_EQ(v.values, f.values.data());
  EXPECT_EQ(v.labels, f.labels.data());
  EXPECT_EQ(v.index(1, 2, 3), std::size_t(1 + 2 * 2 + 3 * 6));
}

TEST(LatticeView, HasNoLabelsWhenTheFieldHasNone) {
  volumes::SampledField f;
  f.dims = {2, 2, 2};
  f.values.assign(8, 0.0f);
  EXPECT_EQ(latticeView(f).labels, nullptr);
}

} // namespace
} // namespace incise::scenarios
