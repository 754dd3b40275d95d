// YAML text to TreeNode, and --set overrides on the tree.
#include "scenario_tree.h"

#include <algorithm>
#include <cctype>
#include <unordered_set>

#include <yaml-cpp/yaml.h>

namespace incise::scenarios::detail {

namespace {

std::string markText(const std::string& name, const YAML::Mark& mark) {
  if (mark.is_null())
    return name;
  return name + ":" + std::to_string(mark.line + 1) + ":" + std::to_string(mark.column + 1);
}

/// How many nodes a scenario may hold once its aliases are followed, and how deep it may
/// nest: a scenario has a few hundred nodes (a keyframed trajectory some thousands), while a
/// file of nested aliases a few kilobytes long stands for billions.
constexpr std::size_t kMaxNodes = 500'000;
constexpr int kMaxDepth = 64;

/// Copies yaml-cpp nodes into TreeNodes, within the limits above; every node's `where` is its
/// own position, or fixedWhere if given (an override's value has no position in the file).
struct Converter {
  std::string name, fixedWhere;
  std::vector<std::string>& errors;
  std::size_t nodes = 0;
  bool overLimit = false;

  bool budget(const YAML::Node& in, int depth) {
    if (overLimit)
      return false;
    if (++nodes <= kMaxNodes && depth <= kMaxDepth)
      return true;
    overLimit = true;
    errors.push_back(markText(name, in.Mark()) + ": the document " +
                     (depth > kMaxDepth ? "nests deeper than " + std::to_string(kMaxDepth) + " levels"
                                        : "holds more than " + std::to_string(kMaxNodes) +
                                              " values once its aliases (*name) are expanded") +
                     "; a scenario needs a few hundred: write the values out instead of nesting aliases");
    return false;
  }

  void convert(const YAML::Node& in, TreeNode& out, int depth = 0) {
    if (!budget(in, depth))
      return;
    out.where = fixedWhere.empty() ? markText(name, in.Mark()) : fixedWhere;
    switch (in.Type()) {
    case YAML::NodeType::Scalar:
      out.kind = TreeNode::Kind::Scalar;
      out.scalar = in.Scalar();
      break;
    case YAML::NodeType::Sequence:
      out.kind = TreeNode::Kind::Sequence;
      for (const YAML::Node& item : in) {
        out.items.emplace_back();
        convert(item, out.items.back(), depth + 1);
        if (overLimit)
          return;
      }
      break;
    case YAML::NodeType::Map:
      out.kind = TreeNode::Kind::Map;
      convertMap(in, out, depth);
      break;
    default:
      out.kind = TreeNode::Kind::Null;
      break;
    }
  }

