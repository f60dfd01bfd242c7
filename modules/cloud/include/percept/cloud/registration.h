// Registration of a source cloud onto a target: T (4x4, row-major when
// written) with p_target = T * p_source, in world coordinates.
//
//   Icp(...)                 point-to-point or point-to-plane ICP (ours), with
//                            robust kernels and coarse-to-fine voxel levels;
//                            GICP through PCL.
//   GlobalRegistration(...)  FPFH features + RANSAC with prerejection, for
//                            clouds with no initial guess.
//
// Results carry Open3D's metrics: fitness (fraction of source points with a
// target point within max_correspondence_distance) and inlier_rmse, plus the
// median nearest-neighbour distance of the overlap. A result whose fitness is
// below `min_fitness` has success = false: callers must not use its pose as
// if it were right.
//
// Clouds with different local origins are handled: the work happens relative
// to the target's origin and T is returned in world coordinates.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {

enum class IcpMethod { kPointToPoint, kPointToPlane, kGicp };
enum class RobustKernel { kNone, kHuber, kTukey };

StatusOr<IcpMethod> IcpMethodFromName(const std::string& name);  // point_to_point, point_to_plane, gicp
const char* IcpMethodName(IcpMethod method);
StatusOr<RobustKernel> RobustKernelFromName(const std::string& name);  // none, huber, tukey
const char* RobustKernelName(RobustKernel kernel);

struct IcpOptions {
  IcpMethod method = IcpMethod::kPointToPlane;
  // Correspondences farther apart than this (metres, > 0) are ignored.
  double max_correspondence_distance = 0.01;
  int max_iterations = 30;  // per level, >= 1
  // Stop a level when, between two iterations, both |change of fitness| <
  // relative_fitness and |change of inlier RMSE| < relative_rmse (metres).
  // This is Open3D's ICPConvergenceCriteria, whose names these are: despite
  // the name, Open3D compares absolute differences, and so do we (same
  // options, same stopping iteration). 0 never stops early.
  double relative_fitness = 1e-6;
  double relative_rmse = 1e-6;
  // Iteratively reweighted least squares: each correspondence is weighted by
  // the kernel of its residual (point-to-plane: the distance along the target
  // normal; point-to-point: the distance). Huber: 1 up to the scale, then
  // scale / |r|; Tukey: (1 - (r / scale)^2)^2, 0 beyond the scale.
  RobustKernel kernel = RobustKernel::kNone;
  // Kernel scale in metres; 0: max_correspondence_distance / 3.
  double kernel_scale = 0;
  // Coarse-to-fine: one ICP run (up to max_iterations) per entry, each
  // starting from the previous one's result. An entry v > 0 (metres) runs on
  // both clouds reduced by VoxelDownsample(v) (voxel centroids on a grid
  // anchored at the target's origin; target normals averaged) and accepts
  // correspondences up to max(max_correspondence_distance, 2 v); an entry 0
  // runs at full resolution with max_correspondence_distance. Entries are
  // >= 0 and strictly decreasing (so 0 can only be last). Empty: {0}.
  // Whatever the last level, the reported fitness, inlier_rmse,
  // correspondences and median_nn_distance are measured on the full clouds
  // with max_correspondence_distance.
  std::vector<double> voxel_levels;
  // Point-to-plane needs target normals; when the target has none they are
  // estimated on each level's target (kNN PCA) with this many neighbours.
  // Target points whose normal is NaN count for the metrics but not in the
  // solve.
  int normal_neighbors = 30;
  double min_fitness = 0.1;  // below: success = false
  int threads = 0;
  std::function<bool()> cancelled;  // optional
  Status Check() const;
};

struct RegistrationResult {
  Eigen::Matrix4d transformation = Eigen::Matrix4d::Identity();  // source -> target
  bool success = false;
  std::string failure;       // why success is false ("fitness 0.02 < min_fitness 0.1", ...)
  double fitness = 0;        // inlier fraction of the source
  double inlier_rmse = 0;    // metres, over inliers
  size_t correspondences = 0;
  double median_nn_distance = 0;  // metres, over inliers, after alignment
  int iterations = 0;        // total over levels (RANSAC: trials)
  bool converged = false;    // convergence criterion met (not the cap)
  double time_s = 0;
  std::string method;        // "point_to_plane", "gicp", "fpfh_ransac", ...
};

// Metrics of `transformation` without moving it (success from min_fitness).
RegistrationResult EvaluateRegistration(const PointSet& source, const PointSet& target,
                                        const Eigen::Matrix4d& transformation,
                                        double max_correspondence_distance,
                                        double min_fitness = 0.1);

StatusOr<RegistrationResult> Icp(const PointSet& source, const PointSet& target,
                                 const Eigen::Matrix4d& init, const IcpOptions& options);

struct GlobalOptions {
  double voxel = 0.005;          // downsampling before features (metres, > 0)
  double normal_radius = 0;      // 0: 2 * voxel
  double feature_radius = 0;     // FPFH radius; 0: 5 * voxel
  double max_correspondence_distance = 0;  // inlier threshold; 0: 1.5 * voxel
  int max_iterations = 100000;   // RANSAC trials
  double confidence = 0.999;
  double edge_similarity = 0.9;  // prerejection: sample edge-length ratio
  double min_fitness = 0.1;
  uint64_t seed = 0;
  int threads = 0;
  std::function<bool()> cancelled;
  Status Check() const;
};

StatusOr<RegistrationResult> GlobalRegistration(const PointSet& source, const PointSet& target,
                                                const GlobalOptions& options);

// Rotation angle (degrees) and translation norm (metres) of a * b^-1: the
// error of an estimate a against ground truth b.
double RotationErrorDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b);
double TranslationError(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b);

// Reads/writes a 4x4 row-major matrix as text (4 lines of 4 numbers;
// '#' comments allowed). Errors give file:line:col.
StatusOr<Eigen::Matrix4d> ReadTransform(const std::string& path);
Status WriteTransform(const std::string& path, const Eigen::Matrix4d& t,
                      const std::string& comment = "");

}  // namespace percept::cloud
