// Evaluates estimated cameras against ground truth: a robust similarity
// alignment of the camera centres (Umeyama inside RANSAC), then per image the
// camera-centre error (ground-truth units) and rotation error (degrees).
// Ground truth readers: Strecha .camera files, Middlebury *_par.txt, and any
// COLMAP model (via Reconstruction).
#pragma once

#include <string>
#include <vector>

#include "percept/core/pose.h"
#include "percept/core/reconstruction.h"
#include "percept/core/status.h"

namespace percept::geometry {

struct NamedPose {
  std::string name;       // image file name, e.g. "0000.jpg"
  Rigid3 cam_from_world;  // world -> camera
};

// A folder of Strecha "NAME.camera" files (K; distortion; R camera-to-world;
// centre; size). Names are the file names without ".camera". Intrinsics are
// ignored for the pose.
StatusOr<std::vector<NamedPose>> ReadStrechaCameras(const std::string& dir);
// Middlebury "*_par.txt": a count, then "name k11..k33 r11..r33 t1 t2 t3" with
// R, t world-to-camera.
StatusOr<std::vector<NamedPose>> ReadMiddleburyPar(const std::string& path);
std::vector<NamedPose> PosesFromReconstruction(const Reconstruction& rec);

struct CameraEvaluationOptions {
  // Inlier threshold on the aligned centre error, in ground-truth units;
  // 0 = automatic (5% of the median distance of the GT centres to their centroid).
  double max_center_error = 0.0;
  uint64_t seed = 0;
};

struct ImageEvaluation {
  std::string name;
  double center_error = 0.0;
  // Ground-truth centre minus the aligned estimated centre (ground-truth
  // frame and units); its norm is center_error.
  Eigen::Vector3d center_residual = Eigen::Vector3d::Zero();
  double rotation_error_deg = 0.0;
  bool inlier = false;
};

struct ErrorStats {
  double median = 0.0, mean = 0.0, max = 0.0;
};

struct CameraEvaluation {
  size_t num_ground_truth = 0;
  size_t num_estimated = 0;
  size_t num_matched = 0;  // names present in both
  size_t num_inliers = 0;
  double threshold = 0.0;  // the inlier threshold used
  Sim3 gt_from_estimated;
  ErrorStats center_error;    // over all matched images
  ErrorStats rotation_error;  // degrees, over all matched images
  // Gauge-free: over all pairs of matched images, the angle between the
  // estimated and the ground-truth relative rotation (no alignment involved).
  ErrorStats relative_rotation_error;
  // The part of the rotation errors all cameras share: the angle of the
  // chordal mean of the world-frame error rotations (R_gt^T R_aligned). When
  // it is close to rotation_error.median, the errors are one common rotation
  // the centre alignment did not fix (nearly collinear centres leave the
  // rotation about their line poorly determined), not errors between cameras.
  double shared_rotation_deg = 0.0;
  // How well the centres fix the alignment's rotation: the standard
  // deviation (degrees) of a least-squares fit of that rotation about its
  // least constrained axis (unit, ground-truth frame), from the inliers'
  // centre residuals (sigma^2 = sum |r|^2 / (3n - 7)) and their spread about
  // their centroid. Rotation errors below about twice this cannot be told
  // from the alignment's own error. 0 with fewer than 3 inliers, or collinear ones.
  double alignment_rotation_sigma_deg = 0.0;
  Eigen::Vector3d alignment_rotation_sigma_axis = Eigen::Vector3d::Zero();
  std::vector<ImageEvaluation> images;
  std::vector<std::string> missing;  // in ground truth, not estimated
};

// Needs at least 3 matched names.
StatusOr<CameraEvaluation> EvaluateCameras(const std::vector<NamedPose>& estimated,
                                           const std::vector<NamedPose>& ground_truth,
                                           const CameraEvaluationOptions& options);

}  // namespace percept::geometry
