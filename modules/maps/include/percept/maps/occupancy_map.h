// Occupancy maps: OctoMap OcTrees (Hornung et al. 2013) built from scans.
//
// Insertion follows OctoMap's insertPointCloud exactly (the same free and
// occupied voxel sets per scan: every voxel a ray crosses is a miss, the
// voxel of its end point a hit, a hit wins over a miss within one scan; with
// max_range, longer rays are cut to max_range and give no hit; `discretize`
// casts one ray per distinct end voxel), so that the same scans and settings
// give the same tree as OctoMap's graph2tree. Ours is faster: the rays of the
// next scans are cast (into open-addressing key sets, one scan per core)
// while the current scan's updates are applied, and those are applied in one
// depth-first descent in Morton order (each inner node visited once per scan,
// pruned or given the maximum of its children once) instead of one descent
// from the root per voxel. A scan's end points are moved
// to the world with the scan pose in single precision, as graph2tree does, so
// that voxel boundaries fall the same way.
//
// The default settings are graph2tree's: resolution 0.1 m, no max range,
// p_hit 0.7, p_miss 0.4, clamping [0.1192, 0.971].
//
// Files: `.bt` (OctoMap's compact binary: maximum-likelihood occupied / free
// per node, no probabilities) and `.ot` (the full tree with log-odds), both
// written atomically. Read checks a file's header and node records before
// OctoMap's node readers (which trust their input) parse them, so that a
// damaged file is an error naming the file and the byte offset, never a crash.
//
// Synthetic maps (tests, the scan simulator in simulator.h): Create an empty
// map, then SetBox / SetVoxel.
//
// Thread safety: const methods may be called from several threads at once;
// the non-const ones (Insert, SetBox, Prune, WriteBt, ...) may not run
// concurrently with anything else on the same map.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "percept/core/status.h"
#include "percept/maps/scans.h"

namespace percept::maps {

struct OccupancyOptions {
  double resolution = 0.1;    // leaf size, metres (> 0)
  double max_range = -1;      // metres; < 0: unlimited
  bool discretize = false;    // one ray per distinct end voxel
  double prob_hit = 0.7;
  double prob_miss = 0.4;
  double clamping_min = 0.1192;
  double clamping_max = 0.971;
  int threads = 0;            // 0: all cores
  // Refuse a run whose estimated tree exceeds this many bytes; 0: 80% of the
  // memory available when the run starts (/proc/meminfo MemAvailable).
  uint64_t max_memory_bytes = 0;
  std::function<bool()> cancelled;                    // optional
  std::function<void(size_t done, size_t total)> progress;  // optional, per scan
  Status Check() const;
};

enum class Occupancy { kUnknown, kFree, kOccupied };

struct Voxel {
  Eigen::Vector3d center;
  double size = 0;          // edge length (a pruned node is larger than a leaf)
  double probability = 0;   // occupancy probability
};

// Sizes in the layout of the OctoMap paper's memory table.
struct OccupancyStats {
  double resolution = 0;
  size_t nodes = 0;             // all nodes (OctoMap's size())
  size_t leaves = 0;
  size_t occupied_leaves = 0;
  size_t free_leaves = 0;
  size_t thresholded_nodes = 0;  // nodes at a clamping threshold
  uint64_t memory_bytes = 0;     // OctoMap's memoryUsage()
  uint64_t full_grid_bytes = 0;  // OctoMap's memoryFullGrid(): a dense 3D grid of the same extent
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();  // metric bounds
};

struct InsertStats {
  size_t scans = 0;
  size_t points = 0;
  size_t free_updates = 0;      // voxel updates applied
  size_t occupied_updates = 0;
  double time_s = 0;            // wall time of the insertion
  uint64_t estimated_bytes = 0;  // the estimate checked before the run
};

class OccupancyMap {
 public:
  explicit OccupancyMap(const OccupancyOptions& options = {});
  ~OccupancyMap();
  OccupancyMap(OccupancyMap&&) noexcept;
  OccupancyMap& operator=(OccupancyMap&&) noexcept;

  // An empty map (every voxel unknown) with leaf size `resolution` metres
  // and the other options at their defaults. InvalidArgument unless
  // resolution is finite and > 0. (The constructor takes any options
  // unchecked; Insert checks them.)
  static StatusOr<OccupancyMap> Create(double resolution);

  // Reads a .bt or .ot file (by its first line, "# Octomap OcTree binary
  // file" or "# Octomap OcTree file"; .ot holds log-odds, .bt only states,
  // read as the OctoMap reader does, at the clamping thresholds). The header
  // and the node records (structure, depth <= 16, the node count against the
  // header's `size`, finite log-odds) are checked before OctoMap parses
  // them. A .ot must hold an OcTree (not a ColorOcTree or other type).
  // NotFound when the file is missing; otherwise ParseError
  // "PATH: byte N: what is wrong".
  static StatusOr<OccupancyMap> Read(const std::string& path);

