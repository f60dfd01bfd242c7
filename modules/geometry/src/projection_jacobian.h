// Internal to percept_geometry: the pixel of a camera-frame point with its
// analytic Jacobians, shared by pose refinement and point refinement.
#pragma once

#include <limits>

#include <Eigen/Core>

#include "percept/core/camera.h"

namespace percept::geometry::internal {

// Points at or below this depth (camera z) are behind the camera.
constexpr double kMinDepth = std::numeric_limits<double>::epsilon();

using Matrix23 = Eigen::Matrix<double, 2, 3>;

// Pixel of the camera-frame point xc (z > 0), its Jacobian with respect to
// xc and, when d_focal is given, with respect to a relative focal change
// (f -> f (1 + d)).
inline void ProjectWithJacobian(const Camera& camera, const Eigen::Vector3d& xc,
                                Eigen::Vector2d* pixel, Matrix23* d_xc,
                                Eigen::Vector2d* d_focal = nullptr) {
  double fx, fy, cx, cy;
  const double* extra;
  camera_internal::Intrinsics(camera.model, camera.params.data(), &fx, &fy, &cx, &cy, &extra);
  const double iz = 1.0 / xc.z();
  const double u = xc.x() * iz, v = xc.y() * iz;
  double du, dv, j00, j01, j10, j11;
  camera_internal::Distortion(camera.model, extra, u, v, &du, &dv);
  camera_internal::DistortionJacobian(camera.model, extra, u, v, &j00, &j01, &j10, &j11);
  *pixel = Eigen::Vector2d(fx * (u + du) + cx, fy * (v + dv) + cy);
  Eigen::Matrix2d d_uv;
  d_uv << fx * j00, fx * j01, fy * j10, fy * j11;
  Matrix23 uv_xc;
  uv_xc << iz, 0.0, -u * iz, 0.0, iz, -v * iz;
  *d_xc = d_uv * uv_xc;
  if (d_focal != nullptr) *d_focal = Eigen::Vector2d(fx * (u + du), fy * (v + dv));
}

}  // namespace percept::geometry::internal
