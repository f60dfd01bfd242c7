#include "percept/pipeline/config.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <filesystem>
#include <map>
#include <regex>
#include <set>

#include <yaml-cpp/yaml.h>

#include "percept/core/strings.h"

namespace percept::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

std::string SourcePos::ToString() const {
  if (line <= 0) return file;
  return file + ":" + std::to_string(line) + ":" + std::to_string(col);
}

std::string ConfigError::ToString() const { return pos.ToString() + ": " + message; }

const StageEntry* PipelineConfig::FindEntry(const std::string& id) const {
  for (const StageEntry& e : stages) {
    if (e.id == id) return &e;
  }
  return nullptr;
}

namespace {

// Positions of every key and value of a raw (unvalidated) tree, by dotted
// path ("camera.params[1]").
struct Positions {
  std::map<std::string, SourcePos> key, value;
  std::set<std::string> from_cli;  // paths set by --set (resolve against cwd)
};

SourcePos PosOf(const std::string& file, const YAML::Mark& m) {
  if (m.line < 0) return SourcePos{file, 0, 0};
  return SourcePos{file, m.line + 1, m.column + 1};
}

std::string Child(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

// YAML -> json with every scalar kept as a string (typed by the schema later)
// and positions recorded. Nulls stay null.
json ToRaw(const YAML::Node& node, const std::string& path, const std::string& file,
           Positions* pos, std::vector<ConfigError>* errors) {
  pos->value[path] = PosOf(file, node.Mark());
  switch (node.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return nullptr;
    case YAML::NodeType::Scalar:
      return node.Scalar();
    case YAML::NodeType::Sequence: {
      json arr = json::array();
      size_t i = 0;
      for (const auto& item : node) {
        arr.push_back(ToRaw(item, path + "[" + std::to_string(i++) + "]", file, pos, errors));
      }
      return arr;
    }
    case YAML::NodeType::Map: {
      json obj = json::object();
      for (auto it = node.begin(); it != node.end(); ++it) {
        const SourcePos kpos = PosOf(file, it->first.Mark());
        if (!it->first.IsScalar()) {
          errors->push_back({kpos, "a key must be a plain name"});
          continue;
        }
        const std::string key = it->first.Scalar();
        const std::string child = Child(path, key);
        if (obj.contains(key)) {
          errors->push_back({kpos, "duplicate key '" + key + "' (first at line " +
                                       std::to_string(pos->key[child].line) + ")"});
          continue;
        }
        pos->key[child] = kpos;
        obj[key] = ToRaw(it->second, child, file, pos, errors);
        if (pos->value[child].line == 0) pos->value[child] = kpos;
      }
      return obj;
    }
  }
  return nullptr;
}

std::string Show(const json& raw) {
  if (raw.is_null()) return "nothing";
  if (raw.is_string()) return "'" + raw.get<std::string>() + "'";
  if (raw.is_array()) return "a list";
  if (raw.is_object()) return "a map";
  return raw.dump();
}

std::optional<int64_t> ParseInt(const std::string& s) {
  if (s.empty()) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (errno != 0 || *end != '\0') return std::nullopt;
  return static_cast<int64_t>(v);
}

std::optional<double> ParseDouble(const std::string& s) {
  if (s.empty()) return std::nullopt;
  const std::string lower = ToLower(s);
  if (lower == ".inf" || lower == "inf") return INFINITY;
  if (lower == "-.inf" || lower == "-inf") return -INFINITY;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (errno == ERANGE || *end != '\0' || std::isnan(v)) return std::nullopt;
  return v;
}

std::optional<bool> ParseBool(const std::string& s) {
  const std::string l = ToLower(s);
  if (l == "true" || l == "yes" || l == "on") return true;
  if (l == "false" || l == "no" || l == "off") return false;
  return std::nullopt;
}

struct Validator {
  const std::string* stage_label;  // "stage 'features'" or "top level"
  const Positions* pos;
  std::string base_dir;  // for relative paths in the file
  std::vector<ConfigError>* errors;

  SourcePos ValuePos(const std::string& path) const {
    auto it = pos->value.find(path);
    if (it != pos->value.end()) return it->second;
    return KeyPos(path);
  }
  SourcePos KeyPos(const std::string& path) const {
    auto it = pos->key.find(path);
    if (it != pos->key.end()) return it->second;
    // Fall back to the closest ancestor with a position.
    std::string p = path;
    while (true) {
      const size_t cut = p.find_last_of(".[");
      if (cut == std::string::npos) break;
      p = p.substr(0, cut);
      auto k = pos->key.find(p);
      if (k != pos->key.end()) return k->second;
    }
    auto root = pos->value.find("");
    return root != pos->value.end() ? root->second : SourcePos{};
  }
  void Error(const SourcePos& p, std::string msg) { errors->push_back({p, std::move(msg)}); }
  std::string KeyLabel(const std::string& path) const {
    return "key '" + path + "' in " + *stage_label;
  }
  void TypeError(const ParamSpec& spec, const std::string& path, const json& raw) {
    Error(ValuePos(path), KeyLabel(path) + ": expected " + spec.AcceptedDescription() + ", got " +
                              Show(raw));
  }

  bool CheckRange(const ParamSpec& spec, const std::string& path, double v, const std::string& text) {
    if ((spec.min && v < *spec.min) || (spec.max && v > *spec.max)) {
      Error(ValuePos(path), KeyLabel(path) + ": " + text + " is out of range; expected " +
                                spec.AcceptedDescription());
      return false;
    }
    return true;
  }

  // Validates `raw` for `spec`; returns the typed value (null on error).
  json Value(const ParamSpec& spec, const std::string& path, const json& raw) {
    switch (spec.type) {
      case ParamType::kBool: {
        if (raw.is_boolean()) return raw;
        std::optional<bool> b;
        if (raw.is_string()) b = ParseBool(raw.get<std::string>());
        if (!b) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        return *b;
      }
      case ParamType::kInt: {
        std::optional<int64_t> v;
        if (raw.is_number_integer()) v = raw.get<int64_t>();
        if (raw.is_string()) v = ParseInt(raw.get<std::string>());
        if (!v) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        if (!CheckRange(spec, path, static_cast<double>(*v), std::to_string(*v))) return nullptr;
        return *v;
      }
      case ParamType::kDouble: {
        std::optional<double> v;
        if (raw.is_number()) v = raw.get<double>();
        if (raw.is_string()) v = ParseDouble(raw.get<std::string>());
        if (!v) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        if (!CheckRange(spec, path, *v, raw.is_string() ? raw.get<std::string>() : raw.dump())) {
          return nullptr;
        }
        return *v;
      }
      case ParamType::kString: {
        if (!raw.is_string()) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        return raw;
      }
      case ParamType::kEnum: {
        if (!raw.is_string()) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        const std::string s = raw.get<std::string>();
        if (std::find(spec.choices.begin(), spec.choices.end(), s) == spec.choices.end()) {
          std::string msg = KeyLabel(path) + ": '" + s + "' is not accepted; expected " +
                            spec.AcceptedDescription();
          const std::string near = ClosestMatch(s, spec.choices);
          if (!near.empty()) msg += "; did you mean '" + near + "'?";
          Error(ValuePos(path), msg);
          return nullptr;
        }
        return s;
      }
      case ParamType::kPath: {
        if (!raw.is_string() || raw.get<std::string>().empty()) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        const std::string given = raw.get<std::string>();
        fs::path p(given);
        if (p.is_relative()) {
          p = (pos->from_cli.count(path) ? fs::current_path() : fs::path(base_dir)) / p;
        }
        p = p.lexically_normal();
        std::error_code ec;
        const bool exists = fs::exists(p, ec);
        const bool is_dir = fs::is_directory(p, ec);
        std::string problem;
        switch (spec.path_kind) {
          case PathKind::kAny: break;
          case PathKind::kExistingFile:
            if (!exists) problem = "file '" + p.string() + "' does not exist";
            else if (is_dir) problem = "'" + p.string() + "' is a folder, expected a file";
            break;
          case PathKind::kExistingDir:
            if (!exists) problem = "folder '" + p.string() + "' does not exist";
            else if (!is_dir) problem = "'" + p.string() + "' is a file, expected a folder";
            break;
          case PathKind::kExistingPath:
            if (!exists) problem = "'" + p.string() + "' does not exist";
            break;
        }
        if (!problem.empty()) {
          Error(ValuePos(path), KeyLabel(path) + ": " + problem +
                                    (given != p.string() ? " (given as '" + given + "')" : ""));
          return nullptr;
        }
        return p.string();
      }
      case ParamType::kDoubleList:
      case ParamType::kStringList: {
        json items = raw;
        if (raw.is_string() && spec.type == ParamType::kStringList) items = json::array({raw});
        if (!items.is_array()) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        if (items.size() < spec.min_items || (spec.max_items && items.size() > spec.max_items)) {
          Error(ValuePos(path), KeyLabel(path) + ": got " + std::to_string(items.size()) +
                                    " items; expected " + spec.AcceptedDescription());
          return nullptr;
        }
        json out = json::array();
        bool ok = true;
        for (size_t i = 0; i < items.size(); ++i) {
          const std::string ipath = path + "[" + std::to_string(i) + "]";
          ParamSpec item;
          item.name = spec.name;
          if (spec.type == ParamType::kDoubleList) {
            item.type = ParamType::kDouble;
            item.min = spec.min;
            item.max = spec.max;
          } else {
            item.type = spec.choices.empty() ? ParamType::kString : ParamType::kEnum;
            item.choices = spec.choices;
          }
          json v = Value(item, ipath, items[i]);
          if (v.is_null()) ok = false;
          out.push_back(v);
        }
        return ok ? out : json(nullptr);
      }
      case ParamType::kObject: {
        if (raw.is_null()) return Object(spec.fields, path, json::object());
        if (!raw.is_object()) {
          TypeError(spec, path, raw);
          return nullptr;
        }
        return Object(spec.fields, path, raw);
      }
    }
    return nullptr;
  }

  // Validates a map against `specs`: unknown keys, missing required keys,
  // defaults. Keys in `reserved` are skipped (id, input).
  json Object(const std::vector<ParamSpec>& specs, const std::string& prefix, const json& raw,
              const std::set<std::string>& reserved = {}) {
    json out = json::object();
    std::vector<std::string> names;
    for (const auto& s : specs) names.push_back(s.name);
    for (auto it = raw.begin(); it != raw.end(); ++it) {
      if (reserved.count(it.key())) continue;
      if (std::find(names.begin(), names.end(), it.key()) == names.end()) {
        const std::string path = Child(prefix, it.key());
        std::string msg = "unknown key '" + path + "' in " + *stage_label;
        const std::string near = ClosestMatch(it.key(), names);
        if (!near.empty()) {
          msg += "; did you mean '" + Child(prefix, near) + "'?";
        } else if (names.empty()) {
          msg += "; it takes no parameters";
        } else {
          msg += "; accepted keys: " + Join(names, ", ");
        }
        Error(KeyPos(path), msg);
      }
    }
    for (const ParamSpec& s : specs) {
      const std::string path = Child(prefix, s.name);
      if (!raw.contains(s.name) || raw[s.name].is_null()) {
        if (s.required) {
          Error(KeyPos(prefix), *stage_label + " is missing the required key '" + path +
                                    "' (" + s.AcceptedDescription() + ")");
        } else if (s.type == ParamType::kObject) {
          // An absent map takes its fields' defaults, unless one is required.
          bool any_required = false;
          for (const ParamSpec& f : s.fields) any_required |= f.required;
          if (!any_required) out[s.name] = Object(s.fields, path, json::object());
        } else if (!s.default_value.is_null()) {
          out[s.name] = s.default_value;
        }
        continue;
      }
      json v = Value(s, path, raw[s.name]);
      if (!v.is_null()) out[s.name] = v;
    }
    return out;
  }
};

// Sets raw[path] = value for a dotted path, creating maps on the way.
void SetPath(json* root, const std::vector<std::string>& keys, const json& value) {
  json* node = root;
  for (size_t i = 0; i + 1 < keys.size(); ++i) {
    if (!node->is_object()) *node = json::object();
    node = &(*node)[keys[i]];
  }
  if (!node->is_object()) *node = json::object();
  (*node)[keys.back()] = value;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t cut = s.find(sep, start);
    out.push_back(s.substr(start, cut - start));
    if (cut == std::string::npos) break;
    start = cut + 1;
  }
  return out;
}

struct RawEntry {
  std::string type;
  std::string id;
  SourcePos pos;
  json raw = json::object();
  Positions positions;
};

const std::vector<std::string> kTopKeys = {"version", "workspace", "threads", "seed", "stages"};

}  // namespace

