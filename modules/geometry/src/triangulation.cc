// Multi-view triangulation: DLT, Levenberg-Marquardt refinement of the pixel
// reprojection error, and the RANSAC triangulation of a track.
#include "percept/geometry/triangulation.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "percept/geometry/ransac.h"
#include "projection_jacobian.h"

namespace percept::geometry {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();
using internal::kMinDepth;
using internal::Matrix23;
using internal::ProjectWithJacobian;

bool PoseIsFinite(const Rigid3& pose) {
  return pose.rotation.coeffs().allFinite() && pose.translation.allFinite() &&
         pose.rotation.norm() > 0.0;
}

bool CameraIsUsable(const Camera* camera) {
  if (camera == nullptr || !camera->Check().ok()) return false;
  for (double p : camera->params)
    if (!std::isfinite(p)) return false;
  return camera->MeanFocal() > 0.0;
}

}  // namespace

bool TriangulateMultiView(const std::vector<Rigid3>& cams_from_world,
                          const std::vector<Eigen::Vector2d>& normalized,
                          Eigen::Vector3d* point) {
  const size_t n = cams_from_world.size();
  if (point == nullptr || n < 2 || normalized.size() != n) return false;
  std::vector<Eigen::Vector3d> centers(n);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    if (!PoseIsFinite(cams_from_world[i]) || !normalized[i].allFinite())
      return false;
    centers[i] = cams_from_world[i].Center();
    mean += centers[i];
  }
  mean /= static_cast<double>(n);
  double scale = 0.0;
  for (const Eigen::Vector3d& c : centers) scale += (c - mean).norm();
  scale /= static_cast<double>(n);
  if (!(scale > 1e-12 * std::max(1.0, mean.norm())))
    return false;  // no baseline

  // World X = scale * X' + mean: P_i X ~ [R_i | (R_i mean + t_i) / scale] X'.
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Matrix3d R =
        cams_from_world[i].rotation.normalized().toRotationMatrix();
    Eigen::Matrix<double, 3, 4> P;
    P.leftCols<3>() = R;
    P.col(3) = (R * mean + cams_from_world[i].translation) / scale;
    const Eigen::Vector3d b =
        Eigen::Vector3d(normalized[i].x(), normalized[i].y(), 1.0).normalized();
    const Eigen::Matrix3d perp =
        Eigen::Matrix3d::Identity() - b * b.transpose();
    A.noalias() += P.transpose() * perp * P;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(A);
  if (eig.info() != Eigen::Success) return false;
  const Eigen::Vector4d& l = eig.eigenvalues();  // ascending
  if (!(l(1) > 1e-14 * l(3))) return false;      // not unique
  const Eigen::Vector4d X = eig.eigenvectors().col(0);
  if (!(std::abs(X(3)) > 1e-12)) return false;  // at infinity
  *point = scale * (X.head<3>() / X(3)) + mean;
  return point->allFinite();
}

bool RefinePoint(const std::vector<const Camera*>& cameras,
                 const std::vector<Rigid3>& cams_from_world,
                 const std::vector<Eigen::Vector2d>& pixels,
                 Eigen::Vector3d* point, int max_iterations) {
  const size_t n = cameras.size();
  if (point == nullptr || cams_from_world.size() != n || pixels.size() != n ||
      !point->allFinite())
    return false;
  std::vector<size_t> used;
  std::vector<Eigen::Matrix3d> rotations(n);
  for (size_t i = 0; i < n; ++i) {
    if (!CameraIsUsable(cameras[i]) || !PoseIsFinite(cams_from_world[i]) ||
        !pixels[i].allFinite())
      return false;
    rotations[i] = cams_from_world[i].rotation.normalized().toRotationMatrix();
    if ((rotations[i] * *point + cams_from_world[i].translation).z() >
        kMinDepth)
      used.push_back(i);
  }
  if (used.size() < 2) return false;

  const auto evaluate = [&](const Eigen::Vector3d& X, double* cost,
                            Eigen::Matrix3d* JtJ, Eigen::Vector3d* Jtr) {
    double total = 0.0;
    if (JtJ) {
      JtJ->setZero();
      Jtr->setZero();
    }
    for (size_t i : used) {
      const Eigen::Vector3d xc =
          rotations[i] * X + cams_from_world[i].translation;
      if (!(xc.z() > kMinDepth)) return false;
      Eigen::Vector2d projected;
      Matrix23 d_xc;
      ProjectWithJacobian(*cameras[i], xc, &projected, &d_xc);
      const Eigen::Vector2d r = projected - pixels[i];
      total += r.squaredNorm();
      if (JtJ) {
        const Matrix23 J = d_xc * rotations[i];
        JtJ->noalias() += J.transpose() * J;
        Jtr->noalias() += J.transpose() * r;
      }
    }
    *cost = total;
    return std::isfinite(total);
  };

  Eigen::Vector3d X = *point;
  double cost = 0.0;
  Eigen::Matrix3d JtJ;
  Eigen::Vector3d Jtr;
  if (!evaluate(X, &cost, &JtJ, &Jtr)) return false;
  {
    const Eigen::Vector3d diag = JtJ.diagonal();
    if (!(diag.minCoeff() > 0.0)) return false;
    const Eigen::Vector3d inv_sqrt = diag.cwiseSqrt().cwiseInverse();
    const Eigen::Matrix3d S =
        inv_sqrt.asDiagonal() * JtJ * inv_sqrt.asDiagonal();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
    if (eig.info() != Eigen::Success ||
        !(eig.eigenvalues()(0) > 1e-14 * eig.eigenvalues()(2)))
      return false;
  }
  double damping = 1e-4;
  for (int iter = 0; iter < max_iterations; ++iter) {
    Eigen::Matrix3d A = JtJ;
    A.diagonal() += damping * JtJ.diagonal();
    const Eigen::Vector3d step = A.ldlt().solve(-Jtr);
    if (!step.allFinite()) break;
    const Eigen::Vector3d next = X + step;
    double next_cost = 0.0;
    if (evaluate(next, &next_cost, nullptr, nullptr) && next_cost < cost) {
      const double decrease = cost - next_cost;
      X = next;
      damping = std::max(damping / 10.0, 1e-12);
      if (!evaluate(X, &cost, &JtJ, &Jtr)) break;  // cannot happen
      if (decrease <= 1e-14 * (1.0 + cost)) break;
      if (step.norm() <= 1e-14 * (1.0 + X.norm())) break;
    } else {
      damping *= 10.0;
      if (damping > 1e10) break;
    }
  }
  *point = X;
  return true;
}

