// Similarity (Sim3) and rigid alignment of corresponding 3D points: Umeyama's
// closed form, and a robust version inside our RANSAC engine.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/geometry/ransac.h"

namespace percept::geometry {

// Least-squares dst ≈ s R src + t (Umeyama 1991). With estimate_scale false,
// s = 1 (rigid). Needs at least 3 non-collinear pairs.
StatusOr<Sim3> EstimateSim3(const std::vector<Eigen::Vector3d>& src,
                            const std::vector<Eigen::Vector3d>& dst,
                            bool estimate_scale = true);

struct RobustSim3Options {
  // Inlier threshold on |dst - S src|, in dst units. Must be > 0.
  double max_error = 0.0;
  bool estimate_scale = true;
  RansacOptions ransac;
  Status Check() const;
};

struct RobustSim3Result {
  Sim3 sim3;                  // refit on all inliers
  std::vector<bool> inliers;  // per pair
  size_t num_inliers = 0;
  RansacReport report;
};

StatusOr<RobustSim3Result> EstimateSim3Robust(const std::vector<Eigen::Vector3d>& src,
                                              const std::vector<Eigen::Vector3d>& dst,
                                              const RobustSim3Options& options);

}  // namespace percept::geometry
