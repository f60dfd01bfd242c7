// Supervised-descent stages of the landmark locator (private to the module):
// orientation-histogram features of every point in the canonical frame, one
// stage's update, and a stage's training by ridge regression.
#pragma once

#include <limits>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "percept/core/status.h"
#include "percept/recognition2d/landmarks.h"

namespace percept::recognition2d::internal {

// The face warped into the canonical frame (`pose` maps canonical to image
// coordinates), smoothed, as gradient magnitude and orientation in bins
// [0, bins) (CV_32F, size x size).
struct OrientationCanvas {
  cv::Mat magnitude, orientation;
};
OrientationCanvas MakeOrientationCanvas(const cv::Mat& grey, const Similarity& pose, int size,
                                        double sigma, int bins);

int PointFeatureSize(const RegressionStage& stage);

// The features of every point of `canonical` (canonical coordinates), one
// PointFeatureSize block per point, into `out`.
void RegressionFeatures(const OrientationCanvas& canvas, const RegressionStage& stage,
                        const Shape& canonical, float* out);

// One stage's update of `shape` (image coordinates).
Shape ApplyRegressionStage(const LandmarkModel& model, const RegressionStage& stage,
                           const cv::Mat& grey, const Shape& shape);

// `shape` with each point moved stage.pull[i] of the way to the shape
// model's fit of it; `shape` itself when the stage has no pull.
Shape PullToShapeModel(const LandmarkModel& model, const RegressionStage& stage, const Shape& shape);

struct RegressionSample {
  const cv::Mat* grey = nullptr;
  const Shape* truth = nullptr;
  int face = 0;  // samples of one face share it: held-out faces are whole
  Shape current;
};

// How a stage learns: the ridge among `ridges`, chosen on the faces numbered
// >= first_validation_face, and folds (LandmarkTrainOptions::regression_folds).
struct RegressionTraining {
  std::vector<double> ridges;
  int first_validation_face = std::numeric_limits<int>::max();  // none held out
  int folds = 1;
};

// Learns `stage` (its cells, cell, bins and local set by the caller) from the
// samples, then moves every sample's current shape by the stage (with folds
// > 1: by the stage fitted without the faces of the sample's fold, face %
// folds).
Status TrainRegressionStage(const LandmarkModel& model, RegressionStage* stage,
                            std::vector<RegressionSample>* samples, const RegressionTraining& training,
                            int threads);

// Learns `stage`'s pull from the samples' current shapes (as the stage moved
// them) and their truths: per point, the least-squares share of the way to
// the shape model's fit, in [0, 1], measured in each truth's canonical
// frame; then pulls every sample's current shape by it. Returns the mean
// point error (canonical pixels) before and after the pull.
std::pair<double, double> LearnShapePull(const LandmarkModel& model, RegressionStage* stage,
                                         std::vector<RegressionSample>* samples, int threads);

}  // namespace percept::recognition2d::internal
