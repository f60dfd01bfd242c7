// Incremental structure from motion: tracks from the verified pairs, an
// initial pair, then image after image registered by P3P in our RANSAC,
// new points triangulated, local and global bundle adjustment (Ceres, module
// optim) and outlier filtering. A view graph that falls apart gives several
// models. Plain C++: no pipeline, no files.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/camera.h"
#include "percept/core/pose.h"
#include "percept/core/reconstruction.h"
#include "percept/core/status.h"
#include "percept/geometry/two_view.h"

namespace percept::sfm {

struct MapperCamera {
  Camera camera;
  // Known intrinsics (from the config or EXIF) are held fixed unless
  // MapperOptions::refine_known_intrinsics; unknown ones (the focal prior)
  // are refined by PnP (first image of the camera) and bundle adjustment.
  bool known_intrinsics = false;
};

struct MapperImage {
  ImageId id;
  CameraId camera_id;
  std::string name;
  std::vector<Eigen::Vector2d> keypoints;  // pixels, COLMAP convention
};

struct MapperPair {
  ImageId image1, image2;
  geometry::TwoViewConfig config = geometry::TwoViewConfig::kUnverified;
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();  // x2^T F x1 = 0 in pixels
  Rigid3 cam2_from_cam1;                         // calibrated pairs: |t| = 1
  double h_f_inlier_ratio = 0;
  double median_tri_angle_deg = 0;
  std::vector<std::pair<uint32_t, uint32_t>> inliers;  // keypoint indices
};

struct MapperInput {
  std::vector<MapperCamera> cameras;
  std::vector<MapperImage> images;
  std::vector<MapperPair> pairs;
};

struct MapperOptions {
  // Initial pair: verified calibrated/uncalibrated pairs with at least
  // init_min_inliers inliers, an H/F inlier ratio under init_max_h_f_ratio
  // and a median triangulation angle of init_min_tri_angle_deg; the pair is
  // kept when at least init_min_points points survive bundle adjustment.
  double init_min_tri_angle_deg = 16.0;
  double init_max_h_f_ratio = 0.7;
  int init_min_inliers = 100;
  int init_min_points = 100;
  int init_max_trials = 20;
  // Registration.
  double abs_pose_max_error_px = 12.0;
  int abs_pose_min_inliers = 30;
  // Triangulation and filtering.
  double max_reproj_error_px = 4.0;
  double min_tri_angle_deg = 1.5;
  // Bundle adjustment.
  int local_ba_images = 6;          // the new image and its most connected neighbours
  double global_ba_growth = 0.1;    // global BA when the model grew by this fraction
  int ba_max_iterations = 50;
  bool refine_known_intrinsics = false;
  // Models.
  bool multiple_models = true;
  int min_model_size = 3;           // smaller models are discarded
  int max_models = 20;
  int num_threads = 0;
  uint64_t seed = 0;
  Status Check() const;
};

struct UnregisteredImage {
  ImageId id;
  std::string name;
  std::string reason;
};

struct MapperStats {
  size_t tracks = 0, skipped_track_matches = 0;
  double mean_track_length = 0;  // of the tracks (before triangulation)
  size_t local_ba = 0, global_ba = 0;
  double ba_time_s = 0;
  size_t init_pairs_tried = 0;
  size_t registrations_tried = 0, registrations_failed = 0;
  size_t points_filtered = 0, observations_filtered = 0;
};

struct MapperResult {
  std::vector<Reconstruction> models;         // largest first
  std::vector<UnregisteredImage> unregistered;  // with the reason
  MapperStats stats;
};

// `tick` is called between registrations (cancel: return a non-OK status,
// which RunMapper returns). `on_register(registered, total)` reports progress.
// `cancelled` is polled inside bundle adjustment (once per iteration).
struct MapperCallbacks {
  std::function<Status()> tick;
  std::function<bool()> cancelled;
  std::function<void(size_t, size_t)> on_register;
};

StatusOr<MapperResult> RunMapper(const MapperInput& input, const MapperOptions& options,
                                 const MapperCallbacks& callbacks = {});

}  // namespace percept::sfm
