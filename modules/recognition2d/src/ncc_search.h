// The landmark search's appearance step (private to the module, tested
// directly): the face warped into a canonical canvas as x / y gradients, the
// normalised gradient patch of a point, and the normalised-correlation search
// of a template over a window with its best local maxima.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "percept/recognition2d/shape.h"

namespace percept::recognition2d::internal {

// The face image in the canonical frame: grey, smoothed, as x and y
// gradients. `pose` maps canonical to image coordinates.
struct Canvas {
  cv::Mat gx, gy;  // CV_32F, canvas x canvas
  // Integral images (CV_64F, one larger) of gx + gy and of gx^2 + gy^2: the
  // patch means and energies of the normalised correlation.
  cv::Mat sum, sqsum;
};

Canvas MakeCanvas(const cv::Mat& grey, const Similarity& pose, int size, double sigma);

// The face warped into a size x size canonical canvas (`pose` maps canonical
// to image coordinates), as float, smoothed by a Gaussian of `sigma`
// canvas pixels (none when 0), with its x and y gradients ([-1 0 1]).
void WarpedGradients(const cv::Mat& grey, const Similarity& pose, int size, double sigma, cv::Mat* gx,
                     cv::Mat* gy);

// The zero-mean, unit-norm gradient patch (x then y, side x side each)
// centred at (u, v); false when it leaves the canvas or is flat.
bool Patch(const Canvas& c, int u, int v, int side, float* out);

struct Candidate {
  Eigen::Vector2d pos;  // canvas pixels, sub-pixel
  double ncc = -1;
};

// The normalised correlation of the template (zero mean, unit norm) with the
// patches centred in the window of radius r around (cu, cv), i.e. the dot
// product with Patch(); the k best local maxima, refined by a parabola
// through their neighbours. A window entirely off the canvas gives one
// candidate at its centre with NCC 0.
std::vector<Candidate> Search(const Canvas& c, const std::vector<float>& tmpl, int side, int cu,
                              int cv, int r, int k);

}  // namespace percept::recognition2d::internal
