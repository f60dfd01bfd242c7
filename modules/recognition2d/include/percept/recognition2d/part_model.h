// Pictorial structures / deformable part models: a mixture of components, each
// a root filter and parts (HOG filters) held to it, or to each other in a tree,
// by quadratic springs. Scores are maximised:
//   score(root at p0) = bias + level bias + R_0(p0)
//                       + sum_children max_q [ R_c(q) + (messages into c)(q)
//                                              - def_c(anchor_c(p_parent) - q) ]
// with def(t) = ax tx^2 + bx tx + ay ty^2 + by ty and t = anchored position
// minus part position, in cells of the part's level (voc-release's convention).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"
#include "percept/recognition2d/hog.h"

namespace percept::recognition2d {

struct Part {
  std::string name;
  FeatureMap filter;
  int parent = -1;  // index into Component::parts, -1 = the root filter
  // The part's rest position (its top-left cell) relative to the cell of its
  // own level that holds the top-left pixel of its parent's placement. At the
  // same resolution that cell is the parent's top-left cell itself; at twice
  // the resolution it is cell 2 u + 1 for parent cell u (unpadded cells
  // start one cell in: see FeaturePyramid::ToImageX). voc-release's and
  // OpenCV's anchors follow the same convention.
  Eigen::Vector2i anchor = Eigen::Vector2i::Zero();
  // Pyramid levels below the parent's: 0 = same resolution, or the model's
  // `interval` = twice the resolution.
  int level_offset = 0;
  std::array<double, 4> deformation{{0.1, 0.0, 0.1, 0.0}};  // ax, bx, ay, by; ax, ay > 0
  // def(t) = ax tx^2 + bx tx + ay ty^2 + by ty, t = anchored position minus part position.
  double DeformationCost(double tx, double ty) const {
    return deformation[0] * tx * tx + deformation[1] * tx + deformation[2] * ty * ty + deformation[3] * ty;
  }
};

// A filter over PCA-projected features: width x height cells of `dims`
// values, ((y * width) + x) * dims + d.
struct PcaFilter {
  int width = 0;
  int height = 0;
  int dims = 0;
  std::vector<float> data;
  bool empty() const { return width <= 0 || height <= 0 || dims <= 0; }
};

// The star cascade of Felzenszwalb, Girshick & McAllester (CVPR 2010) for one
// component (OpenCV's RootPCAFilters, PartPCAFilters, PrunThreshold and
// PartOrder). Stage s = 1 .. 2 * parts + 1 adds one filter: order[s] is a part
// index, or -1 for the root; stages 1 .. parts use the PCA filters, the later
// ones swap PCA scores for full ones. A hypothesis is dropped before stage s
// when its score is below thresholds[2 s - 1]; within stage s a part
// placement whose deformation score is below thresholds[2 s] minus the score
// so far is not evaluated. Empty when the model carries no cascade.
struct ComponentCascade {
  PcaFilter root;
  std::vector<PcaFilter> parts;   // in Component::parts order
  std::vector<double> thresholds;  // 2 * (2 * parts + 2) values
  std::vector<int> order;          // 2 * parts + 2 entries; order[0] unused
  bool empty() const { return root.empty(); }
};

struct Component {
  std::string name;
  ComponentCascade cascade;  // optional
  FeatureMap root;
  std::vector<Part> parts;  // a parent comes before its children
  double bias = 0.0;
  // Score added by the octave of the root's pyramid level: octave_bias[k]
  // applies to levels [k * interval, (k + 1) * interval), level 0 being the
  // finest (the part octave when there is one); further levels get 0.
  std::vector<double> octave_bias;
  // Optional box prediction (voc-release5's bboxpred): for the box's x1, y1,
  // x2 and y2, 2 * (parts + 1) + 1 coefficients of a linear map from the
  // filters' centres (the root's, then each part's, relative to the root
  // box's centre over its width and height) and a constant, to the corner's
  // shift over the root box's width (x) or height (y). Empty: the root box
  // is the object's box.
  std::array<std::vector<double>, 4> box_regression;
  bool HasBoxRegression() const { return !box_regression[0].empty(); }
};

struct PartModel {
  std::string name;                // the object class ("person", "face")
  int sbin = 8;
  int interval = 10;
  std::vector<Component> components;
  double threshold = 0.0;          // default detection threshold on the score
  // voc-release5's extra octave: the pyramid also holds sbin / 4 features,
  // so roots with parts at twice their resolution can sit at sbin / 2 (objects
  // half the size of the smallest otherwise found). The octave of a root
  // level (level / interval, the octave_bias index) counts that octave too.
  bool extra_octave = false;
  // Optional PCA projection of the HOG features for the cascade: kHogDims x
  // pca_dims, row-major (row = HOG feature). pca_dims == 0: no cascade.
  int pca_dims = 0;
  std::vector<float> pca_coeff;

  // The PCA projection is present, and every component has a consistent
  // cascade over a star of parts (each part's parent is the root).
  bool HasCascade() const;

  // Largest root filter (cells), which sets the pyramid padding.
  Eigen::Vector2i MaxRootSize() const;
  // The largest level offset of any part (the pyramid's part octave).
  int MaxLevelOffset() const;
  // Shapes agree, parents precede children, deformations are convex.
  Status Check() const;
};

// Our model format: JSON ("format": "percept-part-model", "version": 1); a
// filter is {"width", "height", "weights"} with the weights flat in FeatureMap
// order (row, column, feature). The cascade, when present: "pca_dims" and
// "pca_coeff" (flat, row-major) on the model, and per component "cascade":
// {"root": filter, "parts": [filter...], "thresholds", "order"}, the PCA
// filters with "dims". Written atomically. Errors name the file and
// the byte offset (syntax) or the JSON path (content).
Status WritePartModel(const PartModel& model, const std::string& path);
StatusOr<PartModel> ReadPartModel(const std::string& path);

// OpenCV contrib's dpm cascade model (cv::dpm::DPMDetector's FileStorage XML,
// e.g. inriaperson.xml), with its PCA cascade (PCAcoeff, RootPCAFilters,
// PartPCAFilters, PrunThreshold, PartOrder) when the file has it.
StatusOr<PartModel> ReadOpenCvDpmModel(const std::string& path);

// Reads any supported model: our JSON, or OpenCV's XML (by content).
StatusOr<PartModel> ReadAnyPartModel(const std::string& path);

}  // namespace percept::recognition2d
