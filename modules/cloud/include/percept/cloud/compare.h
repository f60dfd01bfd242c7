// Conformity control: per-point deviations of a test cloud from a reference
// (after the caller has aligned them), with summary statistics.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

struct DeviationOptions {
  // Points farther than this from the reference (metres) get NaN: outside
  // the reference, not a deviation. 0: no limit.
  double max_distance = 0;
  // With reference normals the deviation is signed, along the normal of the
  // nearest reference point (positive on the side the normal points to);
  // without them it is the unsigned nearest-neighbour distance.
  bool signed_when_normals = true;
  int threads = 0;
};

struct DeviationStats {
  size_t points = 0;       // with a deviation (not NaN)
  size_t outside = 0;      // beyond max_distance
  bool is_signed = false;
  double mean = 0, rms = 0;
  double median_abs = 0, p95_abs = 0, max_abs = 0;
  double min = 0, max = 0;  // signed extremes
};

// One value per test point (world coordinates of both clouds are used).
StatusOr<Eigen::VectorXd> Deviations(const PointSet& test, const PointSet& reference,
                                     const DeviationOptions& options, bool* is_signed = nullptr);

DeviationStats SummariseDeviations(const Eigen::VectorXd& deviations, bool is_signed);

// Colours for the deviations on a blue (-range) - green (0) - red (+range)
// scale (unsigned: green to red over [0, range]); NaN points are grey.
Eigen::Matrix<uint8_t, 3, Eigen::Dynamic> DeviationColors(const Eigen::VectorXd& deviations,
                                                          double range, bool is_signed);

}  // namespace percept::cloud
