// Bundle adjustment over a Reconstruction: jointly refines camera poses,
// intrinsics and 3D points to minimise the reprojection error, with Ceres
// (which stays inside modules/optim/src).
//
// Residual per observation: Project(camera, cam_from_world * X) - observed, in
// pixels, for every camera model of percept/core/camera.h. Intrinsics are
// shared by all images of a camera. Poses are cam_from_world: a unit
// quaternion (kept on the unit sphere by a quaternion manifold) and a
// translation.
//
// Gauge. Bundle adjustment only sees images, so a similarity transform of the
// whole scene (7 degrees of freedom) leaves the cost unchanged. When no pose
// is held constant (and no point either), BundleAdjust fixes the gauge as
// COLMAP does: the first image of the problem keeps its pose (6 dof) and the
// second image (the next one whose centre differs from the first's) keeps one
// coordinate of its translation (the scale). The coordinate kept is the
// largest-magnitude one of R2 (C2 - C1), the baseline in the second camera's
// frame: the translation component that a scaling about the first camera
// changes most (this equals COLMAP's "largest coordinate of t2" when the first
// camera sits at the origin). Constant poses or points fix the gauge
// themselves, and then nothing else is held.
#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "percept/core/ids.h"
#include "percept/core/reconstruction.h"
#include "percept/core/status.h"

namespace percept::optim {

// Robust loss on the squared pixel error s = |r|^2, with scale a (pixels):
// trivial s; soft_l1 2a^2(sqrt(1 + s/a^2) - 1); huber s for s <= a^2, else
// 2a sqrt(s) - a^2; cauchy a^2 log(1 + s/a^2). As Ceres defines them.
enum class LossType { kTrivial, kSoftL1, kHuber, kCauchy };

// "trivial", "soft_l1", "huber", "cauchy".
const char* LossTypeName(LossType loss);
std::optional<LossType> LossTypeFromName(const std::string& name);

struct BundleAdjustmentOptions {
  LossType loss = LossType::kTrivial;
  double loss_scale = 1.0;  // pixels; > 0
  bool refine_focal_length = true;
  bool refine_principal_point = false;
  bool refine_extra_params = true;  // distortion coefficients
  bool refine_extrinsics = true;    // false: every pose is constant
  int max_iterations = 100;         // >= 0 (0: evaluate only)
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  int num_threads = 0;  // 0 = all cores
  // kAuto: dense Schur up to 50 images, sparse Schur (SuiteSparse, else
  // Eigen's sparse Cholesky) up to 1000, else iterative Schur with the
  // SCHUR_JACOBI preconditioner. When the problem has no free points or
  // nothing but free points, Schur elimination has nothing to eliminate and
  // sparse normal Cholesky is used instead, whatever was asked.
  enum class Solver {
    kAuto,
    kDenseSchur,
    kSparseSchur,
    kIterativeSchur
  } solver = Solver::kAuto;
  // Polled once per iteration; returning true stops the solve and
  // BundleAdjust returns kCancelled (the model then holds the last iterate).
  std::function<bool()> cancelled;

  // kInvalidArgument naming the field for a loss_scale that is not finite
  // and > 0, a tolerance that is negative or not finite, a negative
  // iteration or thread count, or an enum value out of range.
  Status Check() const;
};

// "auto", "dense_schur", "sparse_schur", "iterative_schur".
const char* SolverOptionName(BundleAdjustmentOptions::Solver solver);
std::optional<BundleAdjustmentOptions::Solver> SolverOptionFromName(
    const std::string& name);

// Which observations enter and which parameters are free. Every id must exist
// in the model (else kInvalidArgument naming it).
struct BundleAdjustmentConfig {
  // Images whose observations enter; empty = every image that observes a
  // point. Images named in constant_poses are added to this set.
  std::vector<ImageId> images;
  std::vector<ImageId> constant_poses;     // poses held fixed (bit-identical)
  std::vector<CameraId> constant_cameras;  // intrinsics held fixed
  // Points held fixed, e.g. for local BA the points also observed by images
  // outside the window. Points not observed by the images are untouched.
  std::vector<Point3DId> constant_points;
};

struct BundleAdjustmentReport {
  bool success =
      false;  // Ceres' solution is usable (converged or hit the iteration cap)
  std::string termination;  // Ceres' message
  // 0.5 * sum of squared robustified residuals (Ceres' convention).
  double initial_cost = 0, final_cost = 0;
  // sqrt(mean over observations of |residual|^2), without the robust loss.
  double initial_rms_px = 0, final_rms_px = 0;
  int iterations = 0;   // Ceres' iterations (successful and not)
  double time_s = 0;    // Ceres' total time
  std::string solver;   // e.g. "DENSE_SCHUR", "SPARSE_SCHUR (SUITE_SPARSE)"
  int num_threads = 0;  // threads used
  size_t num_residuals =
      0;                  // observations in the problem (one 2D residual each)
  size_t num_images = 0;  // images with an observation in the problem
  size_t num_points = 0;  // points with an observation in the problem
  // Observations left out because the point was at or behind the camera
  // (z <= 0) before the solve. During the solve a step that moves a point
  // behind a camera is rejected (the trust region shrinks).
  size_t num_skipped_behind = 0;
};

// Adjusts `rec` in place; multithreaded (options.num_threads). Afterwards
// every point in the problem has its `error` updated (mean reprojection error
// over its whole track, pixels) and free quaternions are re-normalised.
// Errors: kInvalidArgument for bad options, unknown ids or non-finite
// parameters; kFailedPrecondition when the problem has no observations, an
// image's camera is missing or a keypoint names a missing point; kCancelled.
// A numerical failure of Ceres is not an error: the report says success =
// false, with Ceres' message (the model may then hold an intermediate state).
// Progress is logged at debug level (one line per iteration, one summary).
StatusOr<BundleAdjustmentReport> BundleAdjust(
    Reconstruction* rec, const BundleAdjustmentConfig& config,
    const BundleAdjustmentOptions& options);

// Mean reprojection error in pixels over the observations of `images` (empty:
// all images); observations at or behind the camera are left out. 0 when
// there are none.
double MeanReprojectionErrorPx(const Reconstruction& rec,
                               const std::vector<ImageId>& images = {});

// Sets each point's `error` to its mean reprojection error over its track
// (observations at or behind the camera left out; -1 when none is left).
// Empty `points`: every point.
void UpdatePointErrors(Reconstruction* rec,
                       const std::vector<Point3DId>& points = {});

}  // namespace percept::optim
