// The mesher's view of a sampled volume: volumes' SampledField as engine's LatticeFieldView.
#pragma once

#include "incise/engine/lattice_field.h"
#include "incise/volumes/field.h"

namespace incise::scenarios {

/// A view of @p field for the mesher: same lattice, transform, values and labels (labels
/// null when the field has none). The view points into @p field, which must outlive it and
/// must not be resized while it is in use.
/// @param[in] field the sampled volume
engine::LatticeFieldView latticeView(const volumes::SampledField& field);

} // namespace incise::scenarios
