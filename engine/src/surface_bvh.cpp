#include "incise/engine/surface_bvh.h"

#include <algorithm>
#include <cmath>

namespace incise::engine {

namespace {

Aabb triangleBox(const BoundaryTriangle& t, const std::vector<Eigen::Vector3d>& x) {
  Aabb b;
  for (std::uint32_t p : t.particles)
    b.add(x[p]);
  return b;
}

bool shareParticle(const BoundaryTriangle& a, const BoundaryTriangle& b) {
  for (std::uint32_t p : a.particles)
    for (std::uint32_t q : b.particles)
      if (p == q)
        return true;
  return false;
}

Aabb unite(const Aabb& a, const Aabb& b) {
  Aabb u = a;
  u.add(b);
  return u;
}

} // namespace

Aabb SurfaceBvh::leafBox(std::uint32_t cell, const std::vector<Eigen::Vector3d>& positions) const {
  Aabb b;
  for (const BoundaryTriangle& t : cellTriangles_[cell])
    b.add(triangleBox(t, positions));
  return b;
}

std::int32_t SurfaceBvh::newNode() {
  if (!freeNodes_.empty()) {
    const std::int32_t n = freeNodes_.back();
    freeNodes_.pop_back();
    nodes_[std::size_t(n)] = Node{};
    return n;
  }
  nodes_.emplace_back();
  return std::int32_t(nodes_.size() - 1);
}

void SurfaceBvh::freeNode(std::int32_t n) {
  nodes_[std::size_t(n)] = Node{};
  freeNodes_.push_back(n);
}

std::int32_t SurfaceBvh::buildRange(std::vector<std::int32_t>& leaves, std::size_t begin, std::size_t end) {
  if (end - begin == 1)
    return leaves[begin];
  Aabb centres;
  for (std::size_t i = begin; i < end; ++i) {
    const Aabb& b = nodes_[std::size_t(leaves[i])].box;
    centres.add(0.5 * (b.lo + b.hi));
  }
  int axis = 0;
  (centres.hi - centres.lo).maxCoeff(&axis);
  const std::size_t mid = begin + (end - begin) / 2;
  // Ties broken by cell id, so the tree does not depend on the sort's implementation.
  auto less = [&](std::int32_t a, std::int32_t b) {
    const Node &na = nodes_[std::size_t(a)], &nb = nodes_[std::size_t(b)];
    const double ca = na.box.lo[axis] + na.box.hi[axis], cb = nb.box.lo[axis] + nb.box.hi[axis];
    return ca != cb ? ca < cb : na.cell < nb.cell;
  };
  std::nth_element(leaves.begin() + std::ptrdiff_t(begin), leaves.begin() + std::ptrdiff_t(mid),
                   leaves.begin() + std::ptrdiff_t(end), less);
  const std::int32_t left = buildRange(leaves, begin, mid);
  const std::int32_t right = buildRange(leaves, mid, end);
  const std::int32_t n = newNode();
  Node& node = nodes_[std::size_t(n)];
  node.left = left;
  node.right = right;
  node.box = unite(nodes_[std::size_t(left)].box, nodes_[std::size_t(right)].box);
  nodes_[std::size_t(left)].parent = n;
  nodes_[std::size_t(right)].parent = n;
  return n;
}

void SurfaceBvh::buildFromLeaves(std::vector<std::int32_t> leaves) {
  std::sort(leaves.begin(), leaves.end(),
            [&](std::int32_t a, std::int32_t b) { return nodes_[std::size_t(a)].cell < nodes_[std::size_t(b)].cell; });
  // Inner nodes are made anew (lowest free index first); the leaves keep their nodes.
  std::vector<std::uint8_t> isLeaf(nodes_.size(), 0);
  for (std::int32_t l : leaves)
    isLeaf[std::size_t(l)] = 1;
  freeNodes_.clear();
  for (std::size_t n = nodes_.size(); n-- > 0;)
    if (!isLeaf[n]) {
      nodes_[n] = Node{};
      freeNodes_.push_back(std::int32_t(n));
    }
  root_ = leaves.empty() ? -1 : buildRange(leaves, 0, leaves.size());
  if (root_ >= 0)
    nodes_[std::size_t(root_)].parent = -1;
}

void SurfaceBvh::build(const TissueMap& map, const std::vector<Eigen::Vector3d>& positions) {
  const std::size_t cells = map.cellCount();
  std::vector<std::uint32_t> all(cells);
  for (std::uint32_t c = 0; c < cells; ++c)
    all[c] = c;
  cellTriangles_.assign(cells, {});
  leafOfCell_.assign(cells, -1);
  nodes_.clear();
  freeNodes_.clear();
  root_ = -1;
  for (BoundaryTriangle& t : map.boundaryTriangles(all))
    cellTriangles_[t.cell].push_back(t);
  std::vector<std::int32_t> leaves;
  for (std::uint32_t c = 0; c < cells; ++c) {
    if (cellTriangles_[c].empty())
      continue;
    const std::int32_t n = newNode();
    nodes_[std::size_t(n)].cell = c;
    nodes_[std::size_t(n)].box = leafBox(c, positions);
    leafOfCell_[c] = n;
    leaves.push_back(n);
  }
  root_ = leaves.empty() ? -1 : buildRange(leaves, 0, leaves.size());
  if (root_ >= 0)
    nodes_[std::size_t(root_)].parent = -1;
}

std::size_t SurfaceBvh::refitUp(std::int32_t node) {
  std::size_t count = 0;
  for (std::int32_t n = node; n >= 0; n = nodes_[std::size_t(n)].parent) {
    Node& nd = nodes_[std::size_t(n)];
    nd.box = unite(nodes_[std::size_t(nd.left)].box, nodes_[std::size_t(nd.right)].box);
    ++count;
  }
  return count;
}

void SurfaceBvh::replaceChild(std::int32_t parent, std::int32_t from, std::int32_t to) {
  if (parent < 0) {
    root_ = to;
    return;
  }
  Node& p = nodes_[std::size_t(parent)];
  (p.left == from ? p.left : p.right) = to;
  refitUp(parent);
}

std::size_t SurfaceBvh::insertLeaf(std::int32_t leaf) {
  if (root_ < 0) {
    root_ = leaf;
    nodes_[std::size_t(leaf)].parent = -1;
    return 1;
  }
  const Aabb box = nodes_[std::size_t(leaf)].box;
  // Descend to the sibling that enlarges the tree's total box area least (the usual
  // surface-area cost of a dynamic tree).
  std::int32_t at = root_;
  std::size_t depth = 1;
  while (!nodes_[std::size_t(at)].leaf()) {
    const Node& n = nodes_[std::size_t(at)];
    const double combined = unite(n.box, box).area();
    const double here = 2.0 * combined, inherited = 2.0 * (combined - n.box.area());
    auto descendCost = [&](std::int32_t c) {
      const Aabb& cb = nodes_[std::size_t(c)].box;
      const double grown = unite(cb, box).area();
      return (nodes_[std::size_t(c)].leaf() ? grown : grown - cb.area()) + inherited;
    };
    const double costLeft = descendCost(n.left), costRight = descendCost(n.right);
    if (here < costLeft && here < costRight)
      break;
    at = costLeft <= costRight ? n.left : n.right;
    ++depth;
  }
  const std::int32_t oldParent = nodes_[std::size_t(at)].parent;
  const std::int32_t parent = newNode();
  Node& p = nodes_[std::size_t(parent)];
  p.parent = oldParent;
  p.left = at;
  p.right = leaf;
  p.box = unite(nodes_[std::size_t(at)].box, box);
  nodes_[std::size_t(at)].parent = parent;
  nodes_[std::size_t(leaf)].parent = parent;
  replaceChild(oldParent, at, parent);
  return depth + 1;
}

void SurfaceBvh::removeLeaf(std::int32_t leaf) {
  const std::int32_t parent = nodes_[std::size_t(leaf)].parent;
  freeNode(leaf);
  if (parent < 0) {
    root_ = -1;
    return;
  }
  Node& p = nodes_[std::size_t(parent)];
  const std::int32_t sibling = p.left == leaf ? p.right : p.left;
  const std::int32_t grand = p.parent;
  nodes_[std::size_t(sibling)].parent = grand;
  replaceChild(grand, parent, sibling);
  freeNode(parent);
}

BvhUpdate SurfaceBvh::update(const TissueMap& map, const std::vector<std::uint32_t>& cells,
                             const std::vector<Eigen::Vector3d>& positions) {
  BvhUpdate u;
  if (cellTriangles_.size() < map.cellCount()) {
    cellTriangles_.resize(map.cellCount());
    leafOfCell_.resize(map.cellCount(), -1);
  }
  for (std::uint32_t c : cells)
    cellTriangles_[c].clear();
  for (BoundaryTriangle& t : map.boundaryTriangles(cells))
    cellTriangles_[t.cell].push_back(t);
  u.cellsRead = cells.size();
  std::size_t deepest = 0;
  for (std::uint32_t c : cells) {
    const bool has = !cellTriangles_[c].empty();
    std::int32_t& leaf = leafOfCell_[c];
    if (leaf >= 0 && !has) {
      removeLeaf(leaf);
      leaf = -1;
      ++u.leavesRemoved;
    } else if (leaf >= 0) {
      nodes_[std::size_t(leaf)].box = leafBox(c, positions);
      if (nodes_[std::size_t(leaf)].parent >= 0)
        u.nodesRefitted += refitUp(nodes_[std::size_t(leaf)].parent);
    } else if (has) {
      leaf = newNode();
      nodes_[std::size_t(leaf)].cell = c;
      nodes_[std::size_t(leaf)].box = leafBox(c, positions);
      deepest = std::max(deepest, insertLeaf(leaf));
      ++u.leavesInserted;
    }
  }
  // Insertions along a cut's line can make a chain; a tree far deeper than a balanced one is
  // rebuilt (its leaves kept).
  const std::size_t leaves = leafCount();
  if (deepest > 0 && double(deepest) > 3.0 * std::log2(double(leaves) + 1.0) + 8.0) {
    std::vector<std::int32_t> all;
    for (std::int32_t l : leafOfCell_)
      if (l >= 0)
        all.push_back(l);
    buildFromLeaves(std::move(all));
    u.rebuilt = true;
  }
  return u;
}

void SurfaceBvh::refit(const std::vector<Eigen::Vector3d>& positions) {
  if (root_ < 0)
    return;
  std::vector<std::int32_t> order{root_};
  for (std::size_t i = 0; i < order.size(); ++i) {
    const Node& n = nodes_[std::size_t(order[i])];
    if (!n.leaf()) {
      order.push_back(n.left);
      order.push_back(n.right);
    }
  }
  for (std::size_t i = order.size(); i-- > 0;) {
    Node& n = nodes_[std::size_t(order[i])];
    n.box = n.leaf() ? leafBox(n.cell, positions)
                     : unite(nodes_[std::size_t(n.left)].box, nodes_[std::size_t(n.right)].box);
  }
}

std::vector<std::pair<TriangleRef, TriangleRef>> SurfaceBvh::selfCandidates(const std::vector<Eigen::Vector3d>& positions,
                                                                            double marginMm, const PairFilter& keep,
                                                                            bool withShared) const {
  std::vector<std::pair<TriangleRef, TriangleRef>> out;
  if (root_ < 0)
    return out;
  auto leafPair = [&](std::uint32_t ca, std::uint32_t cb) {
    const auto &ta = cellTriangles_[ca], &tb = cellTriangles_[cb];
    for (std::uint32_t i = 0; i < ta.size(); ++i) {
      const Aabb bi = triangleBox(ta[i], positions).inflated(marginMm);
      for (std::uint32_t j = ca == cb ? i + 1 : 0; j < tb.size(); ++j)
        if ((!keep || keep(ta[i], tb[j])) && (withShared || !shareParticle(ta[i], tb[j])) &&
            bi.overlaps(triangleBox(tb[j], positions))) {
          TriangleRef a{ca, i}, b{cb, j};
          out.push_back(b < a ? std::make_pair(b, a) : std::make_pair(a, b));
        }
    }
  };
  // Pairs of subtrees to test; (n, n) stands for the pairs inside one subtree.
  std::vector<std::pair<std::int32_t, std::int32_t>> stack{{root_, root_}};
  while (!stack.empty()) {
    const auto [a, b] = stack.back();
    stack.pop_back();
    const Node &na = nodes_[std::size_t(a)], &nb = nodes_[std::size_t(b)];
    if (a == b) {
      if (na.leaf()) {
        leafPair(na.cell, na.cell);
      } else {
        stack.push_back({na.left, na.left});
        stack.push_back({na.right, na.right});
        stack.push_back({na.left, na.right});
      }
      continue;
    }
    if (!na.box.inflated(marginMm).overlaps(nb.box))
      continue;
    if (na.leaf() && nb.leaf()) {
      leafPair(na.cell, nb.cell);
    } else if (nb.leaf() || (!na.leaf() && na.box.area() >= nb.box.area())) {
      stack.push_back({na.left, b});
      stack.push_back({na.right, b});
    } else {
      stack.push_back({a, nb.left});
      stack.push_back({a, nb.right});
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<BoundaryTriangle> SurfaceBvh::triangles() const {
  std::vector<BoundaryTriangle> out;
  for (const auto& tris : cellTriangles_)
    out.insert(out.end(), tris.begin(), tris.end());
  return out;
}

std::size_t SurfaceBvh::triangleCount() const {
  std::size_t n = 0;
  for (const auto& tris : cellTriangles_)
    n += tris.size();
  return n;
}

std::size_t SurfaceBvh::leafCount() const {
  return std::size_t(std::count_if(leafOfCell_.begin(), leafOfCell_.end(), [](std::int32_t l) { return l >= 0; }));
}

std::size_t SurfaceBvh::nodeCount() const { return nodes_.size() - freeNodes_.size(); }

std::size_t SurfaceBvh::height() const {
  if (root_ < 0)
    return 0;
  std::size_t most = 0;
  std::vector<std::pair<std::int32_t, std::size_t>> stack{{root_, 1}};
  while (!stack.empty()) {
    const auto [n, d] = stack.back();
    stack.pop_back();
    most = std::max(most, d);
    const Node& nd = nodes_[std::size_t(n)];
    if (!nd.leaf()) {
      stack.push_back({nd.left, d + 1});
      stack.push_back({nd.right, d + 1});
    }
  }
  return most;
}

std::string SurfaceBvh::check(const std::vector<Eigen::Vector3d>& positions) const {
  std::vector<std::uint8_t> seen(nodes_.size(), 0);
  std::size_t leaves = 0;
  if (root_ >= 0) {
    if (nodes_[std::size_t(root_)].parent != -1)
      return "the root has a parent";
    std::vector<std::int32_t> stack{root_};
    while (!stack.empty()) {
      const std::int32_t n = stack.back();
      stack.pop_back();
      if (seen[std::size_t(n)]++)
        return "node " + std::to_string(n) + " reached twice";
      const Node& nd = nodes_[std::size_t(n)];
      if (nd.leaf()) {
        ++leaves;
        if (nd.right >= 0)
          return "leaf " + std::to_string(n) + " has a right child";
        if (nd.cell >= leafOfCell_.size() || leafOfCell_[nd.cell] != n)
          return "leaf " + std::to_string(n) + " is not its cell's leaf";
        if (cellTriangles_[nd.cell].empty())
          return "leaf of cell " + std::to_string(nd.cell) + " holds no triangle";
        if (!nd.box.contains(leafBox(nd.cell, positions)))
          return "leaf of cell " + std::to_string(nd.cell) + " does not bound its triangles";
        continue;
      }
      for (std::int32_t c : {nd.left, nd.right}) {
        if (c < 0 || std::size_t(c) >= nodes_.size())
          return "node " + std::to_string(n) + " lacks a child";
        if (nodes_[std::size_t(c)].parent != n)
          return "child " + std::to_string(c) + " names another parent";
        if (!nd.box.contains(nodes_[std::size_t(c)].box))
          return "node " + std::to_string(n) + " does not bound child " + std::to_string(c);
      }
      stack.push_back(nd.left);
      stack.push_back(nd.right);
    }
  }
  for (std::uint32_t c = 0; c < cellTriangles_.size(); ++c)
    if (!cellTriangles_[c].empty() && leafOfCell_[c] < 0)
      return "cell " + std::to_string(c) + " has triangles and no leaf";
  if (leaves != leafCount())
    return std::to_string(leafCount() - leaves) + " leaves not reachable from the root";
  return "";
}

} // namespace incise::engine