  void convertMap(const YAML::Node& in, TreeNode& out, int depth) {
    std::unordered_set<std::string> seen;
    for (auto it = in.begin(); it != in.end() && !overLimit; ++it) {
      TreeNode key, value;
      convert(it->first, key, depth + 1);
      convert(it->second, value, depth + 1);
      // yaml-cpp marks an empty value at the next token, often on a later line: point at its key.
      if (value.kind == TreeNode::Kind::Null)
        value.where = key.where;
      if (key.kind != TreeNode::Kind::Scalar) {
        errors.push_back(key.where + ": a key must be a plain name, got " + describe(key));
        continue;
      }
      if (!seen.insert(key.scalar).second) {
        errors.push_back(key.where + ": duplicate key " + key.scalar + "; remove one of the two");
        continue;
      }
      out.entries.emplace_back(std::move(key), std::move(value));
    }
  }
};

// One step of an override key: a map key or a list index.
struct Step {
  std::string key; // empty for an index
  std::size_t index = 0;
  std::string digits; // the index as written
};

bool splitKey(const std::string& key, std::vector<Step>& steps) {
  std::size_t i = 0;
  const auto nameChar = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  };
  while (i < key.size()) {
    if (key[i] == '[') {
      const std::size_t close = key.find(']', i);
      if (close == std::string::npos || close == i + 1)
        return false;
      const std::string digits = key.substr(i + 1, close - i - 1);
      if (!std::all_of(digits.begin(), digits.end(),
                       [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
        return false;
      // More digits than any list can hold: an index out of range (said so below).
      steps.push_back({"", digits.size() > 12 ? std::size_t(-1) : static_cast<std::size_t>(std::stoull(digits)), digits});
      i = close + 1;
    } else {
      if (!steps.empty()) {
        if (key[i] != '.')
          return false;
        ++i;
      }
      const std::size_t start = i;
      while (i < key.size() && nameChar(key[i]))
        ++i;
      if (i == start)
        return false;
      steps.push_back({key.substr(start, i - start), 0, ""});
    }
  }
  return !steps.empty() && !steps.front().key.empty();
}

} // namespace

const TreeNode* TreeNode::find(const std::string& key) const {
  if (kind != Kind::Map)
    return nullptr;
  for (const auto& entry : entries)
    if (entry.first.scalar == key)
      return &entry.second;
  return nullptr;
}

TreeNode* TreeNode::find(const std::string& key) {
  return const_cast<TreeNode*>(static_cast<const TreeNode&>(*this).find(key));
}

bool loadTree(const std::string& yaml, const std::string& displayName, TreeNode& out,
              std::vector<std::string>& errors) {
  YAML::Node doc;
  try {
    doc = YAML::Load(yaml);
  } catch (const YAML::ParserException& e) {
    errors.push_back(markText(displayName, e.mark) + ": invalid YAML: " + e.msg);
    return false;
  } catch (const YAML::Exception& e) {
    errors.push_back(displayName + ": invalid YAML: " + e.msg);
    return false;
  }
  out = TreeNode{};
  Converter converter{displayName, "", errors};
  converter.convert(doc, out);
  if (converter.overLimit)
    return false;
  if (out.where == displayName)
    out.where = displayName + ":1:1";
  return true;
}

void applyOverride(TreeNode& root, const std::string& override, std::vector<std::string>& errors) {
  const std::string label = "--set " + override;
  const std::size_t eq = override.find('=');
  std::vector<Step> steps;
  if (eq == std::string::npos || !splitKey(override.substr(0, eq), steps)) {
    errors.push_back(label + ": expected KEY=VALUE with KEY a dotted path such as "
                             "simulation.dt or tissues[0].material.youngs_modulus_kpa");
    return;
  }
  TreeNode value;
  try {
    std::vector<std::string> valueErrors;
    Converter{label, label, valueErrors}.convert(YAML::Load(override.substr(eq + 1)), value);
    for (const std::string& e : valueErrors)
      errors.push_back(label + ": " + e.substr(e.find(": ") + 2));
    if (!valueErrors.empty())
      return;
  } catch (const YAML::Exception& e) {
    errors.push_back(label + ": the value is not valid YAML: " + e.msg);
    return;
  }
  if (root.kind == TreeNode::Kind::Null) {
    root.kind = TreeNode::Kind::Map;
    root.where = label;
  }

  const bool remove = value.kind == TreeNode::Kind::Null;
  TreeNode* node = &root;
  std::string path;
  for (std::size_t s = 0; s < steps.size(); ++s) {
    const Step& step = steps[s];
    const bool last = s + 1 == steps.size();
    if (!step.key.empty()) {
      if (node->kind == TreeNode::Kind::Null && !remove) {
        node->kind = TreeNode::Kind::Map;
        node->where = label;
      }
      if (node->kind != TreeNode::Kind::Map) {
        errors.push_back(label + ": " + (path.empty() ? "the document" : path) +
                         " is not a map (it is " + describe(*node) + ")");
        return;
      }
      path += (path.empty() ? "" : ".") + step.key;
      if (last && remove) {
        auto& entries = node->entries;
        entries.erase(std::remove_if(entries.begin(), entries.end(),
                                     [&](const auto& e) { return e.first.scalar == step.key; }),
                      entries.end());
        return;
      }
      TreeNode* child = node->find(step.key);
      if (!child) {
        if (remove)
          return; // nothing to remove
        TreeNode key;
        key.kind = TreeNode::Kind::Scalar;
        key.scalar = step.key;
        key.where = label;
        TreeNode empty;
        empty.where = label;
        node->entries.emplace_back(std::move(key), std::move(empty));
        child = &node->entries.back().second;
      }
      node = child;
    } else {
      if (node->kind == TreeNode::Kind::Null && step.index == 0 && !remove) {
        node->kind = TreeNode::Kind::Sequence;
        node->where = label;
      }
      if (node->kind != TreeNode::Kind::Sequence) {
        errors.push_back(label + ": " + path + " is not a list (it is " + describe(*node) + ")");
        return;
      }
      const std::size_t size = node->items.size();
      path += "[" + step.digits + "]";
      if (step.index > size || (step.index == size && remove)) {
        errors.push_back(label + ": index " + step.digits +
                         " is out of range; the list has " + std::to_string(size) +
                         (size == 1 ? " item" : " items"));
        return;
      }
      if (last && remove) {
        node->items.erase(node->items.begin() + static_cast<std::ptrdiff_t>(step.index));
        return;
      }
      if (step.index == size) {
        node->items.emplace_back();
        node->items.back().where = label;
      }
      node = &node->items[step.index];
    }
  }
  *node = std::move(value);
}

std::string problemsText(const std::vector<std::string>& problems) {
  constexpr std::size_t kShown = 20;
  std::string message;
  for (std::size_t i = 0; i < problems.size() && i < kShown; ++i)
    message += (message.empty() ? "" : "\n") + problems[i];
  if (problems.size() > kShown)
    message += "\n... and " + std::to_string(problems.size() - kShown) + " more problems like these";
  return message;
}

std::string describe(const TreeNode& node) {
  switch (node.kind) {
  case TreeNode::Kind::Null:
    return "nothing";
  case TreeNode::Kind::Sequence:
    return "a list";
  case TreeNode::Kind::Map:
    return "a map";
  default:
    return "'" + node.scalar + "'";
  }
}

std::size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j)
    row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string nearest(const std::string& word, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t bestDistance = std::max<std::size_t>(2, word.size() / 3) + 1;
  for (const std::string& c : candidates) {
    const std::size_t d = editDistance(word, c);
    if (d < bestDistance) {
      bestDistance = d;
      best = c;
    }
  }
  return best;
}

} // namespace incise::scenarios::detail
