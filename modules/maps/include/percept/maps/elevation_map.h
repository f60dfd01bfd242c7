// Elevation maps: a 2D grid (x, y in world coordinates, cells anchored at the
// world origin: cell (i, j) covers [i s, (i + 1) s) x [j s, (j + 1) s) for
// cell size s) holding per cell a height estimate and its variance, fused by
// a 1D Kalman filter over every measurement (the inverse-variance weighted
// mean: N measurements of variance sigma^2 give variance sigma^2 / N).
//
// The same map also keeps the *extended* elevation map (Pfaff & Burgard):
// the measurements of a cell are cut at the first vertical gap larger than
// `gap` (a vehicle's height). The part below is the cell's floor (fused with
// its own Kalman filter); a cell with measurements above such a gap is marked
// `has_gap` (an underpass: the road under a bridge). A plain elevation map
// sees the bridge and the road as one height, so the road under a bridge is
// an obstacle; the extended map's floor height keeps it drivable.
//
// Measurement noise: sigma = noise.sigma, or, when the sensor origin is given
// to Insert, sigma + noise.sigma_per_metre * range (range = distance from the
// origin to the point).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::maps {

struct HeightNoiseModel {
  double sigma = 0.02;            // metres, > 0: the constant part
  double sigma_per_metre = 0.0;   // >= 0: growth with range (needs the origin)
  // The standard deviation of a measurement at `range` metres (< 0: unknown,
  // then the constant sigma).
  double Sigma(double range) const {
    return range < 0 ? sigma : sigma + sigma_per_metre * range;
  }
  Status Check() const;
};

// A cell of a 2D grid: cell (x, y) covers [x s, (x+1) s) x [y s, (y+1) s).
struct CellIndex {
  int32_t x = 0;
  int32_t y = 0;
  bool operator==(const CellIndex& o) const { return x == o.x && y == o.y; }
  bool operator!=(const CellIndex& o) const { return !(*this == o); }
};

struct ElevationMapOptions {
  double cell_size = 0.2;  // metres, > 0
  HeightNoiseModel noise;
  // Extended map: a vertical gap between consecutive measurements of a cell
  // larger than this (metres, > 0; a vehicle's height) separates the floor
  // from what is above it.
  double gap = 2.0;
  // Obstacle query: a cell whose height differs from an observed
  // 8-neighbour's by more than this (metres, > 0) is an obstacle.
  double max_step = 0.3;
  Status Check() const;
};

struct ElevationCell {
  // Plain elevation map: Kalman fusion of every measurement of the cell.
  double mean = 0;
  double variance = 0;
  uint32_t count = 0;
  double min_z = 0;  // lowest and highest measurement
  double max_z = 0;
  // Extended elevation map.
  double floor_mean = 0;      // Kalman fusion of the measurements below the gap
  double floor_variance = 0;
  uint32_t floor_count = 0;
  double floor_min = 0;       // lowest and highest floor measurement
  double floor_max = 0;
  bool has_gap = false;       // measurements exist above a gap > options.gap
  double gap_top = 0;         // lowest measurement above the gap (has_gap)
};

struct ElevationPngOptions {
  int pixels_per_cell = 2;     // >= 1
  bool extended = false;       // colour by floor height instead of plain height
  bool mark_obstacles = true;  // obstacle cells (IsObstacle) drawn red
  bool mark_gaps = true;       // extended: gap cells drawn with a white dot
};

class ElevationMap {
 public:
  explicit ElevationMap(ElevationMapOptions options = {});

  // Adds measurements (the points' world coordinates; non-finite points are
  // skipped). `sensor_origin` (world) enables the range-dependent noise.
  // Invalid options, or a point outside the int32 cell range, are errors
  // (nothing is inserted then).
  Status Insert(const PointSet& points,
                const std::optional<Eigen::Vector3d>& sensor_origin = std::nullopt);

  const ElevationMapOptions& options() const { return options_; }
  size_t num_cells() const { return cells_.size(); }
  bool empty() const { return cells_.empty(); }

  CellIndex CellOf(double x, double y) const;
  Eigen::Vector2d CellCenter(const CellIndex& c) const;
  // nullptr for a cell never observed.
  const ElevationCell* Cell(const CellIndex& c) const;
  // Every observed cell, sorted by (y, x).
  std::vector<CellIndex> Cells() const;
  // Bounds of the observed cells (false when empty).
  bool Bounds(CellIndex* lo, CellIndex* hi) const;

  // The height used by the queries: the plain mean, or (extended) the floor.
  double Height(const ElevationCell& cell, bool extended) const {
    return extended ? cell.floor_mean : cell.mean;
  }
  // The largest |height difference| to the observed 8-neighbours (0 when
  // none is observed, or the cell is not).
  double MaxStep(const CellIndex& c, bool extended) const;
  // MaxStep > options.max_step.
  bool IsObstacle(const CellIndex& c, bool extended) const;
  bool HasGap(const CellIndex& c) const;

  // Top view, x to the right, y up; unobserved cells dark grey. An empty map
  // gives a 1x1 image. Atomic.
  Status WritePng(const std::string& path, const ElevationPngOptions& options = {}) const;

 private:
  ElevationMapOptions options_;
  std::unordered_map<uint64_t, ElevationCell> cells_;
};

}  // namespace percept::maps
