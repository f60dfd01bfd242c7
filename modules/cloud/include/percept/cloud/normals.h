// Surface normals and curvatures from local neighbourhoods (PCA of the
// covariance of the k nearest neighbours, or of the points within a radius).
#pragma once

#include <optional>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

struct NormalOptions {
  // Neighbours per point (>= 3). With radius > 0 this caps the neighbours
  // found within the radius (Open3D's hybrid search).
  int k = 30;
  double radius = 0;  // metres; 0: plain kNN
  // Normals are flipped to face this point (world coordinates), e.g. the
  // scanner position. Unset: the world origin (0, 0, 0), PCL's default,
  // which is the sensor for scans stored in the sensor frame.
  std::optional<Eigen::Vector3d> viewpoint;
  int threads = 0;  // 0 = all cores
  Status Check() const;
};

// Fills points->normals (unit length; NaN where fewer than 3 neighbours were
// found). When `surface_variation` is given it receives lambda0 / (l0+l1+l2),
// PCL's "curvature".
Status EstimateNormals(PointSet* points, const NormalOptions& options,
                       Eigen::VectorXf* surface_variation = nullptr);

struct Curvatures {
  Eigen::VectorXf k1, k2;          // principal curvatures, k1 >= k2 (1/m)
  Eigen::VectorXf gaussian, mean;  // K = k1 k2, H = (k1 + k2) / 2
  Eigen::Matrix3Xf direction1;     // unit direction of k1
};

// Principal curvatures from a least-squares quadric fitted in each point's
// tangent frame (needs normals). Neighbourhoods as in `options`.
StatusOr<Curvatures> PrincipalCurvatures(const PointSet& points, const NormalOptions& options);

}  // namespace percept::cloud
