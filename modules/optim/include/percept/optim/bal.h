// Bundle Adjustment in the Large (Agarwal et al., ECCV 2010) problems: read
// (plain text or bzip2), solve with Ceres, write back.
//
// File format (whitespace-separated ASCII, 0-based indices):
//   <num_cameras> <num_points> <num_observations>
//   <camera_index> <point_index> <x> <y>      x num_observations
//   <9 camera parameters>                     x num_cameras
//   <3 point coordinates>                     x num_points
// Camera: r (angle-axis, world -> camera), t, f, k1, k2. Projection:
//   P = R(r) X + t;  p = -P.xy / P.z;  pixel = f (1 + k1 |p|^2 + k2 |p|^4) p
// (the camera looks down -z; pixels have the origin at the image centre, +y
// up). The projection is evaluated whatever the sign of P.z, as BAL's own
// numbers are; only P.z == 0 makes an observation unusable.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "percept/core/status.h"
#include "percept/optim/bundle_adjustment.h"

namespace percept::optim {

struct BalObservation {
  int camera = 0;
  int point = 0;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
};

struct BalProblem {
  // r1 r2 r3 t1 t2 t3 f k1 k2 per camera.
  std::vector<std::array<double, 9>> cameras;
  std::vector<Eigen::Vector3d> points;
  std::vector<BalObservation> observations;
};

// BAL's projection of `point` by `camera` (9 parameters). False when P.z == 0.
bool BalProject(const std::array<double, 9>& camera,
                const Eigen::Vector3d& point, Eigen::Vector2d* pixel);

// sqrt(mean |projection - observed|^2) over the observations (those with
// P.z == 0 left out), pixels; 0 when none is left.
double BalRmsPx(const BalProblem& problem);

// Reads `path`; bzip2 data (magic "BZh") is decompressed with libbz2, other
// files are parsed as text. Errors name the file and the line (text) or the
// byte offset (compressed stream): kNotFound / kIoError for the file,
// kParseError for its content.
StatusOr<BalProblem> ReadBalProblem(const std::string& path);
// Parses BAL text; `name` prefixes the messages ("NAME:LINE: ...").
StatusOr<BalProblem> ParseBalProblem(std::string_view text,
                                     const std::string& name);

// BAL text with 17 significant digits (the values round-trip exactly).
std::string BalProblemText(const BalProblem& problem);
// Writes BalProblemText atomically (never a half-written file).
Status WriteBalProblem(const BalProblem& problem, const std::string& path);

// Solves the problem in place with a Schur solver (kAuto as for
// BundleAdjust: dense Schur up to 50 cameras, then sparse). Uses loss,
// loss_scale, refine_focal_length, refine_extra_params (k1, k2),
// refine_extrinsics, the iteration and tolerance settings, num_threads,
// solver and cancelled; the principal point does not exist in BAL. No gauge
// is fixed (Levenberg-Marquardt's damping copes). report.num_images counts
// cameras.
StatusOr<BundleAdjustmentReport> SolveBalProblem(
    BalProblem* problem, const BundleAdjustmentOptions& options);

}  // namespace percept::optim
