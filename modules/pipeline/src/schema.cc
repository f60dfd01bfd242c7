#include "percept/pipeline/schema.h"

#include <cmath>
#include <sstream>

#include "percept/core/strings.h"

namespace percept::pipeline {

const char* ParamTypeName(ParamType type) {
  switch (type) {
    case ParamType::kBool: return "boolean";
    case ParamType::kInt: return "integer";
    case ParamType::kDouble: return "number";
    case ParamType::kString: return "string";
    case ParamType::kEnum: return "string";
    case ParamType::kPath: return "path";
    case ParamType::kDoubleList: return "list of numbers";
    case ParamType::kStringList: return "list of strings";
    case ParamType::kObject: return "map";
  }
  return "value";
}

namespace {

ParamSpec Make(std::string name, ParamType type, nlohmann::json def = nullptr) {
  ParamSpec s;
  s.name = std::move(name);
  s.type = type;
  s.default_value = std::move(def);
  return s;
}

}  // namespace

ParamSpec ParamSpec::Bool(std::string name, bool def) {
  return Make(std::move(name), ParamType::kBool, def);
}
ParamSpec ParamSpec::Int(std::string name, int64_t def) {
  return Make(std::move(name), ParamType::kInt, def);
}
ParamSpec ParamSpec::Double(std::string name, double def) {
  return Make(std::move(name), ParamType::kDouble, def);
}
ParamSpec ParamSpec::String(std::string name, std::string def) {
  return Make(std::move(name), ParamType::kString, std::move(def));
}
ParamSpec ParamSpec::Enum(std::string name, std::string def, std::vector<std::string> choices) {
  ParamSpec s = Make(std::move(name), ParamType::kEnum, std::move(def));
  s.choices = std::move(choices);
  return s;
}
ParamSpec ParamSpec::Path(std::string name, PathKind kind) {
  ParamSpec s = Make(std::move(name), ParamType::kPath);
  s.path_kind = kind;
  return s;
}
ParamSpec ParamSpec::DoubleList(std::string name) {
  return Make(std::move(name), ParamType::kDoubleList);
}
ParamSpec ParamSpec::StringList(std::string name, std::vector<std::string> def,
                                std::vector<std::string> choices) {
  ParamSpec s = Make(std::move(name), ParamType::kStringList, def);
  s.choices = std::move(choices);
  return s;
}
ParamSpec ParamSpec::Object(std::string name, std::vector<ParamSpec> fields) {
  ParamSpec s = Make(std::move(name), ParamType::kObject);
  s.fields = std::move(fields);
  return s;
}

namespace {

std::string Num(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::ostringstream os;
  os << v;
  return os.str();
}

std::string RangeText(const ParamSpec& s) {
  if (s.min && s.max) return " in [" + Num(*s.min) + ", " + Num(*s.max) + "]";
  if (s.min) return " >= " + Num(*s.min);
  if (s.max) return " <= " + Num(*s.max);
  return "";
}

}  // namespace

std::string ParamSpec::AcceptedDescription() const {
  switch (type) {
    case ParamType::kBool: return "true or false";
    case ParamType::kInt: return "an integer" + RangeText(*this);
    case ParamType::kDouble: return "a number" + RangeText(*this);
    case ParamType::kString: return "a string";
    case ParamType::kEnum: return "one of: " + Join(choices, ", ");
    case ParamType::kPath:
      switch (path_kind) {
        case PathKind::kExistingFile: return "the path of an existing file";
        case PathKind::kExistingDir: return "the path of an existing folder";
        case PathKind::kExistingPath: return "the path of an existing file or folder";
        case PathKind::kAny: return "a path";
      }
      return "a path";
    case ParamType::kDoubleList: {
      std::string s = "a list of numbers";
      if (min_items && min_items == max_items) s = "a list of " + std::to_string(min_items) + " numbers";
      else if (max_items) s += " (" + std::to_string(min_items) + " to " + std::to_string(max_items) + ")";
      else if (min_items) s += " (at least " + std::to_string(min_items) + ")";
      return s;
    }
    case ParamType::kStringList:
      return choices.empty() ? "a list of strings" : "a list of: " + Join(choices, ", ");
    case ParamType::kObject: {
      std::vector<std::string> names;
      for (const auto& f : fields) names.push_back(f.name);
      return "a map with keys: " + Join(names, ", ");
    }
  }
  return "";
}

std::string ParamSpec::DefaultText() const {
  if (default_value.is_null()) return "";
  if (default_value.is_string()) return default_value.get<std::string>();
  if (default_value.is_array()) {
    std::vector<std::string> parts;
    for (const auto& v : default_value) parts.push_back(v.is_string() ? v.get<std::string>() : v.dump());
    return "[" + Join(parts, ", ") + "]";
  }
  return default_value.dump();
}

Eigen::Vector3d Vec3(const nlohmann::json& v) {
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

}  // namespace percept::pipeline
