// Multi-level surface (MLS) maps (Triebel, Pfaff & Burgard 2006, "Multi-Level
// Surface Maps for Outdoor Terrain Mapping and Loop Closing") and MLS map
// matching.
//
// A 2D grid (cells as in elevation_map.h) whose cells each hold a list of
// patches, sorted by height. A patch has a height mean mu (its top), a
// variance sigma^2 and a depth d: it covers [mu - d, mu]. Horizontal patches
// (floors) have d = 0; vertical patches (walls, box sides, poles) have
// d > vertical_depth_threshold.
//
// Insert: the points are binned into cells and sorted by z; each cell's
// points are cut into intervals at vertical gaps larger than `gap` (a
// vehicle's height). An interval of extent (max z - min z) above
// vertical_depth_threshold is vertical: mu = its highest measurement, sigma^2
// that measurement's variance, d = the extent. Otherwise it is horizontal:
// mu, sigma^2 are the Kalman fusion of its measurements. An interval within
// `gap` of an existing patch of the cell is merged with it: two horizontal
// patches whose means differ by at most vertical_depth_threshold are fused
// by the Kalman update; otherwise the result is vertical and spans both.
// Each patch also keeps the xy centroid of its measurements (for a vertical
// interval: of the measurements in the middle 60 % of its height, the
// vertical surface itself rather than the floor and the top it meets; of all
// of them when that band is empty); the
// matching uses it instead of the cell centre, which removes the grid's
// quantisation from the alignment.
//
// Classify: vertical patches are kVertical. A horizontal patch is
// kTraversable unless, against any observed 8-neighbour, the step exceeds
// max_step (to a neighbour's horizontal patch: the height difference; to a
// vertical one: how far it reaches above or below the patch), or the slope
// of the plane fitted to it and its horizontal neighbours exceeds
// max_slope_deg; then kNonTraversable. A neighbour's patch counts when its
// extent is within `gap` of the patch (the same level: a bridge deck 5 m
// above the road is no neighbour of the road). Insert resets the classes of
// the patches it creates or changes to kUnknown: call Classify again.
//
// Files: Write/Read a versioned binary format (docs/mls_format.md), WritePly
// (one coloured box per patch), WritePng (top view).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/maps/elevation_map.h"

namespace percept::maps {

enum class PatchClass : uint8_t {
  kUnknown = 0,  // not classified yet
  kTraversable = 1,
  kNonTraversable = 2,
  kVertical = 3,
};
const char* PatchClassName(PatchClass c);  // unknown, traversable, ...

struct MlsPatch {
  double mean = 0;      // height of the top (metres)
  double variance = 0;  // of the mean (m^2)
  double depth = 0;     // 0: horizontal; else the patch covers [mean - depth, mean]
  double x = 0;         // centroid of the measurements (world, metres)
  double y = 0;
  uint32_t count = 0;   // measurements fused
  PatchClass cls = PatchClass::kUnknown;

  double Bottom() const { return mean - depth; }
  bool IsVertical() const { return depth > 0; }
  bool operator==(const MlsPatch& o) const {
    return mean == o.mean && variance == o.variance && depth == o.depth && x == o.x &&
           y == o.y && count == o.count && cls == o.cls;
  }
};

struct MlsMapOptions {
  double cell_size = 0.2;  // metres, > 0 (0.1 - 0.5 is typical)
  // Vertical gap (metres, > 0; a vehicle's height) that separates two levels.
  double gap = 2.0;
  // An interval or patch extent above this (metres, > 0, < gap) is vertical.
  // Keep it well above the spread of the measurement noise (about 6 sigma).
  double vertical_depth_threshold = 0.3;
  double max_step = 0.3;       // metres, > 0: traversable step height
  double max_slope_deg = 25;   // (0, 90): traversable slope
  HeightNoiseModel noise;
  Status Check() const;
};

struct MlsPngOptions {
  enum class Colour { kHeight, kClass };
  Colour colour = Colour::kClass;
  int pixels_per_cell = 2;     // >= 1
  bool lowest_level = false;   // show each cell's lowest patch instead of the highest
};

class MlsMap {
 public:
  explicit MlsMap(MlsMapOptions options = {});

  // Adds measurements (world coordinates; non-finite points are skipped).
  // `sensor_origin` (world) enables the range-dependent noise. Invalid
  // options or a point outside the int32 cell range are errors (nothing is
  // inserted then).
  Status Insert(const PointSet& points,
                const std::optional<Eigen::Vector3d>& sensor_origin = std::nullopt);
  // Sets every patch's class (see the top of this file).
  void Classify();
  // True when no patch is kUnknown.
  bool classified() const;

  const MlsMapOptions& options() const { return options_; }
  size_t num_cells() const { return cells_.size(); }
  size_t num_patches() const;
  bool empty() const { return cells_.empty(); }
  size_t CountByClass(PatchClass c) const;

  CellIndex CellOf(double x, double y) const;
  Eigen::Vector2d CellCenter(const CellIndex& c) const;
  // The cell's patches, sorted by mean (ascending); nullptr when unobserved.
  const std::vector<MlsPatch>* Patches(const CellIndex& c) const;
  // Every observed cell, sorted by (y, x).
  std::vector<CellIndex> Cells() const;
  bool Bounds(CellIndex* lo, CellIndex* hi) const;

