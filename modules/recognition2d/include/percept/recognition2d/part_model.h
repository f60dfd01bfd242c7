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
};

struct Component {
  std::string name;
  FeatureMap root;
  std::vector<Part> parts;  // a parent comes before its children
  double bias = 0.0;
  // Score added by the octave of the root's pyramid level: octave_bias[k]
  // applies to levels [k * interval, (k + 1) * interval), level 0 being the
  // finest (the part octave when there is one); further levels get 0.
  std::vector<double> octave_bias;
};

struct PartModel {
  std::string name;                // the object class ("person", "face")
  int sbin = 8;
  int interval = 10;
  std::vector<Component> components;
  double threshold = 0.0;          // default detection threshold on the score

  // Largest root filter (cells), which sets the pyramid padding.
  Eigen::Vector2i MaxRootSize() const;
  // The largest level offset of any part (the pyramid's part octave).
  int MaxLevelOffset() const;
  // Shapes agree, parents precede children, deformations are convex.
  Status Check() const;
};

// Our model format: JSON ("format": "percept-part-model", "version": 1); a
// filter is {"width", "height", "weights"} with the weights flat in FeatureMap
// order (row, column, feature). Written atomically. Errors name the file and
// the byte offset (syntax) or the JSON path (content).
Status WritePartModel(const PartModel& model, const std::string& path);
StatusOr<PartModel> ReadPartModel(const std::string& path);

// OpenCV contrib's dpm cascade model (cv::dpm::DPMDetector's FileStorage XML,
// e.g. inriaperson.xml). The PCA cascade filters and pruning thresholds are not
// needed for exact inference and are not kept.
StatusOr<PartModel> ReadOpenCvDpmModel(const std::string& path);

// Reads any supported model: our JSON, or OpenCV's XML (by content).
StatusOr<PartModel> ReadAnyPartModel(const std::string& path);

}  // namespace percept::recognition2d
