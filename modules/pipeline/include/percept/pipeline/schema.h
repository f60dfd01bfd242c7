// Parameter schemas: every stage declares each parameter's type, default,
// allowed range or values, and a one-line doc. The whole config is validated
// against them before any stage runs.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace percept::pipeline {

enum class ParamType {
  kBool,
  kInt,
  kDouble,
  kString,
  kEnum,        // a string from `choices`
  kPath,        // resolved to an absolute path during validation
  kDoubleList,  // a list of numbers
  kStringList,  // a list of strings (from `choices` when given)
  kObject,      // a nested map with its own `fields`
};

enum class PathKind {
  kAny,           // not checked
  kExistingFile,  // must exist and be a file
  kExistingDir,   // must exist and be a folder
  kExistingPath,  // must exist (file or folder)
};

const char* ParamTypeName(ParamType type);

struct ParamSpec {
  std::string name;
  ParamType type = ParamType::kString;
  nlohmann::json default_value;  // null: no default (optional unless required)
  bool required = false;
  std::string doc;
  std::optional<double> min, max;  // numbers; list lengths use min_items/max_items
  std::vector<std::string> choices;
  PathKind path_kind = PathKind::kAny;
  size_t min_items = 0, max_items = 0;  // lists; max 0 = unbounded
  std::vector<ParamSpec> fields;        // objects

  // Builders: ParamSpec::Int("max_images", 0).Range(0, 1e6).Doc("...").
  static ParamSpec Bool(std::string name, bool def);
  static ParamSpec Int(std::string name, int64_t def);
  static ParamSpec Double(std::string name, double def);
  static ParamSpec String(std::string name, std::string def);
  static ParamSpec Enum(std::string name, std::string def, std::vector<std::string> choices);
  static ParamSpec Path(std::string name, PathKind kind);
  static ParamSpec DoubleList(std::string name);
  static ParamSpec StringList(std::string name, std::vector<std::string> def,
                              std::vector<std::string> choices = {});
  static ParamSpec Object(std::string name, std::vector<ParamSpec> fields);

  ParamSpec& Doc(std::string d) { doc = std::move(d); return *this; }
  // A default the typed builder cannot take (a list's, e.g. [0, 0, 0]).
  ParamSpec& Default(nlohmann::json v) { default_value = std::move(v); return *this; }
  ParamSpec& Required() { required = true; return *this; }
  ParamSpec& Optional() { default_value = nullptr; required = false; return *this; }
  ParamSpec& Min(double v) { min = v; return *this; }
  ParamSpec& Max(double v) { max = v; return *this; }
  ParamSpec& Range(double lo, double hi) { min = lo; max = hi; return *this; }
  ParamSpec& Items(size_t lo, size_t hi) { min_items = lo; max_items = hi; return *this; }

  // "integer in [0, 100]", "one of: sift, orb", for messages and docs.
  std::string AcceptedDescription() const;
  // The default as it would be written in YAML, or "" when none.
  std::string DefaultText() const;
};

// A validated list parameter of three numbers ([x, y, z]) as a vector.
Eigen::Vector3d Vec3(const nlohmann::json& v);

}  // namespace percept::pipeline