  // Replaces a cell's patches (sorted by the call; an empty list removes the
  // cell). For readers and tests.
  void SetPatches(const CellIndex& c, std::vector<MlsPatch> patches);

  // The binary format of docs/mls_format.md. Write is atomic. Read errors
  // name the file and the byte offset.
  std::string Serialize() const;
  static StatusOr<MlsMap> Deserialize(const std::string& data, const std::string& name);
  Status Write(const std::string& path) const;
  static StatusOr<MlsMap> Read(const std::string& path);

  // Binary PLY: one box per patch (8 vertices, 12 triangles), the cell's
  // footprint from Bottom() to mean (horizontal patches: 2 sigma thick, at
  // least cell_size / 20), coloured by class: traversable green,
  // non-traversable red, vertical blue, unknown grey. Atomic.
  Status WritePly(const std::string& path) const;
  // Top view, x to the right, y up; unobserved cells dark grey. Atomic.
  Status WritePng(const std::string& path, const MlsPngOptions& options = {}) const;

 private:
  MlsMapOptions options_;
  std::unordered_map<uint64_t, std::vector<MlsPatch>> cells_;
};

// ---------------------------------------------------------------------------
// Matching (ICP over patches).
//
// Each map is turned into three point sets, one per feature class: one point
// per traversable or non-traversable patch at (x, y, mean), and for each
// vertical patch points at (x, y, z) from its top down to its bottom every
// vertical_sample_step. The source's sets are sub-sampled (evenly, at most
// max_points_per_class each). Correspondences are nearest neighbours in the
// target set of the same class within the current correspondence distance,
// which shrinks from max_correspondence_distance to
// final_correspondence_distance by distance_decay per iteration. The error is
// the sum over the classes of class_weight * (mean squared point-to-plane
// distance of the class), target normals from the class's neighbouring
// points (vertical patches: horizontal normals from the xy layout of the
// neighbouring vertical patches; where that layout has no dominant direction,
// a pole or a corner, point-to-point in x and y instead). Gauss-Newton on
// SE(3), to convergence or max_iterations. The linearisation is about the
// target's centroid, so large (georeferenced) coordinates stay well
// conditioned.
//
// For graph SLAM: `transform` maps source coordinates to target coordinates
// (p_target = transform * p_source); `information` is the 6x6 inverse
// covariance of delta = (rho, phi) (translation, rotation vector; the
// source's frame) with true = transform * Exp(delta): J^T J / sigma^2 summed
// over every final correspondence, sigma^2 the residual variance (at least
// min_sigma^2). Directions the scene does not constrain (a flat floor: x, y,
// yaw) have small eigenvalues.
// ---------------------------------------------------------------------------

struct MlsMatchOptions {
  int max_iterations = 60;                   // >= 1
  double max_correspondence_distance = 2.5;  // metres, > 0: first iteration
  double final_correspondence_distance = 0;  // metres; 0: 1.5 * target cell_size
  double distance_decay = 0.85;              // (0, 1]
  int max_points_per_class = 20000;          // >= 1, source sub-sampling
  double vertical_sample_step = 0;           // metres; 0: target cell_size
  // Traversable, non-traversable, vertical (>= 0, not all 0).
  std::array<double, 3> class_weights = {1.0, 1.0, 1.0};
  int normal_neighbors = 8;                  // >= 3
  // Converged when the correspondence distance is final and the update is
  // below both (metres, degrees).
  double convergence_translation = 1e-5;
  double convergence_rotation_deg = 1e-4;
  double min_sigma = 0.01;                   // metres, > 0 (information)
  double min_fitness = 0.3;                  // below: success = false
  int threads = 0;                           // 0: all cores
  Status Check() const;
};

struct MlsMatchResult {
  Rigid3 transform;      // p_target = transform * p_source
  bool success = false;  // fitness >= min_fitness and enough correspondences
  std::string failure;
  bool converged = false;
  double fitness = 0;    // fraction of the source points with a correspondence
  double rmse = 0;       // point-to-plane, metres, over every correspondence
  // Per class (traversable, non-traversable, vertical).
  std::array<double, 3> class_rmse = {0, 0, 0};
  std::array<size_t, 3> class_correspondences = {0, 0, 0};
  std::array<size_t, 3> class_source_points = {0, 0, 0};
  int iterations = 0;
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  double time_s = 0;
};

// Classifies copies of unclassified maps. Errors: invalid options, or a map
// without patches of any class the weights select.
StatusOr<MlsMatchResult> MatchMlsMaps(const MlsMap& source, const MlsMap& target,
                                      const Rigid3& init, const MlsMatchOptions& options = {});

// The feature points of one class (see above), world coordinates, one column
// each. `vertical_step` (metres) spaces the samples of vertical patches (<= 0: 1 m).
Eigen::Matrix3Xd MlsFeaturePoints(const MlsMap& map, PatchClass cls, double vertical_step);

}  // namespace percept::maps
