// Multi-view triangulation of one 3D point: linear (DLT), nonlinear
// refinement of the pixel reprojection error, the helpers a mapper needs
// (triangulation angle, reprojection error) and a robust triangulation of a
// feature track (RANSAC over view pairs, as COLMAP's EstimateTriangulation).
//
// Poses are cam_from_world; pixels follow the COLMAP convention of
// Camera::Project / Unproject.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "percept/core/camera.h"
#include "percept/core/pose.h"

namespace percept::geometry {

// Multi-view DLT (n >= 2 views) on the point's normalized image coordinates
// (x/z, y/z) per view: the homogeneous X minimising
// sum_i |(I - b_i b_i^T) P_i X|^2 (b_i the unit bearing, P_i = [R_i | t_i]),
// computed in coordinates centred and scaled on the camera centres.
// Returns false when the input is invalid (sizes, n < 2, non-finite) or
// degenerate: no baseline, the solution is not unique, or the point is at
// infinity. Cheirality is NOT checked: the point is returned even when it
// lies behind a camera; callers check depths (ReprojectionErrorPx gives +inf
// for points behind a camera).
bool TriangulateMultiView(const std::vector<Rigid3>& cams_from_world,
                          const std::vector<Eigen::Vector2d>& normalized,
                          Eigen::Vector3d* point);

// Levenberg-Marquardt refinement of *point minimising the sum of squared
// pixel reprojection errors over the views (camera i, pose i, pixel i).
// Views where the starting point is behind the camera are left out; steps
// that would put the point behind a used view are rejected; the cost never
// increases. Returns false (point unchanged) for invalid input (sizes, null
// camera, non-finite values), fewer than 2 usable views or a singular system.
bool RefinePoint(const std::vector<const Camera*>& cameras,
                 const std::vector<Rigid3>& cams_from_world,
                 const std::vector<Eigen::Vector2d>& pixels,
                 Eigen::Vector3d* point, int max_iterations = 20);

// Angle in degrees, in [0, 180], between the rays from two camera centres to
// the point. 0 when the point coincides with a centre.
double TriangulationAngleDeg(const Eigen::Vector3d& center1,
                             const Eigen::Vector3d& center2,
                             const Eigen::Vector3d& point);

// Reprojection error in pixels of a world point in one view; +inf when the
// point is behind the camera (depth <= machine epsilon) or the projection is
// not finite.
double ReprojectionErrorPx(const Camera& camera, const Rigid3& cam_from_world,
                           const Eigen::Vector3d& point,
                           const Eigen::Vector2d& pixel);

struct TriangulationOptions {
  // Inlier threshold on the reprojection error in pixels (> 0).
  double max_error_px = 4.0;
  // A track is accepted only if some pair of inlier views sees the point
  // under at least this angle; minimal samples below it are rejected.
  double min_tri_angle_deg = 1.5;
  // RANSAC seed: same input and seed, same result.
  uint64_t seed = 0;
};

struct TriangulationResult {
  bool success = false;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  // Per view: reprojection error <= max_error_px with positive depth.
  std::vector<bool> inlier_mask;
  // Largest triangulation angle over pairs of inlier views, degrees.
  double max_angle_deg = 0;
};

// Robust triangulation of a track (one pixel per view). RANSAC over view
// pairs: a pair gives a point by two-view DLT when it is in front of both
// cameras and seen under >= min_tri_angle_deg; views are scored by squared
// reprojection error (MSAC, threshold max_error_px). The best point is refit
// on its inliers (TriangulateMultiView + RefinePoint) and the inliers are
// re-scored. success needs >= 2 inlier views with some pair at
// >= min_tri_angle_deg. Invalid input (sizes, fewer than 2 views, null or
// invalid cameras, non-finite poses, invalid options) gives success = false
// with point, mask and angle at their defaults; when RANSAC found a point but
// the angle test fails, they are filled (for diagnostics) with success false.
// Views with non-finite pixels are outliers. Deterministic (seeded).
TriangulationResult TriangulateTrack(const std::vector<const Camera*>& cameras,
                                     const std::vector<Rigid3>& cams_from_world,
                                     const std::vector<Eigen::Vector2d>& pixels,
                                     const TriangulationOptions& options);

}  // namespace percept::geometry
