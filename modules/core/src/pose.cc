#include "percept/core/pose.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace percept {

double RotationAngleDeg(const Eigen::Quaterniond& q) {
  const Eigen::Quaterniond n = q.normalized();
  const double w = std::min(1.0, std::abs(n.w()));
  return 2.0 * std::acos(w) * 180.0 / M_PI;
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d d(1.0, 1.0, 1.0);
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) d(2) = -1.0;
  return svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
}

}  // namespace percept
