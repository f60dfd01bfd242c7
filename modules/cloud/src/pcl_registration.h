// Private: the parts of registration that run on PCL (pcl_registration.cc is
// the only translation unit including PCL's registration and feature headers).
#pragma once

#include <Eigen/Core>

#include "percept/cloud/registration.h"
#include "percept/core/status.h"

namespace percept::cloud::internal {

struct GicpOutcome {
  Eigen::Matrix4d transformation = Eigen::Matrix4d::Identity();
  int iterations = 0;
  bool converged = false;
};

// PCL's GeneralizedIterativeClosestPoint from `init`. Both clouds are given
// in one common local frame (the caller shifts them); the result is in that
// frame. Uses options.max_correspondence_distance, max_iterations,
// relative_rmse (as the transformation epsilon) and cancelled (checked
// between PCL's calls when possible).
StatusOr<GicpOutcome> GicpPcl(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                              const Eigen::Matrix4d& init, const IcpOptions& options);

}  // namespace percept::cloud::internal
