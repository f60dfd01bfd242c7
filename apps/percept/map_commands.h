// `percept map`: a generated pipeline, scan_graph -> occupancy_map (and the
// elevation and MLS maps when asked), run in a temporary workspace (or
// --workspace); the results are copied into --out and a summary is printed:
// scans, loop closures, ATE (with --ground-truth), map sizes. `percept align
// --scans` runs the same scan_graph with object-scan settings and no map.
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
  // `percept align --scans`: object scans all around, no maps. The poses (if
  // any) are only a start; with sequential_global every sequential pair is
  // also started from a global registration; every overlapping pair is tried
  // as a loop closure.
  bool object_scans = false;
  bool sequential_global = false;
  double voxel = 0;              // matching voxel; 0: automatic
  double max_distance = 0;       // ICP correspondence distance; 0: automatic
  int max_iterations = 0;        // 0: the stage's default
  double min_fitness = -1;       // < 0: the stage's defaults
  const char* command = "percept map";  // for messages
};

std::string MapConfigYaml(const MapArgs& args, std::string* error);
int FinishMap(const MapArgs& args, const pipeline::RunReport& report);

}  // namespace percept::app
