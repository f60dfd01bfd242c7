// Private: our ensemble of shape functions (esf.cc), 640 bins.
#pragma once

#include <Eigen/Core>

namespace percept::recognition3d::internal {

// At least one point; deterministic (a fixed seed).
Eigen::VectorXf ComputeEsf(const Eigen::Matrix3Xd& points);

}  // namespace percept::recognition3d::internal
