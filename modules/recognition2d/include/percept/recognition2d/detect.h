// MAP inference of part models over a feature pyramid: filter responses,
// generalized distance transforms passed up the tree (O(parts x locations)),
// thresholding, back-tracking of part placements, non-maximum suppression.
#pragma once

#include <algorithm>
#include <vector>

#include <Eigen/Core>

#include "percept/recognition2d/hog.h"
#include "percept/recognition2d/image.h"
#include "percept/recognition2d/part_model.h"

namespace percept::recognition2d {

// A box in image pixels: [x1, x2) x [y1, y2).
struct Box {
  double x1 = 0, y1 = 0, x2 = 0, y2 = 0;
  double width() const { return x2 - x1; }
  double height() const { return y2 - y1; }
  double area() const { return std::max(0.0, width()) * std::max(0.0, height()); }
};
// The image box of a w x h-cell filter placed with its top-left at cell
// (x, y) of pyramid level `level` (FeaturePyramid::ToImageX's geometry).
Box PyramidCellBox(const FeaturePyramid& pyramid, int level, int x, int y, int w, int h);
// The rest position of `part` (its top-left cell at its own level) when its
// parent is placed at cell (px, py): see Part::anchor.
Eigen::Vector2i PartAnchor(const Part& part, int px, int py, int pad_x, int pad_y);
// Intersection over union.
double IoU(const Box& a, const Box& b);
// Intersection over the area of `a` (voc-release's NMS overlap).
double OverlapOverFirst(const Box& a, const Box& b);

struct PartPlacement {
  Box box;
  double score = 0.0;  // filter response + messages - deformation
};

struct Detection {
  Box box;
  double score = 0.0;
  int component = 0;
  int level = 0;
  std::vector<PartPlacement> parts;  // in Component::parts order
};

enum class Inference {
  kExact,    // every filter response over the pyramid, unbounded distance transforms
  kCascade,  // the star cascade (needs PartModel::HasCascade(); else exact)
  kAuto,     // the cascade when the model carries one, else exact
};

struct DetectOptions {
  Inference inference = Inference::kAuto;
  // Cascade only: a part moves at most this many cells from its anchor in x
  // and in y (OpenCV's 4), and the model's pruning thresholds apply unless
  // cascade_prune is false.
  int cascade_window = 4;
  bool cascade_prune = true;
  double threshold = 0.0;     // keep scores above this (use the model's by default)
  bool use_model_threshold = true;
  // A detection is suppressed when its overlap with a better one exceeds
  // nms_overlap: intersection over the weaker box's area (voc-release), or
  // over the union with nms_over_union. nms_overlap >= 1 disables NMS.
  double nms_overlap = 0.5;
  bool nms_over_union = false;
  int max_detections = 0;     // 0 = all
  bool clip_to_image = true;
  // With a component's box regression (voc-release5's bboxpred), report the
  // predicted box instead of the root's (before non-maximum suppression).
  bool box_prediction = false;
  int threads = 1;            // 0 = all cores
};

// Every detection of the model's components in the image, best first. With
// the cascade (Felzenszwalb, Girshick & McAllester, CVPR 2010) a root placement
// is scored with PCA filters part by part, dropped as soon as its score falls
// below the model's pruning threshold for that stage, and the survivors'
// PCA scores are replaced by full ones; parts move within a window of the
// anchor. Without pruning and when every part's best placement lies in the
// window, its scores equal exact inference's. With exact inference a part
// is placed anywhere on its level's (padded) feature map; a root whose part
// anchors fall off that map is not scored (only roots mostly outside the image
// are affected: the pyramid is padded by the largest root filter). The
// pyramid's memory (and the cascade's buffers) are kept in a small
// process-wide pool between calls, so repeated detections on images of one
// size do not page in fresh memory; calls may run concurrently.
std::vector<Detection> DetectParts(const PartModel& model, const Image& image,
                                   const DetectOptions& options);
// The same on a pyramid built for the model (BuildPyramidFor).
std::vector<Detection> DetectParts(const PartModel& model, const FeaturePyramid& pyramid,
                                   const DetectOptions& options);
// The pyramid a model needs: its sbin and interval, the part octave if any
// part sits below its parent, padding from the largest root filter.
FeaturePyramid BuildPyramidFor(const PartModel& model, const Image& image, int threads);

// The object box a component's box regression predicts from a detection's
// root box (det.box) and part boxes; det.box when it has none.
Box PredictedBox(const Component& component, const Detection& det);

// Greedy non-maximum suppression of detections sorted best first.
std::vector<Detection> NonMaximumSuppression(std::vector<Detection> detections,
                                             double overlap, bool over_union);

}  // namespace percept::recognition2d
