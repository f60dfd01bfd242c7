// Private: the keypoint detectors that run on PCL (pcl_keypoints.cc).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"

namespace percept::recognition3d::internal {

// Indices of Harris 3D keypoints of `points` (local frame, float) with their
// unit `normals`: responses above `threshold`, non-maxima within `radius`
// suppressed.
StatusOr<std::vector<int>> HarrisKeypoints(const Eigen::Matrix3Xf& points,
                                           const Eigen::Matrix3Xf& normals, double radius,
                                           double threshold, int threads);

}  // namespace percept::recognition3d::internal
