// Absolute camera pose from 2D-3D correspondences, written on Eigen so that
// the minimal solver lives inside our RANSAC: P3P (Lambda Twist, Persson &
// Nordberg 2018), EPnP (Lepetit, Moreno-Noguer & Fua 2009), the robust
// estimator (P3P in LO-RANSAC, COLMAP-style thresholds in pixels) and a
// Levenberg-Marquardt refinement of the pose (and optionally the focal).
//
// Conventions: poses are cam_from_world (x_cam = R x_world + t); pixels
// follow the COLMAP convention of Camera::Project / Unproject.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "percept/core/camera.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/geometry/ransac.h"

namespace percept::geometry {

// --- Minimal and linear solvers --------------------------------------------

// P3P from 3 bearing vectors in the camera frame (any non-zero length; they
// are normalized) and their 3 world points: every real cam_from_world with
// all three points in front of the camera (up to 4). Empty for degenerate
// input (collinear or coincident world points, parallel bearings, non-finite
// values). Solutions are polished by Gauss-Newton on the depths.
std::vector<Rigid3> P3P(const std::array<Eigen::Vector3d, 3>& bearings,
                        const std::array<Eigen::Vector3d, 3>& points);

// EPnP from n >= 4 normalized image points (x/z, y/z) and their world points.
// Handles general (4 control points) and planar (3 control points) scenes;
// with 4 or 5 points the kernel is large and the result is less reliable, so
// prefer n >= 6. Among the EPnP approximations (N = 1, 2, 3 kernel vectors,
// each polished by Gauss-Newton on the betas) the one with the lowest
// reprojection error is returned. False for degenerate input (n < 4, size
// mismatch, collinear points, non-finite values).
bool EPnP(const std::vector<Eigen::Vector2d>& normalized,
          const std::vector<Eigen::Vector3d>& points, Rigid3* cam_from_world);

// --- Nonlinear refinement ----------------------------------------------------

struct PoseRefineOptions {
  // Huber loss scale on the reprojection error in pixels; <= 0: plain least
  // squares.
  double huber_px = 1.0;
  int max_iterations = 50;
  // Also refine one focal scale: every focal entry of camera->params (f, or
  // fx and fy keeping their ratio) is multiplied by it.
  bool refine_focal_length = false;
};

// Levenberg-Marquardt (6 unknowns: rotation increment and translation; 7 with
// the focal scale) minimising the (Huber-)robust pixel reprojection error
// over the correspondences with mask[i] true. Correspondences whose point is
// behind the camera (or non-finite) at the start are left out, and steps that
// would put a used point behind the camera are rejected. The cost never
// increases: *cam_from_world (and camera->params) keep the best iterate.
// Returns false, leaving the outputs unchanged, when the problem is
// ill-posed: size mismatch, invalid camera, fewer usable correspondences than
// needed (3, or 4 with the focal), a rank-deficient system, or non-finite
// values. Returns true otherwise (also when the start was already optimal).
bool RefineAbsolutePose(const std::vector<Eigen::Vector2d>& pixels,
                        const std::vector<Eigen::Vector3d>& points,
                        const std::vector<bool>& mask,
                        const PoseRefineOptions& options, Camera* camera,
                        Rigid3* cam_from_world);

// --- Robust estimation -------------------------------------------------------

// The RANSAC defaults for absolute pose (max_error is overwritten from
// AbsolutePoseOptions::max_error_px): confidence 0.9999, 100 to 10000 trials.
RansacOptions DefaultAbsolutePoseRansacOptions();

struct AbsolutePoseOptions {
  // RANSAC inlier threshold on the reprojection error in pixels (COLMAP's
  // default). Finite and > 0.
  double max_error_px = 12.0;
  // ransac.max_error is ignored: max_error_px is used.
  RansacOptions ransac = DefaultAbsolutePoseRansacOptions();
  // Fewer inliers -> failure. >= 3.
  size_t min_inliers = 30;
  // Nonlinear refinement (Huber, 1 px) on the inliers.
  bool refine = true;
  // Also refine the camera's focal (reported in AbsolutePoseResult::camera),
  // for an unknown focal. Needs refine.
  bool refine_focal_length = false;

  // InvalidArgument naming the field, its accepted range and the value.
  Status Check() const;
};

struct AbsolutePoseResult {
  bool success = false;
  // Human-readable reason when !success.
  std::string failure;
  Rigid3 cam_from_world;
  // The input camera, with the refined focal when refine_focal_length.
  Camera camera;
  // Per correspondence: reprojection error <= max_error_px with positive
  // depth under the final pose and camera.
  std::vector<bool> inlier_mask;
  size_t num_inliers = 0;
  RansacReport ransac;
};

// pixels: observations (COLMAP pixel convention); points: world points, same
// order. P3P in LO-RANSAC (residual: reprojection error in pixels through the
// camera model; points behind the camera are outliers; LO refits by
// Levenberg-Marquardt on the inliers, falling back to EPnP), then the final
// refinement on the inliers (re-run once if the inlier set changes). Never
// throws: invalid options or camera, size mismatch, too few points or
// inliers give success = false with the reason. Correspondences with
// non-finite values are outliers.
AbsolutePoseResult EstimateAbsolutePose(
    const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
    const std::vector<Eigen::Vector3d>& points,
    const AbsolutePoseOptions& options);

}  // namespace percept::geometry
