// Graph SLAM from ICP constraints: "ICP does not solve SLAM, but it creates
// constraints for graph SLAM".
//
// 1. Every scan is voxel-downsampled (in its sensor frame) and given normals.
// 2. Sequential matching: scan k onto scan k-1 by point-to-plane ICP (ours,
//    Gauss-Newton on the cloud module's k-d tree), seeded with the odometry
//    motion (the scans' input poses) when there is one. The odometry then
//    also enters the ICP cost as a prior on the relative pose, with the
//    information of the odometry model (translation sigma proportional to the
//    step, rotation sigma per metre plus a floor) times `odometry_weight`:
//    x_t = argmax p(z_t | x_t, m) p(x_t | u_t-1, x_t-1). Without input poses
//    the previous relative motion seeds the next match (constant velocity),
//    and with `sequential_global` a global registration (FPFH + RANSAC) also
//    starts it: scans without any pose, such as object scans all around.
//    A match whose fitness is below min_fitness falls back to the odometry
//    edge (with the odometry information) when there is odometry, and else
//    leaves the graph disconnected there (reported; each piece then keeps its
//    first scan fixed).
// 3. Information per ICP edge: the Gauss-Newton Hessian of the point-to-plane
//    cost at the optimum, J^T J / sigma^2 with sigma the inlier residual RMS
//    (at least `min_sigma`), scaled by effective_correspondences / N for N
//    correspondences: neighbouring residuals are correlated (and ICP's errors
//    are mostly systematic), so the raw Hessian of 10^4 points would claim
//    micrometres and make every consistent loop closure look wrong.
//    A match is accepted when its fitness is at least min_fitness (loop
//    closures: loop_min_fitness) and its inlier RMS at most max_rmse.
// 4. Loop closures. Candidates: scan pairs at least loop_min_separation apart
//    in the sequence whose sensors are within loop_radius under the current
//    estimate (pose proximity; the loop_proximity_candidates closest), plus, per scan, the loop_descriptor_candidates
//    scans with the closest global descriptor (a rotation-invariant histogram
//    of horizontal ranges and heights). A proximity candidate is verified by
//    ICP from the current estimate; a descriptor candidate by global
//    registration (FPFH + RANSAC, cloud module) and then ICP. Accepted: fitness
//    >= loop_min_fitness.
// 5. Pose-graph optimisation on Ceres (percept_optim) over SE(3), with
//    switchable constraints (default) or a robust loss on the loop closures,
//    so that a wrong loop closure cannot bend the map. Without odometry
//    (pose_role kInitialGuess, or no input poses) the robustness covers every
//    edge: no match is then more trustworthy than another. The gauge: scan 0.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "percept/core/point_set.h"
#include "percept/core/pose.h"
#include "percept/core/status.h"
#include "percept/maps/scans.h"
#include "percept/optim/pose_graph.h"

