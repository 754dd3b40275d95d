// The YAML document as a small tree that remembers where each node came from, so that every
// validation message can point at a file position (or at the --set override that made it).
// yaml-cpp is used only to read the text; validation and overrides work on this tree.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace incise::scenarios::detail {

/// One node of the document.
struct TreeNode {
  enum class Kind { Null, Scalar, Sequence, Map };
  Kind kind = Kind::Null;
  std::string scalar;                                 ///< Kind::Scalar: the text as written
  std::vector<TreeNode> items;                        ///< Kind::Sequence
  std::vector<std::pair<TreeNode, TreeNode>> entries; ///< Kind::Map: (key, value), file order
  std::string where;                                  ///< "file:line:col" (1-based) or "--set K=V"

  /// The value under @p key in a map, or null if absent (or not a map).
  const TreeNode* find(const std::string& key) const;
  TreeNode* find(const std::string& key);
};

/// Parses @p yaml into @p out. On a syntax error (or a duplicate key) appends
/// "displayName:line:col: ..." to @p errors; returns false if nothing could be read, or the
/// document is too large or too deep once its aliases are followed (an alias bomb).
bool loadTree(const std::string& yaml, const std::string& displayName, TreeNode& out,
              std::vector<std::string>& errors);

/// Applies one "KEY=VALUE" override to @p root; problems go to @p errors as
/// "--set KEY=VALUE: ...". A null VALUE ("~" or "null") removes KEY from its map.
void applyOverride(TreeNode& root, const std::string& override, std::vector<std::string>& errors);

/// The problems as one message, one per line: the first 20, then how many more there are.
std::string problemsText(const std::vector<std::string>& problems);

/// What a node is, for "expected ..., got ..." messages: "nothing", "a list", "a map" or the
/// scalar in quotes.
std::string describe(const TreeNode& node);

/// Levenshtein edit distance between @p a and @p b.
std::size_t editDistance(const std::string& a, const std::string& b);

/// The candidate nearest to @p word, or "" when none is close (distance > max(2, size / 3)).
std::string nearest(const std::string& word, const std::vector<std::string>& candidates);

} // namespace incise::scenarios::detail
