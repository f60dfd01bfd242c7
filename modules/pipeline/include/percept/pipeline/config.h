// The pipeline config (DESIGN.md §4): version, workspace, threads, seed and an
// ordered list of stages, each a one-key map "type: {params}". Loading
// validates the whole file against the stage schemas and reports every error
// with file:line:col, the key, what is accepted and "did you mean".
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/pipeline/stage.h"

namespace percept::pipeline {

struct SourcePos {
  std::string file;  // config path as given, or "--set EXPR"
  int line = 0;      // 1-based; 0 = no position (command line)
  int col = 0;
  std::string ToString() const;
};

struct ConfigError {
  SourcePos pos;
  std::string message;
  std::string ToString() const;  // "file:line:col: message"
};

struct StageEntry {
  std::string id;    // `id:` or the type
  std::string type;
  nlohmann::json params;  // validated, defaults filled, paths absolute
  std::vector<std::string> input_ids;  // from `input:`; empty = latest of each kind
  SourcePos pos;
};

struct PipelineConfig {
  std::string path;  // as given
  int version = 1;
  std::string workspace;  // absolute
  int threads = 0;        // 0 = all cores
  uint64_t seed = 0;
  std::vector<StageEntry> stages;

  const StageEntry* FindEntry(const std::string& id) const;
};

struct ConfigOverrides {
  std::vector<std::string> sets;  // "stage.key=value" or "id.key.sub=value"
  std::optional<std::string> workspace;  // relative to the current folder
  std::optional<int> threads;
};

struct LoadResult {
  std::optional<PipelineConfig> config;
  std::vector<ConfigError> errors;  // every error found, in file order
  bool ok() const { return config.has_value() && errors.empty(); }
};

LoadResult LoadConfig(const std::string& path, const StageRegistry& registry,
                      const ConfigOverrides& overrides = {});
// For tests and tools: `text` as if read from `path`.
LoadResult LoadConfigFromString(const std::string& text, const std::string& path,
                                const StageRegistry& registry,
                                const ConfigOverrides& overrides = {});

}  // namespace percept::pipeline
