// Fitting geometric primitives to points: planes (closed form, see
// segment.h), biquadratic height fields by least squares, spheres and
// cylinders by RANSAC (ours) with a least-squares refinement.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

// z = a1 + a2 x + a3 y + a4 x^2 + a5 x y + a6 y^2 in the frame of the points
// (local coordinates). FailedPrecondition for fewer than 6 points or a
// degenerate layout.
struct Biquadratic {
  Eigen::Matrix<double, 6, 1> a = Eigen::Matrix<double, 6, 1>::Zero();
  double rms = 0;  // of the vertical residuals
  double Evaluate(double x, double y) const {
    return a[0] + a[1] * x + a[2] * y + a[3] * x * x + a[4] * x * y + a[5] * y * y;
  }
};
StatusOr<Biquadratic> FitBiquadratic(const Eigen::Matrix3Xd& points,
                                     const std::vector<int>& indices = {});

struct Sphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
};

struct Cylinder {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // on the axis
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit
  double radius = 0;
};

struct PrimitiveRansacOptions {
  double distance = 0.005;  // inlier threshold on the surface distance (metres, > 0)
  int max_iterations = 2000;
  double confidence = 0.999;
  uint64_t seed = 0;
  Status Check() const;
};

template <typename Shape>
struct PrimitiveFit {
  Shape shape;
  std::vector<int> inliers;
  double rms = 0;  // surface distance of the inliers
  size_t trials = 0;
};

// Least-squares sphere through points (algebraic fit, then geometric
// Gauss-Newton refinement); at least 4 points.
StatusOr<Sphere> FitSphere(const Eigen::Matrix3Xd& points, const std::vector<int>& indices = {});

// RANSAC over minimal samples (4 points for a sphere; 2 points with normals
// for a cylinder), refined on the inliers.
StatusOr<PrimitiveFit<Sphere>> RansacSphere(const PointSet& points,
                                            const PrimitiveRansacOptions& options);
// Needs normals.
StatusOr<PrimitiveFit<Cylinder>> RansacCylinder(const PointSet& points,
                                                const PrimitiveRansacOptions& options);

double SphereDistance(const Sphere& s, const Eigen::Vector3d& p);      // signed, outside > 0
double CylinderDistance(const Cylinder& c, const Eigen::Vector3d& p);  // signed, outside > 0

}  // namespace percept::cloud
