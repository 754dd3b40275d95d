#include "incise/scenarios/field_view.h"

namespace incise::scenarios {

engine::LatticeFieldView latticeView(const volumes::SampledField& field) {
  engine::LatticeFieldView view;
  view.dims = field.dims;
  view.indexToWorld = field.indexToWorld;
  view.values = field.values.data();
  view.labels = field.labels.empty() ? nullptr : field.labels.data();
  return view;
}

} // namespace incise::scenarios
