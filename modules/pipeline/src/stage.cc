#include "percept/pipeline/stage.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <thread>

#include "percept/core/strings.h"

namespace percept::pipeline {

StageContext::StageContext(std::string entry_id, const StageDef* def, nlohmann::json params,
                           std::string workspace, std::string output_dir,
                           std::map<std::string, Artifact> inputs, int threads, uint64_t seed,
                           const std::atomic<bool>* cancel_flag)
    : entry_id_(std::move(entry_id)),
      def_(def),
      params_(std::move(params)),
      workspace_(std::move(workspace)),
      output_dir_(std::move(output_dir)),
      inputs_(std::move(inputs)),
      threads_(threads),
      seed_(seed),
      cancel_flag_(cancel_flag) {
  if (const char* d = std::getenv("PERCEPT_TEST_TICK_DELAY_MS")) tick_delay_ms_ = std::atoi(d);
}

bool MayFeed(const InputSpec& in, const nlohmann::json& params,
             const std::vector<std::string>& input_ids, const std::string& candidate_id) {
  if (!in.entry_param.empty() && params.contains(in.entry_param) &&
      params[in.entry_param].is_string() && !params[in.entry_param].get<std::string>().empty()) {
    return params[in.entry_param].get<std::string>() == candidate_id;
  }
  return input_ids.empty() ||
         std::find(input_ids.begin(), input_ids.end(), candidate_id) != input_ids.end();
}

const Artifact* StageContext::Input(const std::string& slot) const {
  auto it = inputs_.find(slot);
  return it == inputs_.end() ? nullptr : &it->second;
}

std::string StageContext::InputPath(const std::string& slot) const {
  const Artifact* a = Input(slot);
  return a == nullptr ? std::string() : workspace_ + "/" + a->path;
}

void StageContext::AddOutput(const std::string& kind, const std::string& relative) {
  outputs_.emplace_back(kind, relative);
}

void StageContext::Publish(const std::string& relative, const std::string& dest) {
  published_.emplace_back(relative, dest);
}

bool StageContext::Cancelled() const { return cancel_flag_ != nullptr && cancel_flag_->load(); }

Status StageContext::Tick() {
  if (tick_delay_ms_ > 0) std::this_thread::sleep_for(std::chrono::milliseconds(tick_delay_ms_));
  if (Cancelled()) return percept::Cancelled("interrupted in stage '" + entry_id_ + "'");
  return Status::Ok();
}

namespace {

Status CheckSpecs(const std::string& where, const std::vector<ParamSpec>& specs) {
  for (size_t i = 0; i < specs.size(); ++i) {
    const ParamSpec& s = specs[i];
    if (s.name.empty() || s.doc.empty()) {
      return Internal(where + ": parameter " + std::to_string(i) + " needs a name and a doc");
    }
    if (s.name == "id" || s.name == "input") {
      return Internal(where + ": parameter name '" + s.name + "' is reserved");
    }
    for (size_t j = 0; j < i; ++j) {
      if (specs[j].name == s.name) return Internal(where + ": duplicate parameter " + s.name);
    }
    if (s.type == ParamType::kObject) PERCEPT_RETURN_IF_ERROR(CheckSpecs(where + "." + s.name, s.fields));
  }
  return Status::Ok();
}

void ParamRows(std::ostringstream& os, const std::vector<ParamSpec>& specs, const std::string& prefix) {
  for (const ParamSpec& s : specs) {
    std::string def = s.required ? "required" : s.DefaultText();
    if (def.empty()) def = "—";
    os << "| `" << prefix << s.name << "` | " << ParamTypeName(s.type) << " | `" << def << "` | "
       << s.AcceptedDescription() << " | " << s.doc << " |\n";
    if (s.type == ParamType::kObject) ParamRows(os, s.fields, prefix + s.name + ".");
  }
}

void ParamLines(std::ostringstream& os, const std::vector<ParamSpec>& specs, const std::string& prefix) {
  for (const ParamSpec& s : specs) {
    std::string def = s.required ? "required" : s.DefaultText();
    os << "  " << prefix << s.name << " (" << ParamTypeName(s.type);
    if (!def.empty()) os << ", " << (s.required ? "" : "default ") << def;
    os << ")\n      " << s.doc << "\n      accepts " << s.AcceptedDescription() << "\n";
    if (s.type == ParamType::kObject) ParamLines(os, s.fields, prefix + s.name + ".");
  }
}

}  // namespace

Status StageRegistry::Register(StageDef def) {
  if (def.type.empty() || !def.run) return Internal("stage definition needs a type and a run function");
  if (defs_.count(def.type)) return Internal("stage '" + def.type + "' registered twice");
  PERCEPT_RETURN_IF_ERROR(CheckSpecs("stage " + def.type, def.params));
  for (size_t i = 0; i < def.inputs.size(); ++i) {
    const InputSpec& in = def.inputs[i];
    for (size_t j = 0; j < i; ++j) {
      if (def.inputs[j].slot() == in.slot()) {
        return Internal("stage '" + def.type + "': two inputs named '" + in.slot() +
                        "'; give them distinct InputSpec::name");
      }
    }
    if (in.entry_param.empty()) continue;
    bool declared = false;
    for (const ParamSpec& p : def.params) {
      declared |= p.name == in.entry_param && p.type == ParamType::kString;
    }
    if (!declared) {
      return Internal("stage '" + def.type + "': input '" + in.slot() +
                      "' is chosen by parameter '" + in.entry_param +
                      "', which is not a declared string parameter");
    }
  }
  defs_.emplace(def.type, std::move(def));
  return Status::Ok();
}

const StageDef* StageRegistry::Find(const std::string& type) const {
  auto it = defs_.find(type);
  return it == defs_.end() ? nullptr : &it->second;
}

std::vector<std::string> StageRegistry::Types() const {
  std::vector<std::string> out;
  for (const auto& [type, def] : defs_) out.push_back(type);
  return out;
}

namespace {

// "cloud", "cloud (optional)", "cloud as target (entry named by `target`)".
std::string InputLabel(const InputSpec& in, const std::string& quote = "") {
  std::string s = quote + in.kind + quote;
  if (!in.name.empty()) s += " as " + in.name;
  if (!in.entry_param.empty()) s += " (entry named by " + quote + in.entry_param + quote + ")";
  if (!in.required) s += " (optional)";
  return s;
}

}  // namespace

std::string StagesMarkdown(const StageRegistry& registry) {
  std::ostringstream os;
  os << "# Stages\n\n"
     << "Generated by `percept stages --markdown`; do not edit by hand (a test checks it is current).\n\n"
     << "Every stage entry may also set `id:` (a name for the entry, needed when a type is used twice)\n"
     << "and `input:` (an entry id, or a list of them, to take inputs from instead of the latest).\n\n";
  os << "| stage | module | consumes | produces | summary |\n|---|---|---|---|---|\n";
  for (const auto& [type, def] : registry.defs()) {
    std::vector<std::string> in, out;
    for (const auto& i : def.inputs) in.push_back(InputLabel(i));
    for (const auto& o : def.outputs) out.push_back(o.kind);
    os << "| [`" << type << "`](#" << type << ") | " << def.module << " | "
       << (in.empty() ? "—" : Join(in, ", ")) << " | " << (out.empty() ? "—" : Join(out, ", "))
       << " | " << def.summary << " |\n";
  }
  for (const auto& [type, def] : registry.defs()) {
    os << "\n## " << type << "\n\n" << def.summary << " (module `" << def.module
       << "`, version " << def.version << ")\n\n";
    if (!def.inputs.empty()) {
      os << "Inputs:\n";
      for (const auto& i : def.inputs) {
        os << "- " << InputLabel(i, "`") << ": " << i.doc << "\n";
      }
      os << "\n";
    }
    if (!def.outputs.empty()) {
      os << "Outputs:\n";
      for (const auto& o : def.outputs) os << "- `" << o.kind << "`: " << o.doc << "\n";
      os << "\n";
    }
    if (def.params.empty()) {
      os << "No parameters.\n";
    } else {
      os << "| key | type | default | accepts | description |\n|---|---|---|---|---|\n";
      ParamRows(os, def.params, "");
    }
  }
  return os.str();
}

std::string StageHelp(const StageDef& def) {
  std::ostringstream os;
  os << def.type << " — " << def.summary << "\n  module " << def.module << ", version "
     << def.version << "\n";
  for (const auto& i : def.inputs) {
    os << "  consumes " << InputLabel(i) << ": " << i.doc << "\n";
  }
  for (const auto& o : def.outputs) os << "  produces " << o.kind << ": " << o.doc << "\n";
  os << "parameters:\n";
  if (def.params.empty()) os << "  (none)\n";
  ParamLines(os, def.params, "");
  return os.str();
}

}  // namespace percept::pipeline
