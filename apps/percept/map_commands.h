// `percept map`: a generated pipeline, scan_graph -> occupancy_map (and the
// elevation and MLS maps when asked), run in a temporary workspace (or
// --workspace); the results are copied into --out and a summary is printed:
// scans, loop closures, ATE (with --ground-truth), map sizes.
#pragma once

#include <string>

#include "percept/pipeline/runner.h"

namespace percept::app {

struct MapArgs {
  std::string scans;         // folder of scans (or --graph)
  std::string poses;         // optional pose file for --scans
  std::string graph;         // OctoMap .graph
  std::string out;           // folder; required
  double resolution = 0.1;   // occupancy (and elevation / MLS cell) size, metres
  double max_range = -1;     // occupancy: rays cut at this range; < 0 unlimited
  std::string maps = "occupancy";  // comma-separated: occupancy, elevation, mls
  std::string ground_truth;  // optional pose file
  std::string units = "m";
  bool no_optimize = false;  // take the poses as they are
  std::string workspace;
};

std::string MapConfigYaml(const MapArgs& args, std::string* error);
int FinishMap(const MapArgs& args, const pipeline::RunReport& report);

}  // namespace percept::app
