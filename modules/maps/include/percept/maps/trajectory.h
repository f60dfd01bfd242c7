// Trajectory error metrics: absolute trajectory error (ATE) after a rigid or
// similarity alignment, and the relative pose error per metre travelled
// (RPE, as KITTI's odometry benchmark reports it).
//
// Trajectories are std::vector<Rigid3> of world_from_sensor poses (the
// sensor position in world coordinates is the translation), the estimate and
// the ground truth in the same order and of the same length, pose i of one
// corresponding to pose i of the other.
#pragma once

#include <cstddef>
#include <vector>

#include "percept/core/pose.h"
#include "percept/core/status.h"

namespace percept::maps {

enum class TrajectoryAlignment {
  kNone,        // compare as given (same world frame)
  kRigid,       // rotation and translation (Horn / Umeyama without scale)
  kSimilarity,  // rotation, translation and scale (Umeyama)
};

struct AteOptions {
  TrajectoryAlignment alignment = TrajectoryAlignment::kRigid;
};

struct AteResult {
  // ground_truth_world <- estimated_world, applied to the estimate before
  // the errors are taken (identity for kNone, scale 1 for kRigid).
  Sim3 alignment;
  size_t num_poses = 0;
  // |p_gt - S p_est| over the poses, metres (ground-truth units).
  double rmse_m = 0, mean_m = 0, median_m = 0, max_m = 0;
  // Angle of R_gt^T (R_S R_est), degrees.
  double rotation_rmse_deg = 0, rotation_max_deg = 0;
};

// kInvalidArgument when the lengths differ, fewer than 3 poses (kRigid,
// kSimilarity; 1 for kNone), or a non-finite pose; kFailedPrecondition when
// the positions do not fix an alignment (collinear or coincident; the
// message is the geometry module's).
StatusOr<AteResult> AbsoluteTrajectoryError(
    const std::vector<Rigid3>& estimated,
    const std::vector<Rigid3>& ground_truth, const AteOptions& options = {});

struct RpeOptions {
  // Segment length in metres travelled along the ground truth; > 0. For
  // each start pose i (every `stride`-th) the pair is (i, j) with j the first
  // pose whose travelled distance from i is >= delta_m. Starts without such
  // a j (the end of the trajectory) are left out.
  double delta_m = 1.0;
  size_t stride = 1;  // >= 1
};

struct RpeResult {
  size_t num_pairs = 0;
  // Per pair: E = (gt_i^-1 gt_j)^-1 (est_i^-1 est_j), d = the ground-truth
  // distance travelled from i to j (>= delta_m). Translation error
  // 100 |t_E| / d in percent, rotation error angle(E) / d in deg/m.
  double translation_mean_percent = 0, translation_rmse_percent = 0;
  double rotation_mean_deg_per_m = 0, rotation_rmse_deg_per_m = 0;
  double mean_distance_m = 0;  // mean d over the pairs
};

// kInvalidArgument for different lengths, a non-finite pose or bad options;
// kFailedPrecondition when no pair exists (the trajectory travels less than
// delta_m), the message giving the distance travelled.
StatusOr<RpeResult> RelativePoseError(const std::vector<Rigid3>& estimated,
                                      const std::vector<Rigid3>& ground_truth,
                                      const RpeOptions& options = {});

}  // namespace percept::maps