LoadResult LoadConfigFromString(const std::string& text, const std::string& path,
                                const StageRegistry& registry, const ConfigOverrides& overrides) {
  LoadResult result;
  std::vector<ConfigError>& errors = result.errors;
  const std::string base_dir =
      fs::absolute(fs::path(path)).parent_path().lexically_normal().string();

  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    errors.push_back({PosOf(path, e.mark), "invalid YAML: " + e.msg});
    return result;
  }
  if (!root.IsMap()) {
    errors.push_back({SourcePos{path, 1, 1},
                      "expected a map with keys version, workspace, threads, seed and stages"});
    return result;
  }

  // Top level.
  Positions top_pos;
  top_pos.value[""] = SourcePos{path, 1, 1};
  std::vector<RawEntry> entries;
  json top = json::object();
  for (auto it = root.begin(); it != root.end(); ++it) {
    const SourcePos kpos = PosOf(path, it->first.Mark());
    const std::string key = it->first.IsScalar() ? it->first.Scalar() : "";
    if (std::find(kTopKeys.begin(), kTopKeys.end(), key) == kTopKeys.end()) {
      std::string msg = "unknown top-level key '" + key + "'";
      const std::string near = ClosestMatch(key, kTopKeys);
      msg += near.empty() ? "; accepted keys: " + Join(kTopKeys, ", ")
                          : "; did you mean '" + near + "'?";
      errors.push_back({kpos, msg});
      continue;
    }
    top_pos.key[key] = kpos;
    if (key == "stages") continue;
    top[key] = ToRaw(it->second, key, path, &top_pos, &errors);
  }

  const YAML::Node stages = root["stages"];
  if (!stages || stages.IsNull()) {
    errors.push_back({SourcePos{path, 1, 1}, "missing the key 'stages' (a list of stages)"});
  } else if (!stages.IsSequence() || stages.size() == 0) {
    errors.push_back({PosOf(path, stages.Mark()),
                      "'stages' must be a non-empty list of one-key maps, e.g. "
                      "'- import_images: {path: images}'"});
  } else {
    for (const auto& item : stages) {
      RawEntry e;
      e.pos = PosOf(path, item.Mark());
      YAML::Node params;
      if (item.IsScalar()) {
        e.type = item.Scalar();
      } else if (item.IsMap() && item.size() == 1) {
        e.type = item.begin()->first.Scalar();
        e.pos = PosOf(path, item.begin()->first.Mark());
        params = item.begin()->second;
      } else {
        errors.push_back({e.pos, "each stage must be a one-key map 'TYPE: {parameters}'"});
        continue;
      }
      e.positions.value[""] = e.pos;
      e.positions.key[""] = e.pos;
      if (params && !params.IsNull()) {
        if (!params.IsMap()) {
          errors.push_back({PosOf(path, params.Mark()),
                            "the parameters of stage '" + e.type + "' must be a map"});
          continue;
        }
        e.raw = ToRaw(params, "", path, &e.positions, &errors);
        e.positions.value[""] = e.pos;
      }
      entries.push_back(std::move(e));
    }
  }

  // Entry ids (needed to apply --set).
  for (RawEntry& e : entries) {
    e.id = e.type;
    if (e.raw.contains("id") && e.raw["id"].is_string()) e.id = e.raw["id"].get<std::string>();
  }

  // Overrides.
  for (const std::string& expr : overrides.sets) {
    const SourcePos cli{"--set " + expr, 0, 0};
    const size_t eq = expr.find('=');
    if (eq == std::string::npos || eq == 0) {
      errors.push_back({cli, "expected STAGE.KEY=VALUE (or ID.KEY=VALUE)"});
      continue;
    }
    const std::vector<std::string> keys = Split(expr.substr(0, eq), '.');
    json value;
    Positions scratch;
    try {
      value = ToRaw(YAML::Load(expr.substr(eq + 1)), "", cli.file, &scratch, &errors);
    } catch (const YAML::Exception& ex) {
      errors.push_back({cli, "invalid value: " + ex.msg});
      continue;
    }
    if (keys.size() == 1) {
      if (keys[0] == "stages" ||
          std::find(kTopKeys.begin(), kTopKeys.end(), keys[0]) == kTopKeys.end()) {
        errors.push_back({cli, "'" + keys[0] + "' is not a top-level setting (version, workspace, "
                               "threads, seed) nor STAGE.KEY"});
        continue;
      }
      top[keys[0]] = value;
      top_pos.key[keys[0]] = top_pos.value[keys[0]] = cli;
      top_pos.from_cli.insert(keys[0]);
      continue;
    }
    std::vector<RawEntry*> matches;
    for (RawEntry& e : entries) {
      if (e.id == keys[0]) matches.push_back(&e);
    }
    if (matches.empty()) {
      for (RawEntry& e : entries) {
        if (e.type == keys[0]) matches.push_back(&e);
      }
    }
    if (matches.size() != 1) {
      std::vector<std::string> ids;
      for (const RawEntry& e : entries) ids.push_back(e.id);
      std::string msg = matches.empty() ? "no stage entry '" + keys[0] + "' in the config"
                                        : "stage type '" + keys[0] +
                                              "' is used more than once; name the entry by its id";
      const std::string near = ClosestMatch(keys[0], ids);
      if (matches.empty() && !near.empty()) msg += "; did you mean '" + near + "'?";
      msg += " (entries: " + Join(ids, ", ") + ")";
      errors.push_back({cli, msg});
      continue;
    }
    RawEntry& e = *matches[0];
    const std::vector<std::string> sub(keys.begin() + 1, keys.end());
    SetPath(&e.raw, sub, value);
    const std::string dotted = Join(sub, ".");
    e.positions.key[dotted] = e.positions.value[dotted] = cli;
    e.positions.from_cli.insert(dotted);
    for (const auto& [p, sp] : scratch.value) {
      const std::string full = p.empty() ? dotted : dotted + (p[0] == '[' ? "" : ".") + p;
      e.positions.key[full] = e.positions.value[full] = cli;
      e.positions.from_cli.insert(full);
    }
  }

  // Top-level values.
  PipelineConfig config;
  config.path = path;
  {
    const std::string label = "the top level";
    Validator v{&label, &top_pos, base_dir, &errors};
    if (!top.contains("version")) {
      errors.push_back({SourcePos{path, 1, 1}, "missing 'version: 1' at the top level"});
    } else {
      ParamSpec spec = ParamSpec::Int("version", 1).Range(1, 1);
      json val = v.Value(spec, "version", top["version"]);
      if (val.is_number()) config.version = val.get<int>();
    }
    ParamSpec threads = ParamSpec::Int("threads", 0).Range(0, 1024);
    if (top.contains("threads")) {
      json val = v.Value(threads, "threads", top["threads"]);
      if (val.is_number()) config.threads = val.get<int>();
    }
    ParamSpec seed = ParamSpec::Int("seed", 0).Min(0);
    if (top.contains("seed")) {
      json val = v.Value(seed, "seed", top["seed"]);
      if (val.is_number()) config.seed = val.get<uint64_t>();
    }
    if (overrides.threads) config.threads = *overrides.threads;
    if (overrides.workspace) {
      config.workspace = fs::absolute(*overrides.workspace).lexically_normal().string();
    } else if (top.contains("workspace")) {
      ParamSpec ws = ParamSpec::Path("workspace", PathKind::kAny);
      json val = v.Value(ws, "workspace", top["workspace"]);
      if (val.is_string()) config.workspace = val.get<std::string>();
    } else {
      config.workspace =
          fs::absolute(fs::path("runs") / fs::path(path).stem()).lexically_normal().string();
    }
  }

  // Stages.
  std::map<std::string, size_t> seen_ids;
  for (size_t i = 0; i < entries.size(); ++i) {
    RawEntry& e = entries[i];
    const StageDef* def = registry.Find(e.type);
    if (def == nullptr) {
      std::string msg = "unknown stage '" + e.type + "'";
      const std::string near = ClosestMatch(e.type, registry.Types());
      msg += near.empty() ? "; known stages: " + Join(registry.Types(), ", ")
                          : "; did you mean '" + near + "'?";
      errors.push_back({e.pos, msg});
      continue;
    }
    std::string label = "stage '" + e.type + "'";
    if (e.id != e.type) label += " (id '" + e.id + "')";
    Validator v{&label, &e.positions, base_dir, &errors};

    StageEntry entry;
    entry.type = e.type;
    entry.id = e.id;
    entry.pos = e.pos;
    static const std::regex kIdPattern("[A-Za-z0-9_-]+");
    if (e.raw.contains("id") && (!e.raw["id"].is_string() ||
                                 !std::regex_match(e.raw["id"].get<std::string>(), kIdPattern))) {
      v.Error(v.ValuePos("id"), "key 'id' in " + label +
                                    ": expected a name of letters, digits, '_' and '-', got " +
                                    Show(e.raw["id"]));
    }
    auto dup = seen_ids.find(e.id);
    if (dup != seen_ids.end()) {
      v.Error(e.pos, "entry id '" + e.id + "' is used twice (first at line " +
                         std::to_string(entries[dup->second].pos.line) +
                         "); give each entry its own 'id:'");
    } else {
      seen_ids[e.id] = i;
    }
    if (e.raw.contains("input")) {
      json in = e.raw["input"];
      if (in.is_string()) in = json::array({in});
      if (!in.is_array()) {
        v.Error(v.ValuePos("input"), "key 'input' in " + label +
                                         ": expected an entry id or a list of entry ids");
      } else {
        std::vector<std::string> earlier;
        for (size_t j = 0; j < i; ++j) earlier.push_back(entries[j].id);
        for (size_t k = 0; k < in.size(); ++k) {
          const std::string id = in[k].is_string() ? in[k].get<std::string>() : in[k].dump();
          if (std::find(earlier.begin(), earlier.end(), id) == earlier.end()) {
            std::string msg = "key 'input' in " + label + ": '" + id +
                              "' is not the id of an earlier entry";
            const std::string near = ClosestMatch(id, earlier);
            if (!near.empty()) msg += "; did you mean '" + near + "'?";
            v.Error(v.ValuePos(in.size() == 1 && e.raw["input"].is_string()
                                   ? "input"
                                   : "input[" + std::to_string(k) + "]"),
                    msg);
          } else {
            entry.input_ids.push_back(id);
          }
        }
      }
    }
    const size_t errors_before = errors.size();
    entry.params = v.Object(def->params, "", e.raw, {"id", "input"});
    if (errors.size() == errors_before && def->validate) {
      for (const auto& [key, msg] : def->validate(entry.params)) {
        v.Error(v.ValuePos(key), "key '" + key + "' in " + label + ": " + msg);
      }
    }
    // Inputs must be produced by an earlier entry.
    for (const InputSpec& in : def->inputs) {
      // An input chosen by a parameter must name an earlier entry.
      const bool named = !in.entry_param.empty() && entry.params.contains(in.entry_param) &&
                         entry.params[in.entry_param].is_string() &&
                         !entry.params[in.entry_param].get<std::string>().empty();
      if (named) {
        const std::string id = entry.params[in.entry_param].get<std::string>();
        std::vector<std::string> earlier;
        for (size_t j = 0; j < i; ++j) earlier.push_back(entries[j].id);
        if (std::find(earlier.begin(), earlier.end(), id) == earlier.end()) {
          std::string msg = "key '" + in.entry_param + "' in " + label + ": '" + id +
                            "' is not the id of an earlier entry";
          const std::string near = ClosestMatch(id, earlier);
          if (!near.empty()) msg += "; did you mean '" + near + "'?";
          v.Error(v.ValuePos(in.entry_param), msg);
          continue;
        }
      }
      if (!in.required && !named) continue;
      bool found = false;
      for (size_t j = 0; j < i && !found; ++j) {
        const StageDef* other = registry.Find(entries[j].type);
        if (other == nullptr) continue;
        if (!MayFeed(in, entry.params, entry.input_ids, entries[j].id)) continue;
        for (const OutputSpec& out : other->outputs) found |= out.kind == in.kind;
      }
      if (!found && named) {
        v.Error(v.ValuePos(in.entry_param),
                "key '" + in.entry_param + "' in " + label + ": entry '" +
                    entry.params[in.entry_param].get<std::string>() + "' produces no '" +
                    in.kind + "'");
        continue;
      }
      if (!found) {
        std::vector<std::string> producers;
        for (const auto& [type, d] : registry.defs()) {
          for (const OutputSpec& out : d.outputs) {
            if (out.kind == in.kind) producers.push_back(type);
          }
        }
        v.Error(e.pos, label + " needs a '" + in.kind + "' input, but no earlier " +
                           (entry.input_ids.empty() ? "stage" : "entry named in 'input'") +
                           " produces one" +
                           (producers.empty() ? "" : "; stages that do: " + Join(producers, ", ")));
      }
    }
    config.stages.push_back(std::move(entry));
  }

  std::stable_sort(errors.begin(), errors.end(), [](const ConfigError& a, const ConfigError& b) {
    const int la = a.pos.line == 0 ? INT32_MAX : a.pos.line;
    const int lb = b.pos.line == 0 ? INT32_MAX : b.pos.line;
    return la != lb ? la < lb : a.pos.col < b.pos.col;
  });
  if (errors.empty()) result.config = std::move(config);
  return result;
}

LoadResult LoadConfig(const std::string& path, const StageRegistry& registry,
                      const ConfigOverrides& overrides) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    LoadResult r;
    r.errors.push_back({SourcePos{path, 0, 0}, "no such config file"});
    return r;
  }
  if (fs::is_directory(path, ec)) {
    LoadResult r;
    r.errors.push_back({SourcePos{path, 0, 0}, "is a folder, expected a YAML config file"});
    return r;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    LoadResult r;
    r.errors.push_back({SourcePos{path, 0, 0}, std::string("cannot read: ") + std::strerror(errno)});
    return r;
  }
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return LoadConfigFromString(text, path, registry, overrides);
}

}  // namespace percept::pipeline
