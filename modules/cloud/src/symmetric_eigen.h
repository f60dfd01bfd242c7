// Private: eigen decomposition of a symmetric 3x3 matrix by cyclic Jacobi
// rotations. Slower than the closed-form (trigonometric) solution but
// accurate for nearly repeated eigenvalues and tiny or badly scaled
// covariances, where the closed form loses the smallest eigenvector -- the
// normal of a flat neighbourhood.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <utility>

namespace percept::cloud {

// Eigenvalues ascending in *values, unit eigenvectors as the matching
// columns of *vectors (a right-handed orthonormal basis).
inline void SymmetricEigen3(const Eigen::Matrix3d& m, Eigen::Vector3d* values,
                            Eigen::Matrix3d* vectors) {
  Eigen::Matrix3d a = m;
  Eigen::Matrix3d v = Eigen::Matrix3d::Identity();
  for (int sweep = 0; sweep < 32; ++sweep) {
    const double off = a(0, 1) * a(0, 1) + a(0, 2) * a(0, 2) + a(1, 2) * a(1, 2);
    const double diag = a(0, 0) * a(0, 0) + a(1, 1) * a(1, 1) + a(2, 2) * a(2, 2);
    if (!(off > 1e-36 * diag)) break;  // also stops on NaN
    for (int p = 0; p < 2; ++p) {
      for (int q = p + 1; q < 3; ++q) {
        const double apq = a(p, q);
        if (apq == 0) continue;
        // Rotation in the (p, q) plane that zeroes a(p, q).
        const double theta = (a(q, q) - a(p, p)) / (2 * apq);
        const double t =
            (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1 / std::sqrt(t * t + 1);
        const double s = t * c;
        for (int k = 0; k < 3; ++k) {  // a = a * G
          const double akp = a(k, p), akq = a(k, q);
          a(k, p) = c * akp - s * akq;
          a(k, q) = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {  // a = G^T * a
          const double apk = a(p, k), aqk = a(q, k);
          a(p, k) = c * apk - s * aqk;
          a(q, k) = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {  // v = v * G
          const double vkp = v(k, p), vkq = v(k, q);
          v(k, p) = c * vkp - s * vkq;
          v(k, q) = s * vkp + c * vkq;
        }
      }
    }
  }
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3, [&a](int x, int y) { return a(x, x) < a(y, y); });
  for (int i = 0; i < 3; ++i) {
    (*values)(i) = a(order[i], order[i]);
    vectors->col(i) = v.col(order[i]);
  }
  if (vectors->determinant() < 0) vectors->col(2) = -vectors->col(2);
}

}  // namespace percept::cloud