double TriangulationAngleDeg(const Eigen::Vector3d& center1,
                             const Eigen::Vector3d& center2,
                             const Eigen::Vector3d& point) {
  const Eigen::Vector3d a = point - center1;
  const Eigen::Vector3d b = point - center2;
  // atan2 of sine and cosine stays accurate for small angles.
  return kRadToDeg * std::atan2(a.cross(b).norm(), a.dot(b));
}

double ReprojectionErrorPx(const Camera& camera, const Rigid3& cam_from_world,
                           const Eigen::Vector3d& point,
                           const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d xc = cam_from_world * point;
  if (!(xc.z() > kMinDepth)) return kInf;
  Eigen::Vector2d projected;
  if (!Project(camera.model, camera.params.data(), xc.data(), projected.data()))
    return kInf;
  const double e = (projected - pixel).norm();
  return std::isfinite(e) ? e : kInf;
}

namespace {

// RANSAC over view pairs of one track.
class TrackEstimator {
 public:
  using Model = Eigen::Vector3d;
  static constexpr int kMinSampleSize = 2;

  TrackEstimator(const std::vector<const Camera*>& cameras,
                 const std::vector<Rigid3>& poses,
                 const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector2d>& normalized,
                 double min_tri_angle_deg)
      : cameras_(cameras),
        poses_(poses),
        pixels_(pixels),
        normalized_(normalized),
        min_tri_angle_deg_(min_tri_angle_deg) {}

  size_t NumData() const { return poses_.size(); }

  // Two-view DLT; kept when in front of both cameras and seen under at
  // least the minimum triangulation angle.
  std::vector<Model> Estimate(const std::vector<size_t>& sample) const {
    const size_t i = sample[0], j = sample[1];
    Eigen::Vector3d X;
    if (!TriangulateMultiView({poses_[i], poses_[j]},
                              {normalized_[i], normalized_[j]}, &X))
      return {};
    if (!((poses_[i] * X).z() > kMinDepth) ||
        !((poses_[j] * X).z() > kMinDepth))
      return {};
    if (!(TriangulationAngleDeg(poses_[i].Center(), poses_[j].Center(), X) >=
          min_tri_angle_deg_))
      return {};
    return {X};
  }

  void SquaredResiduals(const Model& X, std::vector<double>* out) const {
    out->resize(poses_.size());
    for (size_t i = 0; i < poses_.size(); ++i) {
      const double e =
          ReprojectionErrorPx(*cameras_[i], poses_[i], X, pixels_[i]);
      (*out)[i] = e * e;
    }
  }

  bool Refit(const std::vector<size_t>& inliers, Model* X) const {
    std::vector<Rigid3> poses;
    std::vector<Eigen::Vector2d> normalized;
    for (size_t i : inliers) {
      poses.push_back(poses_[i]);
      normalized.push_back(normalized_[i]);
    }
    return TriangulateMultiView(poses, normalized, X);
  }

