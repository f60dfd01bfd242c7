// Deformable landmark localisation: a cascade of combined shape models
// (c-CSM). Each level searches a subset of the points:
//   - appearance: normalised correlation of x / y gradient patches (the mean
//     training patch per point) over a window of radius r_i around the
//     current estimate, in a canonical frame (the face warped by the current
//     similarity); the k_i best local maxima are the point's candidates;
//   - an MRF over a tree of the level's points (minimum spanning tree of the
//     training offsets' spread, a star, or a chain) picks one candidate per
//     point by dynamic programming: energy = -lambda * NCC + 1/2 Mahalanobis
//     distance of each edge's offset (mean mu_ij, covariance Sigma_ij);
//   - the global PCA shape model regularises: X = S(Xm + P P^T (S^-1 Y - Xm)).
// Levels go from a few salient points (eye and mouth corners, nose tip) with
// a wide search to all points with a narrow one. r_i, k_i, lambda, mu_ij and
// Sigma_ij are learned per level from the training faces. The search starts
// from a face detector (OpenCV's Haar cascade, from Debian's opencv-data).
// With `method` psm the cascade is one MRF level without the shape model;
// with asm, independent best matches projected onto the shape model.
// Regression stages (supervised descent, Xiong & De la Torre 2013) can follow
// the levels: each maps histograms of gradient orientation around the current
// points linearly to the update of every point; local stages then map each
// point's own histograms to its own update. Method sdm is those stages alone,
// from the face box.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"
#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/image.h"
#include "percept/recognition2d/shape.h"

