#include "percept/core/pose.h"

#include <algorithm>
#include <cmath>

namespace percept {

double RotationAngleDeg(const Eigen::Quaterniond& q) {
  const Eigen::Quaterniond n = q.normalized();
  const double w = std::min(1.0, std::abs(n.w()));
  return 2.0 * std::acos(w) * 180.0 / M_PI;
}

}  // namespace percept