namespace percept::maps {

struct ScanGraphOptions {
  // The constraint source. kIcp: our point-to-plane ICP (with the odometry
  // prior). kMls: MLS map matching (Triebel et al.): each scan becomes an MLS
  // map in its sensor frame (z up: a ground vehicle's scans), matched by
  // patch ICP over the vertical, traversable and non-traversable classes (no
  // odometry prior; the odometry only seeds it).
  enum class Matcher { kIcp, kMls };
  Matcher matcher = Matcher::kIcp;
  double mls_cell_size = 0.2;  // metres, kMls
  // Downsampling voxel for matching (metres); 0: 1/100 of the median scan
  // extent (bounding-box diagonal).
  double voxel = 0;
  // ICP correspondence distance (metres); 0: 4 * voxel. A coarse pass at
  // 3x this distance on a 3x voxel precedes the final pass.
  double max_correspondence_distance = 0;
  int max_iterations = 30;       // Gauss-Newton iterations per pass
  int normal_neighbors = 20;
  double min_fitness = 0.3;      // sequential edges
  // Scans without poses (object scans taken all around, a hand-held scanner):
  // every sequential match is also started from a global registration (FPFH
  // + RANSAC, cloud module) and the better of the two fits is kept, so that
  // no initial guess is needed. Without it a match starts from the previous
  // motion (constant velocity), then from standing still.
  bool sequential_global = false;
  // What the scans' input poses are. kOdometry: a motion estimate (prior of
  // the sequential matches, fallback edge when a match fails, start of the
  // graph). kInitialGuess: only the start of the graph (e.g. a rough manual
  // registration of object scans): no prior, no odometry edges.
  enum class PoseRole { kOdometry, kInitialGuess };
  PoseRole pose_role = PoseRole::kOdometry;
  // Odometry prior (used when the scans have poses and pose_role is kOdometry).
  bool odometry_prior = true;
  double odometry_weight = 1.0;
  double odometry_translation_sigma = 0.02;     // fraction of the step length
  double odometry_rotation_sigma_deg_per_m = 1.0;
  double odometry_min_translation_sigma = 0.005;  // metres
  double odometry_min_rotation_sigma_deg = 0.2;
  // Edge information.
  double min_sigma = 0.001;              // metres
  double effective_correspondences = 100;  // > 0
  double max_rmse = 0;                     // metres; 0: max_correspondence_distance / 5
  // Loop closure.
  bool loop_closure = true;
  double loop_radius = 0;         // metres; 0: 10 * the median step length
  int loop_min_separation = 10;   // in scans
  int loop_proximity_candidates = 3;   // per scan: the closest ones within loop_radius
  int loop_descriptor_candidates = 2;  // per scan; 0: proximity only
  double loop_min_fitness = 0.5;
  double loop_max_distance = 0;   // loop ICP correspondence distance; 0: 2x the sequential one
  optim::LoopClosureRobustness robustness = optim::LoopClosureRobustness::kSwitchable;
  double switch_prior_sigma = 0.2;
  double loss_scale = 1.0;
  int threads = 0;
  uint64_t seed = 0;
  std::function<bool()> cancelled;
  // Called with "prepare", "sequential", "loop closure" (one call at a time,
  // from any thread).
  std::function<void(const std::string& phase, size_t done, size_t total)> progress;
  Status Check() const;
};

enum class EdgeKind { kIcp, kOdometry, kLoopClosure };
const char* EdgeKindName(EdgeKind kind);  // "icp", "odometry", "loop_closure"

struct ScanEdgeReport {
  size_t from = 0, to = 0;   // scan indices; measurement from_T_to
  EdgeKind kind = EdgeKind::kIcp;
  std::string source;        // "sequential", "proximity", "descriptor"
  bool accepted = false;     // went into the graph (loop closure: verified)
  bool rejected_by_optimizer = false;  // switched off / down-weighted
  double fitness = 0, rmse = 0;
  int iterations = 0;
  Rigid3 measurement;        // from_T_to found by the match
};

struct ScanGraphResult {
  std::vector<Rigid3> initial_poses;    // odometry, or the chained sequential matches
  std::vector<Rigid3> poses;            // optimised world_from_sensor
  optim::PoseGraph graph;               // vertices = scans (ids 0..n-1), optimised
  optim::PoseGraphSummary summary;
  std::vector<ScanEdgeReport> edges;    // every match tried
  size_t sequential_edges = 0, sequential_failures = 0;
  size_t loop_candidates = 0, loop_verified = 0, loop_rejected = 0;
  size_t components = 1;                // > 1: the graph was disconnected
  double voxel = 0, max_correspondence_distance = 0, loop_radius = 0;
  double matching_time_s = 0, optimisation_time_s = 0, time_s = 0;
  size_t matched_pairs = 0;             // ICP runs (for time per pair)
};

StatusOr<ScanGraphResult> BuildScanGraph(const std::vector<Scan>& scans,
                                         const ScanGraphOptions& options = {});

// Point-to-plane ICP of `source` onto `target` (both in their own frames,
// target with normals), from `init` = target_from_source. With `prior`, the
// relative pose is also pulled toward prior->first with information
// prior->second (g2o order, right perturbation). Exposed for tests and for
// other constraint sources.
struct ScanMatch {
  Rigid3 target_from_source;
  optim::Matrix6d information = optim::Matrix6d::Zero();  // points only, before inflation
  double fitness = 0, rmse = 0;
  size_t correspondences = 0;
  int iterations = 0;
  bool converged = false;
};
struct ScanMatchOptions {
  double max_correspondence_distance = 0.1;
  int max_iterations = 30;
  double min_sigma = 0.001;
  int threads = 1;
};
ScanMatch MatchScans(const PointSet& source, const PointSet& target, const Rigid3& init,
                     const ScanMatchOptions& options,
                     const std::pair<Rigid3, optim::Matrix6d>* prior = nullptr);

// Every scan's points moved to the world with `poses`, merged, then reduced
// by a voxel grid of `voxel` metres (0: no reduction).
StatusOr<PointSet> MergeScans(const std::vector<Scan>& scans, const std::vector<Rigid3>& poses,
                              double voxel);

}  // namespace percept::maps
