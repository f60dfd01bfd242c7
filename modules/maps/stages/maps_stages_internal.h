// Shared by the maps stage adapters. The `scan_graph` artifact is a folder:
//   scans.json   where the scans are (a folder of scan files or an OctoMap
//                .graph), their names in order and their units;
//   poses.txt    the scan poses (sensor -> world) the maps are built from:
//                optimised by scan_graph, or the input poses (optimize: false);
//   graph.g2o    the pose graph (VERTEX_SE3:QUAT / EDGE_SE3:QUAT);
//   merged.ply   every scan in the world, voxel-filtered.
#pragma once

#include <string>
#include <vector>

#include "percept/maps/scans.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

pipeline::StageDef ScanGraphStage();
pipeline::StageDef OccupancyMapStage();
pipeline::StageDef ElevationMapStage();
pipeline::StageDef MlsMapStage();

// The scans of the `scan_graph` input, in sensor frames, each with its pose
// from the artifact's poses.txt.
StatusOr<std::vector<maps::Scan>> ReadScanGraphInput(const pipeline::StageContext& ctx);

}  // namespace percept::stages
