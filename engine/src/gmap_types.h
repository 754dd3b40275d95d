// CGAL types of the tissue map. Include only from the few translation units that need CGAL.
#pragma once

#include <cstdint>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Linear_cell_complex_for_generalized_map.h>
#include <CGAL/Cell_attribute.h>
#include <CGAL/Cell_attribute_with_point.h>

namespace incise::engine::gm {

/// Attributes carry the id of their entry in the flat arrays; no split or merge functors:
/// the mesher and the cutter update the arrays explicitly.
struct Items {
  template <class Map>
  struct Dart_wrapper {
    using Vertex_attribute = CGAL::Cell_attribute_with_point<Map, std::uint32_t>;
    using Edge_attribute = CGAL::Cell_attribute<Map, std::uint32_t>;
    using Volume_attribute = CGAL::Cell_attribute<Map, std::uint32_t>;
    using Attributes = std::tuple<Vertex_attribute, Edge_attribute, void, Volume_attribute>;
  };
};

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Traits = CGAL::Linear_cell_complex_traits<3, Kernel>;
using LCC = CGAL::Linear_cell_complex_for_generalized_map<3, 3, Traits, Items>;
using Dart = LCC::Dart_handle;
using VertexAttr = LCC::Attribute_handle<0>::type;
using EdgeAttr = LCC::Attribute_handle<1>::type;
using VolumeAttr = LCC::Attribute_handle<3>::type;
using Point = LCC::Point;

} // namespace incise::engine::gm
