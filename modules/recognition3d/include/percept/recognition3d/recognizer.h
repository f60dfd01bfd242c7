// Local-feature recognition of rigid models in a scene (the course's "3D
// descriptor recognition"): which models are where, as 6-DoF poses.
//
//   1. The scene: non-finite points dropped, voxel-downsampled (to the
//      model voxel unless scene_voxel says otherwise), normals (kNN, facing
//      the viewpoint); keypoints and descriptors on the scene at the model
//      voxel (the models' density).
//   2. Each model (BuildModel, done once): surface points with normals,
//      keypoints, descriptors, and its diameter.
//      On both, keypoints on flat patches are dropped (DropFlatKeypoints):
//      a plane matches every plane.
//   3. Correspondences: each scene descriptor to its nearest model one.
//   4. Grouping by geometric consistency (as in the course and PCL's
//      GeometricConsistencyGrouping): correspondences, best first, seed
//      clusters; a correspondence joins when for every member j
//      | |m_i - m_j| - |s_i - s_j| | < consensus_size (it may join several
//      clusters; only seeds are used up). Clusters with at least
//      min_cluster_size members are candidates.
//   5. The pose of each cluster: Umeyama (rigid) inside our RANSAC engine at
//      consensus_size (at least min_cluster_size inliers); the fits are
//      ranked by a quick pre-verification on ~256 model points (supported
//      minus seen-through) and the max_hypotheses_per_model best are refined
//      by point-to-plane ICP (the cloud module's) of the scene around them
//      onto the model's surface.
//   6. Verification of each hypothesis against the scene seen from the
//      viewpoint (a spherical range image of the scene): of the posed model
//      points that face the viewpoint, each is `supported` (a scene point at
//      its range within inlier_distance), `occluded` (the scene is nearer),
//      `violating` (the scene is seen beyond it: free space the model
//      claims) or `unseen` (no scene data in that direction). Also the
//      course's nearest-neighbour score: the mean distance from the posed
//      model points to the scene, over those within 3 inlier distances.
//      A hypothesis passes with support >= min_support (supported over
//      supported + violating + unseen) and violation <= max_violation.
//      A hypothesis's score is supported / facing: the fraction of what the
//      posed model shows the sensor that the scene confirms.
//   7. Global verification (after Aldoma et al. 2012, greedily): hypotheses
//      are added, most explained scene points first, while each lowers the
//      cost
//        - (scene points explained) + overlap_weight (points explained twice)
//        + clutter_weight (smooth clutter: scene points within D_model / 8 of
//          an explained point, on its smooth surface -- normals within 30
//          degrees -- and not explained by any selected hypothesis);
//      then any whose removal lowers the cost is removed. (Aldoma optimises
//      the same kind of cost by simulated annealing; greedy is enough for a
//      few dozen hypotheses.)
//
// Lengths are metres. Parameters at 0 are set from the largest model
// diameter D (the fractions are given beside each).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"
#include "percept/recognition3d/descriptors.h"
#include "percept/recognition3d/global.h"
#include "percept/recognition3d/keypoints.h"