  // An upper bound on the bytes of the tree the scans would build (voxels
  // crossed by the rays, capped by the voxels of their bounding box).
  static uint64_t EstimateBytes(const std::vector<Scan>& scans, const OccupancyOptions& options);
  // The estimate, or FailedPrecondition (with the estimate and the limit)
  // when it exceeds options.max_memory_bytes (0: 80% of the memory
  // available). Insert checks this first; a pipeline can check it before a
  // long run that ends in the map.
  static StatusOr<uint64_t> CheckMemory(const std::vector<Scan>& scans,
                                        const OccupancyOptions& options);

  // Inserts every scan (has_pose must be true) from its sensor origin, in
  // order. Refuses (FailedPrecondition, with the estimate) a run whose
  // estimate exceeds the memory bound, before inserting anything.
  StatusOr<InsertStats> Insert(const std::vector<Scan>& scans);

  // Builders for synthetic maps: every leaf voxel whose centre lies in
  // [min, max] (inclusive, per axis) becomes occupied / free (log-odds at the
  // clamping threshold) or unknown (deleted), overwriting what was there.
  // Nothing is set when a corner lies outside the map's key range (2^16
  // leaves per axis, centred on the origin) or is not finite.
  void SetBox(const Eigen::Vector3d& min, const Eigen::Vector3d& max, Occupancy state);
  // The same for the one leaf voxel that contains `point`.
  void SetVoxel(const Eigen::Vector3d& point, Occupancy state);

  // Merges children whose states are equal (lossless).
  void Prune();
  // Sets every node to its maximum-likelihood state (lossy), then prunes:
  // what a .bt file holds.
  void ToMaxLikelihood();

  // .ot: the full tree. .bt: maximum likelihood; WriteBt converts the map
  // (ToMaxLikelihood) first, as OctoMap's writeBinary does.
  Status WriteOt(const std::string& path) const;
  Status WriteBt(const std::string& path);
  // Occupied leaves as points (voxel centres) coloured by height, binary PLY,
  // with the voxel size in a comment.
  Status WriteOccupiedPly(const std::string& path) const;
  // Top view: per pixel (one leaf) the highest occupied voxel, coloured by
  // height (blue low .. red high); free-only columns light grey, unknown white.
  Status WriteTopViewPng(const std::string& path) const;

  // One pass over every node (leaf counts, sizes, metric bounds).
  OccupancyStats Stats() const;
  double resolution() const;
  const OccupancyOptions& options() const { return options_; }

  // Queries.
  // The state of the voxel that contains `point` (kUnknown also for a point
  // outside the key range or not finite).
  Occupancy At(const Eigen::Vector3d& point) const;
  // Axis-aligned bounds of the known (free or occupied) voxels, their outer
  // faces; empty (isEmpty()) for an empty map. Computed on first use after a
  // change, then cached.
  Eigen::AlignedBox3d Bounds() const;
  // True when `point` lies inside Bounds() and its voxel is free (or
  // unknown, when unknown_is_free).
  bool IsFree(const Eigen::Vector3d& point, bool unknown_is_free = true) const;
  // Distance from `point` to the nearest centre of an occupied voxel (at
  // leaf resolution, so a pruned large node counts as its leaf voxels),
  // searching up to `max_distance` metres; +infinity when there is none
  // within it (or max_distance is negative or not finite, or `point` is not
  // finite). Costs (2 max_distance / resolution + 3)^3 voxel look-ups.
  double DistanceToOccupied(const Eigen::Vector3d& point, double max_distance) const;
  // Occupancy probability at `point`, or -1 when unknown.
  double Probability(const Eigen::Vector3d& point) const;
  // Casts a ray; true when it hits an occupied voxel within max_range (< 0:
  // unlimited), and then *hit is the voxel centre. Unknown space stops the
  // ray (returns false) unless ignore_unknown.
  bool CastRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
               double max_range, bool ignore_unknown, Eigen::Vector3d* hit) const;
  std::vector<Voxel> OccupiedVoxels() const;
  std::vector<Voxel> FreeVoxels() const;

  // Equal structure and, per node, equal state (and log-odds within `eps` when
  // `compare_log_odds`): what "the same tree" means for the benchmark.
  bool SameTree(const OccupancyMap& other, bool compare_log_odds, float eps = 1e-4f) const;

 private:
  struct Impl;
  friend struct OccupancyMapAccess;  // src/octree_access.h: the OcTree, for the module's sources
  OccupancyOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace percept::maps
