// Rigid3: world -> camera (cam_from_world), unit quaternion plus translation, as
// COLMAP stores it. Sim3 for alignments: x' = s * R * x + t.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace percept {

struct Rigid3 {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3() = default;
  Rigid3(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) : rotation(q), translation(t) {}

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Rigid3 operator*(const Rigid3& other) const {
    return Rigid3(rotation * other.rotation, rotation * other.translation + translation);
  }
  Rigid3 Inverse() const {
    const Eigen::Quaterniond inv = rotation.conjugate();
    return Rigid3(inv, -(inv * translation));
  }
  // For cam_from_world: the camera centre in world coordinates.
  Eigen::Vector3d Center() const { return -(rotation.conjugate() * translation); }
  Eigen::Matrix<double, 3, 4> Matrix() const {
    Eigen::Matrix<double, 3, 4> m;
    m.leftCols<3>() = rotation.toRotationMatrix();
    m.col(3) = translation;
    return m;
  }
};

using Pose = Rigid3;

struct Sim3 {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const {
    return scale * (rotation * x) + translation;
  }
  Sim3 Inverse() const {
    Sim3 inv;
    inv.scale = 1.0 / scale;
    inv.rotation = rotation.conjugate();
    inv.translation = -(inv.scale * (inv.rotation * translation));
    return inv;
  }
  Eigen::Matrix4d Matrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = scale * rotation.toRotationMatrix();
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
  // Transforms a cam_from_world pose of the source world into the target world.
  Rigid3 TransformPose(const Rigid3& cam_from_world) const {
    // X_src = inv(S) X_tgt; x_cam = R_c X_src + t_c
    //       = R_c R^T (X_tgt - t) / s + t_c, scaled by s to keep metric units.
    const Eigen::Quaterniond r = cam_from_world.rotation * rotation.conjugate();
    const Eigen::Vector3d t = scale * cam_from_world.translation - r * translation;
    return Rigid3(r, t);
  }
};

// Angle of a rotation in degrees, in [0, 180].
double RotationAngleDeg(const Eigen::Quaterniond& q);

// The rotation nearest to `m` in the Frobenius norm (U·diag(1, 1, ±1)·Vᵀ of
// its SVD, the sign making the determinant +1): orthogonal Procrustes, the
// chordal mean of a sum of rotations.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& m);

}  // namespace percept
