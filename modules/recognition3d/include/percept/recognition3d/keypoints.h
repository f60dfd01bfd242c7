// 3D keypoints: where on a surface local descriptors are computed.
//
//   uniform  one point per cell of a voxel grid of size `radius`: the point
//            nearest the cell centre (PCL's UniformSampling rule).
//   iss      intrinsic shape signatures (Zhong 2009): the scatter matrix of
//            the neighbours within `radius`, each weighted by the inverse of
//            its own neighbour count; a point is a candidate when its
//            eigenvalues l1 >= l2 >= l3 have l2/l1 < gamma21 and
//            l3/l2 < gamma32 (no repeated axis, so a frame can be fixed);
//            its saliency is l3; candidates that are not the largest l3
//            within `non_max_radius` are suppressed.
//   lsp      local surface patches (Chen & Bhanu 2007): the shape index
//            SI = 1/2 - atan((k1 + k2) / (k1 - k2)) / pi in [0, 1] from the
//            principal curvatures (the cloud module's quadric fits within
//            radius / 2; needs normals); a point is a keypoint when its SI is
//            the largest or smallest within `non_max_radius` and at least
//            (1 + lsp_alpha) or at most (1 - lsp_beta) times the mean there,
//            where the surface bends (curvedness sqrt((k1^2 + k2^2) / 2) of at
//            least 1 / (20 radius)).
//   harris   Harris 3D (PCL's HarrisKeypoint3D): the Harris response of the
//            covariance of the normals within `radius`, above
//            harris_threshold, non-maxima suppressed (needs normals).
//
// Keypoints are indices into the cloud. Repeatability is measured on a
// model/scene pair with a known model->scene pose: a model keypoint is
// repeated when a scene keypoint lies within `epsilon` of its posed
// position; only model keypoints that have a scene point within epsilon
// (that is, are visible in the scene) count.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::recognition3d {

enum class KeypointMethod { kUniform, kIss, kLsp, kHarris };

// "uniform", "iss", "lsp", "harris". InvalidArgument naming the accepted names otherwise.
StatusOr<KeypointMethod> KeypointMethodFromName(const std::string& name);
const char* KeypointMethodName(KeypointMethod method);

struct KeypointOptions {
  KeypointMethod method = KeypointMethod::kUniform;
  // uniform: the cell size; iss, lsp, harris: the salient radius (metres, > 0).
  double radius = 0.01;
  // iss, lsp: non-maximum suppression radius; 0: radius.
  double non_max_radius = 0;
  double gamma21 = 0.975;  // iss: in (0, 1]
  double gamma32 = 0.975;  // iss: in (0, 1]
  int min_neighbors = 5;   // iss, lsp: fewer neighbours within radius: not a keypoint
  double lsp_alpha = 0.35; // lsp: Chen & Bhanu's alpha and beta
  double lsp_beta = 0.35;
  double harris_threshold = 1e-6;  // harris: the smallest response kept
  int threads = 0;         // 0 = all cores
  Status Check() const;
};

// Indices of the keypoints, ascending. Non-finite points are never chosen.
StatusOr<std::vector<int>> DetectKeypoints(const PointSet& cloud, const KeypointOptions& options);

// The surface variation l3 / (l1 + l2 + l3) of the scatter of
// points.col(j), j in `neighbours`, about their mean (scatter eigenvalues,
// l3 the smallest): 0 on a plane, 1/3 for isotropic scatter; 0 with fewer
// than 3 points or no spread.
double SurfaceVariation(const Eigen::Matrix3Xd& points, const std::vector<int>& neighbours);

// The keypoints whose neighbourhood within `radius` is not flat: its
// surface variation l3 / (l1 + l2 + l3) (scatter eigenvalues) is at least
// `min_variation`. A patch of a plane matches every plane, so descriptors
// there only add wrong correspondences (a carton's faces against walls and
// tables). Order is kept.
StatusOr<std::vector<int>> DropFlatKeypoints(const PointSet& cloud, const std::vector<int>& keypoints,
                                             double radius, double min_variation, int threads = 0);

struct Repeatability {
  size_t model_keypoints = 0;  // all of them
  size_t visible = 0;          // with a scene point within epsilon once posed
  size_t repeated = 0;         // of the visible, with a scene keypoint within epsilon
  double rate = 0;             // repeated / visible (0 when none is visible)
};

// scene_from_model maps model points into the scene: p_scene = M p_model.
Repeatability KeypointRepeatability(const PointSet& model, const std::vector<int>& model_keypoints,
                                    const PointSet& scene, const std::vector<int>& scene_keypoints,
                                    const Eigen::Matrix4d& scene_from_model, double epsilon);

}  // namespace percept::recognition3d
