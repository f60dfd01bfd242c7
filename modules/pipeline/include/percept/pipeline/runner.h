// Runs a validated pipeline in its workspace: resolves inputs, skips stages
// whose cache key and outputs are unchanged, writes each stage's outputs to a
// temporary folder and moves them in only on success, keeps manifest.json
// (updated only after a stage's outputs are complete) and report.json.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/core/status.h"
#include "percept/pipeline/config.h"
#include "percept/pipeline/stage.h"

namespace percept::pipeline {

struct RunOptions {
  bool force = false;  // rerun every stage
  std::string from;    // rerun this entry and every later one
  std::string only;    // run only this entry (inputs from the manifest)
};

struct StageRecord {
  std::string id, type;
  std::string status;  // ran, cached, skipped, failed, cancelled
  double wall_s = 0, cpu_s = 0, peak_rss_mb = 0;
  nlohmann::json metrics = nlohmann::json::object();
  std::vector<Artifact> outputs;
  std::string error;
};

struct RunReport {
  Status status;
  std::string workspace;
  double wall_s = 0;
  std::vector<StageRecord> stages;
  nlohmann::json ToJson() const;
};

// SIGINT support: the CLI's handler calls RequestCancel(); the running stage
// sees StageContext::Cancelled() and the runner registers nothing partial.
void RequestCancel();
// Clears a request (for tests and long-lived library users).
void ResetCancel();
const std::atomic<bool>* CancelFlag();

// Validates options against the config (unknown --from/--only ids are usage
// errors) and runs. The report is also written to WORKSPACE/report.json.
RunReport RunPipeline(const PipelineConfig& config, const StageRegistry& registry,
                      const RunOptions& options);

}  // namespace percept::pipeline
