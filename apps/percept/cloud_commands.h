// The point-cloud commands, each a generated pipeline run in a temporary
// workspace (or --workspace), whose results are then copied where the user
// asked:
//   `percept align`:   load_cloud x2 -> register; writes the 4x4, prints it
//                      with the metrics;
//   `percept segment`: load_cloud -> segment; writes the segments folder;
//   `percept compare`: load_cloud x2 -> compare; writes the deviations folder.
#pragma once

#include <string>
#include <vector>

#include "percept/pipeline/runner.h"

namespace percept::app {

struct AlignArgs {
  std::string source, target;   // cloud or mesh files
  // Or several scans (--scans DIR): sequential pairs, loop closures between
  // every overlapping pair, then the pose graph (the maps module's
  // scan_graph); --out is then a folder. --poses (optional) are a start.
  std::string scans, poses, ground_truth;
  double voxel = 0;             // --scans: matching voxel in metres; 0: automatic
  bool min_fitness_given = false;
  std::string init = "identity";  // identity, global, or a 4x4 text file
  std::string method = "point_to_plane";
  double max_distance = 0;      // 0: automatic (see the register stage)
  std::string kernel = "none";
  int max_iterations = 50;
  double min_fitness = 0.1;
  std::string units = "m";      // of both files
  std::string out;              // the 4x4 (row-major text); required
  std::string aligned_out;      // optional: the moved source (.ply, .pcd, .xyz)
  std::string workspace;        // optional: keep the run here (else a temporary folder)
};

// The pipeline for `args` (absolute paths). Returns "" and sets *error for
// invalid arguments.
std::string AlignConfigYaml(const AlignArgs& args, std::string* error);

// After a successful run: writes args.out (and args.aligned_out) atomically,
// prints the matrix and the metrics. Returns the exit code.
int FinishAlign(const AlignArgs& args, const pipeline::RunReport& report);

struct SegmentArgs {
  std::string cloud;
  std::string out;                 // folder for the segments; required
  std::string method = "table_top";
  double plane_distance = 0.01;
  double cluster_tolerance = 0.02;
  int min_cluster_size = 100;
  std::vector<double> seed;  // min_cut: a point on the object (x, y, z)
  double radius = 0.1;       // min_cut: a little above the object's horizontal radius
  std::string units = "m";
  std::string workspace;
};

std::string SegmentConfigYaml(const SegmentArgs& args, std::string* error);
int FinishSegment(const SegmentArgs& args, const pipeline::RunReport& report);

struct CompareArgs {
  std::string test, reference;
  std::string out;            // folder for deviations.ply, histogram.png, stats.json
  bool no_align = false;      // the clouds are already aligned
  double max_distance = 0;    // ICP; 0: automatic
  double outside_distance = 0;
  std::string units = "m";
  std::string workspace;
};

std::string CompareConfigYaml(const CompareArgs& args, std::string* error);
int FinishCompare(const CompareArgs& args, const pipeline::RunReport& report);

}  // namespace percept::app
