// A bounding volume hierarchy over the boundary of a tissue map, kept right through cuts.
//
// Each leaf is one cell with boundary faces and holds that cell's boundary triangles (by
// particle id), so a cut changes only the leaves of the cells it touched
// (CutChange::boundaryCells): their triangles are read again from the darts, leaves of cells
// that lost their last boundary face are removed, leaves of cells that gained one are
// inserted where they enlarge the tree least, and only the changed leaves' ancestors are
// refitted. Between cuts, refit() recomputes every box from the current positions, bottom up.
// The leaves are therefore always the map's current boundary triangles.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/tissue_map.h"

namespace incise::engine {

/// An axis-aligned box, mm. Empty (lo > hi) until a point is added.
struct Aabb {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void add(const Eigen::Vector3d& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  void add(const Aabb& b) {
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  bool empty() const { return (lo.array() > hi.array()).any(); }
  bool overlaps(const Aabb& b) const { return (lo.array() <= b.hi.array()).all() && (b.lo.array() <= hi.array()).all(); }
  bool contains(const Aabb& b) const { return b.empty() || ((lo.array() <= b.lo.array()).all() && (b.hi.array() <= hi.array()).all()); }
  Aabb inflated(double margin) const {
    Aabb b = *this;
    b.lo.array() -= margin;
    b.hi.array() += margin;
    return b;
  }
  /// Surface area, mm^2 (0 when empty).
  double area() const {
    if (empty())
      return 0.0;
    const Eigen::Vector3d e = hi - lo;
    return 2.0 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
  }
};

/// A triangle in the hierarchy: the k-th boundary triangle of a cell.
struct TriangleRef {
  std::uint32_t cell = 0, k = 0;
  bool operator<(const TriangleRef& o) const { return cell != o.cell ? cell < o.cell : k < o.k; }
  bool operator==(const TriangleRef& o) const { return cell == o.cell && k == o.k; }
};

/// What one update did.
struct BvhUpdate {
  std::size_t cellsRead = 0;      ///< cells whose triangles were read again
  std::size_t leavesRemoved = 0;  ///< cells that lost every boundary face
  std::size_t leavesInserted = 0; ///< cells that gained their first boundary face
  std::size_t nodesRefitted = 0;  ///< ancestors whose boxes were recomputed
  bool rebuilt = false;           ///< the tree grew too deep and was built anew
};

class SurfaceBvh {
public:
  /// Builds the hierarchy over every boundary triangle of @p map at @p positions (mm, per
  /// particle): top down, each node split at the median leaf along its longest axis.
  void build(const TissueMap& map, const std::vector<Eigen::Vector3d>& positions);
  /// Takes a topology change: re-reads the triangles of @p cells (sorted ids, as in
  /// CutChange::boundaryCells) and mends the tree around them; the rest is left as it is.
  BvhUpdate update(const TissueMap& map, const std::vector<std::uint32_t>& cells,
                   const std::vector<Eigen::Vector3d>& positions);
  /// Recomputes every box from @p positions, leaves first.
  void refit(const std::vector<Eigen::Vector3d>& positions);

  /// Calls f(ref, triangle) for every triangle whose box at @p positions overlaps @p box, in
  /// a deterministic order (the tree's). The boxes must be refitted to the same positions.
  template <class F>
  void query(const Aabb& box, const std::vector<Eigen::Vector3d>& positions, F&& f) const {
    if (root_ < 0)
      return;
    std::vector<std::int32_t> stack{root_};
    while (!stack.empty()) {
      const Node& n = nodes_[std::size_t(stack.back())];
      stack.pop_back();
      if (!n.box.overlaps(box))
        continue;
      if (n.leaf()) {
        const auto& tris = cellTriangles_[n.cell];
        for (std::uint32_t k = 0; k < tris.size(); ++k) {
          Aabb t;
          for (std::uint32_t p : tris[k].particles)
            t.add(positions[p]);
          if (t.overlaps(box))
            f(TriangleRef{n.cell, k}, tris[k]);
        }
      } else {
        stack.push_back(n.right);
        stack.push_back(n.left);
      }
    }
  }

  /// Pairs of triangles with no particle in common whose boxes, grown by @p marginMm, overlap:
  /// the candidates of self-collision, each pair once (lower ref first), sorted.
  /// With @p keep, only the pairs it accepts (tested before the boxes, so a narrow filter
  /// such as "opposite cut walls" keeps the work and the list small), and with
  /// @p withShared also pairs that share particles (for vertex-triangle tests, whose vertex
  /// may lie on a triangle that touches the other one).
  using PairFilter = std::function<bool(const BoundaryTriangle&, const BoundaryTriangle&)>;
  std::vector<std::pair<TriangleRef, TriangleRef>> selfCandidates(const std::vector<Eigen::Vector3d>& positions,
                                                                  double marginMm, const PairFilter& keep = {},
                                                                  bool withShared = false) const;

  /// Every triangle, by cell then k.
  std::vector<BoundaryTriangle> triangles() const;
  const BoundaryTriangle& triangle(const TriangleRef& r) const { return cellTriangles_[r.cell][r.k]; }
  std::size_t triangleCount() const;
  std::size_t leafCount() const;
  std::size_t nodeCount() const;
  /// Longest path from the root to a leaf, in nodes (0 when empty).
  std::size_t height() const;
  /// Empty when the tree is sound: parent and child links agree, every cell with boundary
  /// triangles has exactly one leaf, every leaf's box holds its triangles at @p positions and
  /// every node's box holds its children's. Otherwise the first problem found.
  std::string check(const std::vector<Eigen::Vector3d>& positions) const;

private:
  struct Node {
    Aabb box;
    std::int32_t parent = -1, left = -1, right = -1;
    std::uint32_t cell = 0; ///< leaves only
    bool leaf() const { return left < 0; }
  };
  Aabb leafBox(std::uint32_t cell, const std::vector<Eigen::Vector3d>& positions) const;
  std::int32_t newNode();
  void freeNode(std::int32_t n);
  std::int32_t buildRange(std::vector<std::int32_t>& leaves, std::size_t begin, std::size_t end);
  std::size_t insertLeaf(std::int32_t leaf);
  void removeLeaf(std::int32_t leaf);
  std::size_t refitUp(std::int32_t node);
  /// Puts @p to in @p from's place under @p parent (the root when parent < 0), then refits
  /// parent's ancestry.
  void replaceChild(std::int32_t parent, std::int32_t from, std::int32_t to);
  void buildFromLeaves(std::vector<std::int32_t> leaves);

  std::vector<std::vector<BoundaryTriangle>> cellTriangles_; ///< per cell
  std::vector<std::int32_t> leafOfCell_;                     ///< node of each cell's leaf, -1 none
  std::vector<Node> nodes_;
  std::vector<std::int32_t> freeNodes_;
  std::int32_t root_ = -1;
};

} // namespace incise::engine
