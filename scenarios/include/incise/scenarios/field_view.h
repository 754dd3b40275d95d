// The mesher's view of a sampled field: the one adapter from volumes' SampledField to the
// engine's LatticeFieldView.
#pragma once

#include "incise/engine/lattice_field.h"
#include "incise/volumes/field.h"

namespace incise::scenarios {

/// A view into @p field (which must outlive it): dims, transform, values and labels.
inline engine::LatticeFieldView latticeView(const volumes::SampledField& field) {
  engine::LatticeFieldView v;
  v.dims = field.dims;
  v.indexToWorld = field.indexToWorld;
  v.values = field.values.data();
  v.labels = field.labels.empty() ? nullptr : field.labels.data();
  return v;
}

} // namespace incise::scenarios