 private:
  const std::vector<const Camera*>& cameras_;
  const std::vector<Rigid3>& poses_;
  const std::vector<Eigen::Vector2d>& pixels_;
  const std::vector<Eigen::Vector2d>& normalized_;
  double min_tri_angle_deg_;
};

size_t ScoreViews(const std::vector<const Camera*>& cameras,
                  const std::vector<Rigid3>& poses,
                  const std::vector<Eigen::Vector2d>& pixels,
                  const Eigen::Vector3d& X, double max_error_px,
                  std::vector<bool>* mask) {
  mask->assign(poses.size(), false);
  size_t count = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    (*mask)[i] = ReprojectionErrorPx(*cameras[i], poses[i], X, pixels[i]) <=
                 max_error_px;
    count += (*mask)[i];
  }
  return count;
}

}  // namespace

TriangulationResult TriangulateTrack(const std::vector<const Camera*>& cameras,
                                     const std::vector<Rigid3>& cams_from_world,
                                     const std::vector<Eigen::Vector2d>& pixels,
                                     const TriangulationOptions& options) {
  TriangulationResult result;
  const size_t n = cameras.size();
  result.inlier_mask.assign(n, false);
  if (n < 2 || cams_from_world.size() != n || pixels.size() != n) return result;
  if (!(std::isfinite(options.max_error_px) && options.max_error_px > 0.0) ||
      !(options.min_tri_angle_deg >= 0.0 && options.min_tri_angle_deg <= 180.0))
    return result;
  std::vector<Eigen::Vector2d> normalized(n);
  for (size_t i = 0; i < n; ++i) {
    if (!CameraIsUsable(cameras[i]) || !PoseIsFinite(cams_from_world[i]))
      return result;
    if (!pixels[i].allFinite()) {
      normalized[i].setConstant(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    Eigen::Vector3d ray;
    Unproject(cameras[i]->model, cameras[i]->params.data(), pixels[i].data(),
              ray.data());
    normalized[i] = ray.head<2>();
  }

  RansacOptions ransac;
  ransac.max_error = options.max_error_px;
  ransac.confidence = 0.999;
  // A track has n (n - 1) / 2 pairs: 5 draws per pair (at least 20) make
  // missing a given pair unlikely and bound the work when no pair qualifies.
  const size_t num_pairs = n * (n - 1) / 2;
  ransac.max_iterations =
      static_cast<int>(std::min<size_t>(1000, std::max<size_t>(20, 5 * num_pairs)));
  ransac.seed = options.seed;
  const TrackEstimator estimator(cameras, cams_from_world, pixels, normalized,
                                 options.min_tri_angle_deg);
  const RansacResult<Eigen::Vector3d> ransac_result =
      RunRansac(estimator, ransac);
  if (!ransac_result.report.success) return result;

  Eigen::Vector3d X = ransac_result.model;
  std::vector<bool> mask;
  size_t count = ScoreViews(cameras, cams_from_world, pixels, X,
                            options.max_error_px, &mask);

  // Refit on the inliers: DLT, then the nonlinear refinement; kept unless it
  // loses inliers.
  std::vector<const Camera*> in_cameras;
  std::vector<Rigid3> in_poses;
  std::vector<Eigen::Vector2d> in_pixels, in_normalized;
  for (size_t i = 0; i < n; ++i) {
    if (!mask[i]) continue;
    in_cameras.push_back(cameras[i]);
    in_poses.push_back(cams_from_world[i]);
    in_pixels.push_back(pixels[i]);
    in_normalized.push_back(normalized[i]);
  }
  Eigen::Vector3d refit = X;
  Eigen::Vector3d dlt;
  if (TriangulateMultiView(in_poses, in_normalized, &dlt)) {
    std::vector<bool> dlt_mask;
    if (ScoreViews(cameras, cams_from_world, pixels, dlt, options.max_error_px,
                   &dlt_mask) >= count)
      refit = dlt;
  }
  if (RefinePoint(in_cameras, in_poses, in_pixels, &refit)) {
    std::vector<bool> refit_mask;
    const size_t refit_count =
        ScoreViews(cameras, cams_from_world, pixels, refit,
                   options.max_error_px, &refit_mask);
    if (refit_count >= count) {
      X = refit;
      mask = std::move(refit_mask);
      count = refit_count;
    }
  }

  double max_angle = 0.0;
  for (size_t i = 0; i < n; ++i) {
    if (!mask[i]) continue;
    const Eigen::Vector3d ci = cams_from_world[i].Center();
    for (size_t j = i + 1; j < n; ++j) {
      if (!mask[j]) continue;
      max_angle = std::max(
          max_angle, TriangulationAngleDeg(ci, cams_from_world[j].Center(), X));
    }
  }
  result.point = X;
  result.inlier_mask = mask;
  result.max_angle_deg = max_angle;
  result.success = count >= 2 && max_angle >= options.min_tri_angle_deg;
  return result;
}

}  // namespace percept::geometry
