// What a stage is: a schema, input and output artifact kinds, and a function
// that reads validated parameters, calls a module's plain C++ API and writes
// artifacts into a folder the runner gives it. Stages never read YAML or
// touch the workspace layout themselves.
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/core/status.h"
#include "percept/pipeline/schema.h"

namespace percept::pipeline {

// A file or folder in the workspace, with its content hash.
struct Artifact {
  std::string kind;      // images, features, reconstruction, cloud, ...
  std::string path;      // relative to the workspace
  std::string hash;      // SHA-256 of the content (folders: of the sorted files)
  std::string producer;  // entry id
};

struct InputSpec {
  InputSpec() = default;
  InputSpec(std::string kind_, bool required_, std::string doc_, std::string name_ = "",
            std::string entry_param_ = "")
      : kind(std::move(kind_)),
        required(required_),
        doc(std::move(doc_)),
        name(std::move(name_)),
        entry_param(std::move(entry_param_)) {}

  std::string kind;
  bool required = true;
  std::string doc;
  // The name the stage reads the input by (StageContext::Input); empty: the
  // kind. Two inputs of one kind (register's source and target clouds) need
  // distinct names.
  std::string name;
  // A string parameter of the stage whose value, when not empty, is the id of
  // the earlier entry that feeds this input (`register: {target: ref}`); it
  // takes precedence over `input:` for this input.
  std::string entry_param;

  const std::string& slot() const { return name.empty() ? kind : name; }
};

// Whether the entry `candidate_id` may feed input `in` of an entry whose
// `input:` list is `input_ids` and whose validated parameters are `params`.
bool MayFeed(const InputSpec& in, const nlohmann::json& params,
             const std::vector<std::string>& input_ids, const std::string& candidate_id);

struct OutputSpec {
  std::string kind;
  std::string doc;
};

class StageContext;

struct StageDef {
  std::string type;     // "import_images"
  int version = 1;      // bump when outputs change for the same inputs
  std::string module;   // "core"
  std::string summary;  // one line
  std::vector<ParamSpec> params;
  std::vector<InputSpec> inputs;
  std::vector<OutputSpec> outputs;
  std::function<Status(StageContext&)> run;
  // Optional cross-field checks on validated parameters. Return messages
  // "key: what is wrong"; the runner adds file:line:col.
  std::function<std::vector<std::pair<std::string, std::string>>(const nlohmann::json&)>
      validate;
};

// Everything a running stage may use.
class StageContext {
 public:
  StageContext(std::string entry_id, const StageDef* def, nlohmann::json params,
               std::string workspace, std::string output_dir,
               std::map<std::string, Artifact> inputs, int threads, uint64_t seed,
               const std::atomic<bool>* cancel_flag);

  const std::string& entry_id() const { return entry_id_; }
  const StageDef& def() const { return *def_; }
  const nlohmann::json& params() const { return params_; }
  int threads() const { return threads_; }
  uint64_t seed() const { return seed_; }

  // The artifact feeding the input named `slot` (InputSpec::slot(): its name,
  // else its kind), or nullptr (optional inputs).
  const Artifact* Input(const std::string& slot) const;
  // Absolute path of an input artifact.
  std::string InputPath(const std::string& slot) const;

  // The folder this stage writes into. The runner moves it into the
  // workspace only when the stage returns OK.
  const std::string& output_dir() const { return output_dir_; }
  // Registers `relative` (a file or folder inside output_dir) as an artifact.
  void AddOutput(const std::string& kind, const std::string& relative);
  // After the stage commits, `relative` is also copied to WORKSPACE/`dest`
  // (well-known outputs such as sparse/0 and points.ply).
  void Publish(const std::string& relative, const std::string& dest);

  nlohmann::json& metrics() { return metrics_; }

  // True once SIGINT was received: stop at the next convenient point and
  // return Cancelled. Tick() also honours the test hook
  // PERCEPT_TEST_TICK_DELAY_MS (a sleep per work item, to test interrupts).
  bool Cancelled() const;
  Status Tick();

  const std::vector<std::pair<std::string, std::string>>& outputs() const { return outputs_; }
  const std::vector<std::pair<std::string, std::string>>& published() const { return published_; }

 private:
  std::string entry_id_;
  const StageDef* def_;
  nlohmann::json params_;
  std::string workspace_;
  std::string output_dir_;
  std::map<std::string, Artifact> inputs_;
  int threads_;
  uint64_t seed_;
  const std::atomic<bool>* cancel_flag_;
  nlohmann::json metrics_ = nlohmann::json::object();
  std::vector<std::pair<std::string, std::string>> outputs_;    // kind, relative
  std::vector<std::pair<std::string, std::string>> published_;  // relative, dest
  int tick_delay_ms_ = 0;
};

class StageRegistry {
 public:
  // Fails on a duplicate type or a malformed schema (a programming error).
  Status Register(StageDef def);
  const StageDef* Find(const std::string& type) const;
  std::vector<std::string> Types() const;  // sorted
  const std::map<std::string, StageDef>& defs() const { return defs_; }

 private:
  std::map<std::string, StageDef> defs_;
};

// Markdown reference of every stage (docs/stages.md), and plain help for one.
std::string StagesMarkdown(const StageRegistry& registry);
std::string StageHelp(const StageDef& def);

}  // namespace percept::pipeline