namespace percept::recognition2d {

enum class LandmarkMethod { kCascade, kPsm, kAsm, kRegression };
const char* LandmarkMethodName(LandmarkMethod m);
StatusOr<LandmarkMethod> ParseLandmarkMethod(const std::string& name);

struct LandmarkLevel {
  std::vector<int> points;  // model point indices searched at this level
  double scale = 1.0;       // canvas pixels per canonical pixel (0.5: a coarse level)
  int patch = 15;           // template side, canvas pixels (odd)
  int iterations = 1;
  bool use_mrf = true;
  bool use_shape = true;
  double lambda = 10.0;                 // NCC weight against the spring energy
  std::vector<int> radius;              // r_i, canvas pixels
  std::vector<int> candidates;          // k_i
  // Per point: 2 * patch^2 weights (x-gradient patch then y), zero mean, unit
  // norm: linear discriminants of true against displaced patches.
  std::vector<std::vector<float>> templates;
  // Tree in level-local indices, parents before children: edges (parent, child).
  std::vector<std::array<int, 2>> edges;
  std::vector<Eigen::Vector2d> offset_mean;      // per edge: child - parent
  std::vector<Eigen::Matrix2d> offset_inv_cov;   // per edge
};

// One supervised-descent stage. Per point, a histogram of gradient
// orientation around its current estimate in the canonical frame: cells x
// cells spatial cells of `cell` canonical pixels, `bins` signed orientations,
// trilinear votes under a Gaussian window, normalised as SIFT (L2, clipped at
// 0.2, L2). In a global stage the update of every point's canonical position
// is linear in the concatenated histograms phi: d = (phi - feature_mean) W +
// bias. In a local stage each point's update is linear in its own histograms
// alone (the local learning of Ren et al., CVPR 2014): far fewer weights per
// point, which generalise better from a few hundred faces.
struct RegressionStage {
  int cells = 3;
  int cell = 10;
  int bins = 8;
  double ridge = 0;               // the ridge chosen on held-out training faces (local: the median)
  bool local = false;
  // Global: (n x cells^2 x bins) x 2n, columns (x0, y0, x1, y1, ...). Local:
  // (cells^2 x bins) x 2n, columns 2i and 2i + 1 applied to point i's block.
  Eigen::MatrixXf weights;
  Eigen::RowVectorXf feature_mean;  // n x cells^2 x bins
  Eigen::RowVectorXf bias;          // 2n
  // Per point, the share of the way from the stage's result to that
  // result's fit by the shape model (FitShape) the point then moves: local
  // stages move each point alone, and the shape model pulls them back
  // together. Learned on the training starts as moved out of fold; empty
  // for none (always, for a global stage).
  Eigen::VectorXf pull;
};

struct LandmarkModel {
  LandmarkMethod method = LandmarkMethod::kCascade;
  ShapeModel shape;
  int canvas = 200;            // canonical frame side in pixels
  double smoothing = 1.0;      // Gaussian sigma before the gradients
  // Initial pose from a face box: mean-shape scale = box_scale * box width /
  // mean-shape size; its centre = box centre + box_offset * box width.
  double box_scale = 1.0;
  Eigen::Vector2d box_offset = Eigen::Vector2d::Zero();
  std::vector<LandmarkLevel> levels;
  std::vector<RegressionStage> regression;  // after the levels
  // With regression stages: the templates of every point (a level kept for
  // its templates), whose mean normalised correlation at the result is the
  // confidence; and start shapes of several head turns (canonical frame).
  // A face that is assumed, not detected, is searched from each start placed
  // by its bounding box, and the most confident result wins.
  LandmarkLevel scoring;
  std::vector<Shape> starts;
  // Training facts reported with the model.
  int trained_faces = 0;
  int skipped_faces = 0;
};

struct TrainingFace {
  std::string image_path;
  Shape shape;  // image coordinates
};

struct LandmarkTrainOptions {
  LandmarkMethod method = LandmarkMethod::kRegression;
  std::vector<int> salient_points = {36, 39, 42, 45, 30, 48, 54};  // first cascade level
  std::string tree = "mst";     // mst, star, chain
  int patch = 15;
  int final_iterations = 3;
  std::vector<double> lambdas = {5, 10, 20, 40, 80, 160};  // tried on the last validation_faces
  int validation_faces = 120;
  std::string face_cascade;     // Haar XML; "" = opencv-data's frontalface_alt2
  int threads = 0;
  // Regression stages after the levels: -1 = 3 for method sdm, none otherwise.
  int regression_stages = -1;
  // Cell side per stage in canonical pixels (regression_grid^2 cells per
  // point); the last repeats for further stages.
  std::vector<int> regression_cells = {16, 12, 10};
  int regression_grid = 3;
  // Local stages after the regression stages (when there are any), one per
  // entry: its cell side in canonical pixels, local_grid^2 cells per point.
  std::vector<int> local_cells = {8, 6};
  int local_grid = 4;
  // After each local stage, every point pulled part of the way to the shape
  // model's fit, the share learned per point (RegressionStage::pull).
  bool shape_pull = true;
  // Training starts per face for the regression: the detector's box, and
  // (perturbations - 1) more drawn from the other faces' start errors.
  int perturbations = 5;
  // Each training start moves to the next stage by the stage fitted without
  // its face (one of regression_folds groups of faces), so that later stages
  // learn from errors as large as unseen faces keep; 1 = by the stage itself.
  int regression_folds = 5;
  bool mirror = true;  // 68-point faces also train mirrored
  std::vector<double> ridges = {0.3, 1, 3, 10};  // shares of the mean feature energy, chosen on held-out faces
};

// Learns every level. Faces whose image cannot be read, or with points
// outside the image, are skipped (counted in skipped_faces, with a warning).
StatusOr<LandmarkModel> TrainLandmarks(const std::vector<TrainingFace>& faces,
                                       const LandmarkTrainOptions& options);

struct LandmarkResult {
  Shape shape;               // image coordinates
  bool face_found = false;   // false: started from the image centre
  Box face;                  // the detector's box (or the assumed one)
  double confidence = 0.0;   // mean NCC of the final points, in [-1, 1]
};

struct LocateOptions {
  std::string face_cascade;  // "" = opencv-data's frontalface_alt2
};

// The landmarks of the most prominent (largest) face in the image.
StatusOr<LandmarkResult> LocateLandmarks(const LandmarkModel& model, const Image& image,
                                         const LocateOptions& options);
// The same from a known face box (skips the detector).
LandmarkResult LocateLandmarksInBox(const LandmarkModel& model, const Image& image,
                                    const Box& face);

// Faces found by OpenCV's Haar cascade, largest first.
StatusOr<std::vector<Box>> DetectFaces(const Image& image, const std::string& cascade_path);
// opencv-data's frontal face cascade, or "" when the package is missing.
std::string DefaultFaceCascade();

// Mean point error over the inter-ocular distance (outer eye corners 36, 45).
double NormalisedMeanError(const Shape& predicted, const Shape& truth);

Status WriteLandmarkModel(const LandmarkModel& model, const std::string& path);
StatusOr<LandmarkModel> ReadLandmarkModel(const std::string& path);

}  // namespace percept::recognition2d
