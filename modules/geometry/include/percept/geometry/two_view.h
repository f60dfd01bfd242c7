// Two-view geometry: minimal solvers written on Eigen (so they live inside our
// RANSAC), their RANSAC estimators, and per-pair model selection as COLMAP
// does it (calibrated E / uncalibrated F / planar / panoramic / degenerate).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/camera.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/geometry/ransac.h"

namespace percept::geometry {

using Points2D = std::vector<Eigen::Vector2d>;

// --- Minimal and linear solvers --------------------------------------------
// Essential matrices from 5 correspondences in normalized image coordinates
// (Nistér 2004): up to 10 real solutions.
std::vector<Eigen::Matrix3d> EssentialFivePoint(const Points2D& x1, const Points2D& x2);
// Fundamental matrices from 7 correspondences (1 or 3 real solutions).
std::vector<Eigen::Matrix3d> FundamentalSevenPoint(const Points2D& x1, const Points2D& x2);
// Normalized 8-point (Hartley) on n >= 8 correspondences, rank 2 enforced.
// Returns false for degenerate input.
bool FundamentalEightPoint(const Points2D& x1, const Points2D& x2, Eigen::Matrix3d* F);
// Normalized DLT homography x2 ~ H x1 on n >= 4 correspondences.
bool HomographyDlt(const Points2D& x1, const Points2D& x2, Eigen::Matrix3d* H);

// Squared Sampson distance of x2^T F x1 = 0 (F or E with matching coordinates).
double SampsonErrorSquared(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                           const Eigen::Vector2d& x2);
// Squared transfer error |x2 - H x1|^2.
double HomographyErrorSquared(const Eigen::Matrix3d& H, const Eigen::Vector2d& x1,
                              const Eigen::Vector2d& x2);

// E = [t]x R: the four (R, t) candidates, and the one that puts the most
// points in front of both cameras (cheirality). Returns that count; fills
// cam2_from_cam1 (|t| = 1) and the per-point mask.
void DecomposeEssential(const Eigen::Matrix3d& E, Eigen::Matrix3d* R1, Eigen::Matrix3d* R2,
                        Eigen::Vector3d* t);
size_t RecoverPoseFromEssential(const Eigen::Matrix3d& E, const Points2D& x1n,
                                const Points2D& x2n, Rigid3* cam2_from_cam1,
                                std::vector<bool>* in_front = nullptr);

// Linear triangulation (DLT) of normalized points for cam1 = [I|0] and
// cam2 = cam2_from_cam1; and the triangulation angle at the point (radians).
Eigen::Vector3d TriangulatePoint(const Rigid3& cam2_from_cam1, const Eigen::Vector2d& x1n,
                                 const Eigen::Vector2d& x2n);
double TriangulationAngle(const Rigid3& cam2_from_cam1, const Eigen::Vector3d& point_cam1);

// --- Robust estimation --------------------------------------------------------
struct TwoViewModelResult {
  bool success = false;
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Zero();  // E, F or H
  std::vector<bool> inlier_mask;
  size_t num_inliers = 0;
  RansacReport report;
};
// x1n/x2n normalized coordinates; max_error in normalized units.
// All three: x1.size() != x2.size() gives success = false (mask sized x1);
// pairs with non-finite coordinates are outliers. Invalid RansacOptions throw
// std::invalid_argument, as RunRansac does (check them first).
TwoViewModelResult EstimateEssentialRansac(const Points2D& x1n, const Points2D& x2n,
                                           const RansacOptions& options);
// Pixel coordinates; max_error in pixels.
TwoViewModelResult EstimateFundamentalRansac(const Points2D& x1, const Points2D& x2,
                                             const RansacOptions& options);
TwoViewModelResult EstimateHomographyRansac(const Points2D& x1, const Points2D& x2,
                                            const RansacOptions& options);

// --- Per-pair model selection -------------------------------------------------
enum class TwoViewConfig : uint8_t {
  kUnverified = 0,   // too few inliers (see `reason`)
  kDegenerate = 1,   // no motion: median displacement < 0.5 px (identical images)
  kCalibrated = 2,   // E
  kUncalibrated = 3, // F
  kPlanar = 4,       // H explains the scene, with translation
  kPanoramic = 5,    // pure rotation
  kPlanarOrPanoramic = 6,
};
const char* TwoViewConfigName(TwoViewConfig config);  // "calibrated", ...

struct TwoViewOptions {
  int min_inliers = 15;
  double max_error_px = 4.0;          // RANSAC threshold in pixels
  double confidence = 0.999;
  int max_iterations = 10000;
  double max_h_inlier_ratio = 0.8;    // H/F or H/E above this: planar or panoramic
  double min_tri_angle_deg = 1.5;     // below: panoramic (pure rotation)
  // Calibrated only: E is trusted when E inliers / F inliers >= this (as
  // COLMAP's min_E_F_inlier_ratio); below, the intrinsics look wrong and the
  // pair is treated as uncalibrated.
  double min_e_f_inlier_ratio = 0.95;
  uint64_t seed = 0;
  Status Check() const;
};

struct TwoViewGeometry {
  TwoViewConfig config = TwoViewConfig::kUnverified;
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Rigid3 cam2_from_cam1;  // calibrated/planar: |t| = 1; panoramic: t = 0
  std::vector<uint32_t> inliers;  // indices into the pair's match list
  // H inliers / F (or E) inliers. H's RANSAC stops once it could have found
  // a plane above max_h_inlier_ratio, so below that the ratio is a lower bound.
  double h_f_inlier_ratio = 0.0;
  double median_tri_angle_deg = 0.0;
  std::string reason;             // why unverified or degenerate
};

// x1, x2: matched keypoints in pixels (same order as the match list). With
// both cameras known (calibrated), E is estimated in normalized coordinates
// with the pixel threshold converted; otherwise F. Chooses the configuration
// from the H/F (H/E) inlier ratio and the triangulation angle, as COLMAP does.
TwoViewGeometry EstimateTwoViewGeometry(const Points2D& x1, const Points2D& x2,
                                        const Camera* camera1, const Camera* camera2,
                                        const TwoViewOptions& options);

}  // namespace percept::geometry