namespace percept::recognition3d {

struct ModelOptions {
  // The model surface is voxel-downsampled to this before anything (0:
  // D / 100); its keypoints use a cell of keypoint_radius (0: D / 20, ISS:
  // the salient radius).
  double voxel = 0;
  KeypointMethod keypoints = KeypointMethod::kUniform;
  double keypoint_radius = 0;
  DescriptorType descriptor = DescriptorType::kShot;
  double descriptor_radius = 0;  // 0: D / 5
  // Keypoints on flat patches are dropped (DropFlatKeypoints over half the
  // descriptor radius), on the model and on the scene; 0 keeps them all.
  double min_surface_variation = 0.004;
  int normal_neighbors = 10;     // kNN normals when the model has none
  int threads = 0;
  Status Check() const;
};

struct Model {
  std::string name;
  PointSet surface;            // model frame, with normals, downsampled
  std::vector<int> keypoints;  // into surface
  Descriptors descriptors;
  double diameter = 0;         // largest distance between two surface points (approx.)
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // of the surface, model coordinates
  ModelOptions options;        // with every 0 resolved
  // The global strategy's (BuildModelViews): partial views rendered around
  // the model with `view_options`, and their global descriptors, a column
  // each: one per view for VFH and ESF, one per smooth region for CVFH;
  // view_descriptor_view names each column's view, and the centroids and
  // normals the point (model local coordinates) and normal each column is
  // taken about. Views too small to describe have no column and are
  // flagged invalid.
  std::vector<ModelView> views;
  ViewOptions view_options;
  Eigen::MatrixXf view_descriptors;
  std::vector<int> view_descriptor_view;
  Eigen::Matrix3Xf view_descriptor_centroids, view_descriptor_normals;
  std::vector<char> view_valid;
  GlobalDescriptorType view_descriptor = GlobalDescriptorType::kVfh;
};

// An estimate of a cloud's diameter: the longest distance from the point
// farthest from the centroid to any point (within a factor sqrt(3) of the
// truth, exact for a sphere and a segment).
double CloudDiameter(const PointSet& cloud);

// From a model cloud (normals used when present; else estimated facing away
// from the centroid, as for a closed CAD surface).
StatusOr<Model> BuildModel(const std::string& name, const PointSet& points,
                           const ModelOptions& options);

// Renders `model`'s views (on its surface, at its density) and describes
// each; needed by the global strategy. On failure the model is unchanged.
Status BuildModelViews(Model* model, const ViewOptions& views, GlobalDescriptorType type,
                       int threads = 0);

struct RecognitionOptions {
  // kLocal: keypoints, local descriptors, correspondence grouping (1.-5.
  // above). kGlobal, segmentation first: the scene (at the model voxel) is
  // cut by the TableTop recipe (the dominant plane, then Euclidean clusters
  // above it, of table_distance and cluster_tolerance); each cluster's
  // global descriptor is matched against every model's views (L1), and the
  // global_candidates nearest views per model give poses: the view's
  // rotation turned onto the cluster's line of sight, the roll about it from
  // the principal axes of both in the image plane (both senses; eight rolls
  // when the outline is nearly round), the view's centroid onto the
  // cluster's. ICP and verification (6., 7.) are shared. Models need views
  // (BuildModelViews); the scene needs its viewpoint.
  enum class Strategy { kLocal, kGlobal };
  Strategy strategy = Strategy::kLocal;
  int global_candidates = 8;         // nearest views per model and cluster
  double table_distance = 0;         // 0: 2 model voxels
  double cluster_tolerance = 0;      // 0: 2.5 model voxels
  double scene_voxel = 0;            // 0: the model voxel
  int normal_neighbors = 10;         // scene normals (kNN)
  // The sensor, in scene coordinates (a Kinect or scanner frame: the origin).
  // Scene normals face it and verification simulates its range image. Unset
  // (a scene fused from several views, or of unknown origin): normals point
  // away from the centroid of the scene within D / 2 of them (outward on
  // objects), and verification judges only the model points that lie within
  // D / 10 of scene data, with no free-space test (violating stays 0).
  std::optional<Eigen::Vector3d> viewpoint = Eigen::Vector3d::Zero();
  double scene_keypoint_radius = 0;  // 0: the model's keypoint radius
  MatchOptions matching;             // max_distance 0: no limit (SHOT: 0.9)
  // How correspondences are grouped (4. above): kConsistency, or kHough:
  // votes for the model's centroid in SHOT's local reference frames (Tombari
  // & Di Stefano 2010), in cells of twice consensus_size (the best of 1, 2
  // and 4 on the synthetic bunny scenes); SHOT only.
  enum class Grouping { kConsistency, kHough };
  Grouping grouping = Grouping::kConsistency;
  double consensus_size = 0;         // 0: D / 20
  int min_cluster_size = 5;
  int max_hypotheses_per_model = 40; // best pre-verified first
  bool refine_icp = true;
  int icp_iterations = 30;
  double inlier_distance = 0;        // 0: 2 * the model voxel
  double min_support = 0.3;
  double max_violation = 0.15;
  bool global_verification = true;
  double overlap_weight = 2.0;
  double clutter_weight = 3.0;
  uint64_t seed = 0;
  int threads = 0;
  std::function<bool()> cancelled;  // optional
  Status Check() const;
};

// The verification terms of one hypothesis: counts of posed model points
// (of at most 4000 of the surface, evenly strided), and of scene points.
struct Verification {
  size_t model_points = 0;   // the model's surface points judged
  size_t facing = 0;         // whose normal faces the viewpoint (no viewpoint: near scene data)
  size_t supported = 0;
  size_t occluded = 0;
  size_t violating = 0;
  size_t unseen = 0;
  double support = 0;        // supported / (supported + violating + unseen)
  double violation = 0;      // violating / (supported + violating + unseen)
  double mean_nn_distance = 0;  // metres, course score (lower is better)
  size_t explained = 0;      // scene points within inlier_distance of the posed model
  size_t clutter = 0;        // smooth clutter (see 7. above)
};

struct Detection {
  std::string model;
  int model_index = 0;
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();  // p_scene = pose * p_model
  double score = 0;          // supported / facing, in [0, 1]
  size_t correspondences = 0;  // in its cluster (global: the scene cluster's points)
  size_t ransac_inliers = 0;
  int view = -1;             // global: the model view whose descriptor matched
  double descriptor_distance = 0;  // global: L1 distance of that match
  double icp_fitness = 0;   // of the scene crop around the hypothesis, onto the model
  double icp_rmse = 0;
  Verification verification;
  bool passed = false;       // the per-hypothesis test
  bool accepted = false;     // kept by global verification (or passed, without it)
};

struct RecognitionResult {
  std::vector<Detection> detections;  // accepted ones, best score first
  std::vector<Detection> rejected;    // the other hypotheses
  size_t scene_points = 0;
  size_t scene_keypoints = 0;
  size_t scene_descriptors = 0;       // valid ones
  size_t scene_clusters = 0;          // global strategy: TableTop clusters described
  std::vector<size_t> correspondences;  // per model
  std::vector<std::string> warnings;  // e.g. a scene in other units than the models
  double time_s = 0;
  double time_scene_s = 0;            // normals, keypoints, descriptors of the scene
  double time_match_s = 0;
  double time_hypotheses_s = 0;       // grouping, poses, ICP
  double time_verify_s = 0;
};

StatusOr<RecognitionResult> Recognize(const PointSet& scene, const std::vector<Model>& models,
                                      const RecognitionOptions& options);

// The detection test of the issue, for an estimate against the truth (both
// model -> scene): rotation error < max_rotation_deg and the distance
// between the two posed positions of the model's `centre` (model
// coordinates; its centroid) < max_translation_fraction * diameter. (At the
// model frame's origin instead, a model stored far from its origin, as
// PCL's milk is, 0.75 m, would turn each degree into 13 mm.)
double CentreError(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth,
                   const Eigen::Vector3d& centre);
bool IsCorrectPose(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth, double diameter,
                   const Eigen::Vector3d& centre, double max_rotation_deg = 5.0,
                   double max_translation_fraction = 0.1);

}  // namespace percept::recognition3d
