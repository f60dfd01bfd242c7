// Bare-earth (ground) extraction for airborne LiDAR: which points lie on the
// terrain and which on objects (buildings, vegetation, bridges, cars, noise).
//
// The algorithm is a simple morphological filter (after Pingel, Clarke and
// McBride 2013, "An improved simple morphological filter for the terrain
// classification of airborne LIDAR data", a refinement of Zhang et al.'s 2003
// progressive morphological filter):
//  1. A grid of `cell_size` holds each cell's lowest elevation; empty cells
//     are filled from their nearest filled neighbours.
//  2. Low outliers: cells more than `low_outlier_depth` below the opening of
//     their 3x3 neighbourhood are set aside (pits, multipath returns).
//  3. Progressive opening: the surface is opened (erosion, then dilation) with
//     discs of radius 1, 2, ... cells up to `max_window`; a cell that drops by
//     more than slope * radius * cell_size in one step is an object cell.
//  4. The remaining cells form a provisional terrain model (object cells are
//     re-filled by interpolation). A point is ground when its distance to
//     that model (bilinear at the point) is at most
//     elevation_threshold + slope_scale * (local slope of the model).
// The terrain's up direction is +z of the PointSet's frame. Runs in
// O(n + cells * max_window^2 / cell_size^2) time, in parallel over rows.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

struct GroundOptions {
  // Grid cell edge (metres, > 0): about the point spacing; 1 m suits
  // airborne LiDAR of 1-4 points per square metre.
  double cell_size = 1.0;
  // Largest opening radius (metres, >= cell_size): about half the width of
  // the largest building. Larger removes larger objects, but also flattens
  // hill tops and ridges.
  double max_window = 18.0;
  // Terrain slope (rise over run, > 0) the opening tolerates: an elevation
  // drop of more than slope * radius in one opening step marks an object.
  double slope = 0.15;
  // A point within this height of the terrain model is ground (metres, > 0).
  double elevation_threshold = 0.45;
  // ... plus this multiple of the model's local slope (>= 0), so that points
  // on steep terrain, where the gridded model is coarse, are kept.
  double slope_scale = 1.2;
  // Cells this far (metres, > 0) below their neighbourhood are low outliers,
  // left out of the terrain model.
  double low_outlier_depth = 5.0;
  // Worker threads (0 = all cores).
  int threads = 0;

  // InvalidArgument naming the field and the accepted range.
  Status Check() const;
};

// What the filter saw, for logs and reports.
struct GroundReport {
  size_t ground_points = 0;
  size_t object_points = 0;  // includes non-finite points
  int grid_cols = 0;
  int grid_rows = 0;
  size_t empty_cells = 0;   // cells without points (filled by interpolation)
  size_t object_cells = 0;  // cells the progressive opening flagged
  size_t low_outlier_cells = 0;
};

// One flag per point of `points` (true = ground). InvalidArgument for bad
// options or an empty point set; FailedPrecondition when no point is finite
// or the grid would exceed 50 million cells (raise cell_size). Non-finite
// points are object points.
StatusOr<std::vector<bool>> ExtractGround(const PointSet& points,
                                          const GroundOptions& options,
                                          GroundReport* report = nullptr);

// Errors of a ground classification against reference labels, as in the ISPRS
// filter test (Sithole and Vosselman 2004).
struct GroundErrors {
  size_t ground = 0;            // reference ground points
  size_t object = 0;            // reference object points
  size_t ground_as_object = 0;  // type I errors
  size_t object_as_ground = 0;  // type II errors
  double type1 = 0;  // ground_as_object / ground (0 when there is no ground)
  double type2 = 0;  // object_as_ground / object (0 when there is no object)
  double total = 0;  // (type I + type II errors) / all points
};

// Reference ground points are those whose label equals `ground_label` (the
// ISPRS coding: 0 ground, 1 object); every other label is object.
// InvalidArgument when the sizes differ or there are no points.
StatusOr<GroundErrors> EvaluateGround(const std::vector<bool>& is_ground,
                                      const Eigen::VectorXi& labels,
                                      int ground_label = 0);

}  // namespace percept::cloud
