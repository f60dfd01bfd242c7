// Scan sequences: the input of every map.
//
// A Scan holds its points in the sensor frame and its pose sensor -> world
// (p_world = R p_sensor + t, the sensor origin in world coordinates is t).
//
// Sources:
//   - a folder of scans (PLY, PCD, XYZ/TXT; read with the cloud module, in
//     name order) plus an optional pose file;
//   - OctoMap's scan-graph file (.graph), read and written with OctoMap's own
//     ScanGraph (points in the node frame, pose per node, edges ignored).
//
// Pose file: one line per scan, `name tx ty tz qx qy qz qw` (sensor -> world,
// Hamilton quaternion, any sign); blank lines and lines starting with '#' are
// skipped. `name` is the scan's file name with or without its extension.
// Errors name the file and line:col: a wrong field count, a non-finite value,
// a quaternion whose norm is not 1 within 1e-3 (smaller deviations are
// normalised), a duplicate name.
#pragma once

#include <string>
#include <vector>

#include "percept/cloud/io.h"
#include "percept/core/point_set.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"

namespace percept::maps {

struct Scan {
  std::string name;             // file stem, or "scan_<id>" for .graph nodes
  PointSet points;              // sensor frame
  Rigid3 world_from_sensor;     // the pose (identity when has_pose is false)
  bool has_pose = false;
};

struct PoseEntry {
  std::string name;
  Rigid3 world_from_sensor;
};

StatusOr<std::vector<PoseEntry>> ReadPoseFile(const std::string& path);
// Atomic (temporary file, then rename). `comment` lines are written first,
// each prefixed with "# ".
Status WritePoseFile(const std::string& path, const std::vector<PoseEntry>& poses,
                     const std::string& comment = "");
std::vector<PoseEntry> PosesOf(const std::vector<Scan>& scans);

// The pose of each scan from the lines of `pose_file` (matched by name, or
// by the name without its extension), in scan order. Every scan must have a
// pose (FailedPrecondition naming the first without one); a pose for no scan
// is an error too unless `extra_poses_allowed` (a ground truth may cover
// more scans than a run uses).
StatusOr<std::vector<Rigid3>> PosesForScans(const std::vector<PoseEntry>& poses,
                                            const std::vector<Scan>& scans,
                                            const std::string& pose_file,
                                            bool extra_poses_allowed = false);

struct ReadScansOptions {
  cloud::Units units = cloud::Units::kMetres;
  // Poses for the scans (empty: none; every scan then has has_pose false).
  // Every scan must have exactly one line, and every line a scan.
  std::string pose_file;
};

// The scans of `dir` (files with a cloud extension, sorted by name). An empty
// folder, an empty scan, or a pose file that does not match the scans is an
// error naming the file (FailedPrecondition: bad data, not bad usage).
StatusOr<std::vector<Scan>> ReadScanFolder(const std::string& dir,
                                           const ReadScansOptions& options = {});

// OctoMap .graph (binary ScanGraph). Nodes become scans named scan_<id>
// (zero-padded to 4 digits) with has_pose true. A file OctoMap cannot parse is
// an error naming it.
StatusOr<std::vector<Scan>> ReadScanGraph(const std::string& path);
// Writes `scans` as an OctoMap .graph with their poses (one node each, ids
// 0..n-1, an edge between consecutive nodes carrying the relative pose).
// Atomic.
Status WriteScanGraph(const std::string& path, const std::vector<Scan>& scans);

// A scan whose extent (bounding-box diagonal) differs from the median scan's
// by more than `max_ratio` (a scan in millimetres among scans in metres is
// about 1000x off) is FailedPrecondition naming it, both extents and the ratio.
Status CheckScanUnits(const std::vector<Scan>& scans, double max_ratio = 100);

// The diagonal of a scan's bounding box in its sensor frame (0 when empty).
double ScanExtent(const Scan& scan);

// `scan`'s points in world coordinates (positions only); the second form with
// another pose for the same points.
PointSet WorldPoints(const Scan& scan);
PointSet WorldPoints(const PointSet& sensor_points, const Rigid3& world_from_sensor);

}  // namespace percept::maps
