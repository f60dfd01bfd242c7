// A synthetic part-model object for tests: a bright square plate with two
// dark blobs (its parts) on a textured, cluttered background.
#pragma once

#include <algorithm>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "percept/recognition2d/detect.h"

namespace percept::recognition2d::testing {

// A 160 x 160 image; with `object`, the plate at a random place and size
// (56 to 72 px wide, `aspect` times that high; at most 1.9) in `box`, and its
// blobs' centres, at a third and two thirds of its width, in `parts`, each
// moved at random by up to part_jitter / 2 px in x and in y. Without
// `plate`, the blobs are drawn alone (the box is where the plate would be).
inline cv::Mat SyntheticObjectImage(std::mt19937* rng, bool object, Box* box, std::vector<Eigen::Vector2d>* parts,
                                    double aspect = 1.0, double part_jitter = 2.0, bool plate = true) {
  cv::Mat im(160, 160, CV_8UC3);
  // The texture from `rng` too, not OpenCV's global generator: an image
  // does not depend on the tests run before it in the same process.
  cv::RNG texture((*rng)());
  texture.fill(im, cv::RNG::UNIFORM, cv::Scalar::all(40), cv::Scalar::all(170));
  cv::GaussianBlur(im, im, cv::Size(0, 0), 1.5);
  std::uniform_real_distribution<double> u(0, 1);
  for (int k = 0; k < 4; ++k)  // clutter: lines
    cv::line(im, cv::Point(int(160 * u(*rng)), int(160 * u(*rng))), cv::Point(int(160 * u(*rng)), int(160 * u(*rng))),
             cv::Scalar::all(255 * u(*rng)), 2);
  if (!object) return im;
  const double side = 56 + 16 * u(*rng), high = std::min(aspect, 1.9) * side;
  const double x = 10 + (150 - side - 10) * u(*rng), y = 10 + std::max(0.0, 150 - high - 10) * u(*rng);
  *box = {x, y, x + side, y + high};
  if (plate) cv::rectangle(im, cv::Point2d(x, y), cv::Point2d(x + side, y + high), cv::Scalar::all(230), cv::FILLED);
  parts->clear();
  for (double f : {1.0 / 3.0, 2.0 / 3.0}) {
    const Eigen::Vector2d c(x + f * side + part_jitter * (u(*rng) - 0.5), y + 0.45 * high + part_jitter * (u(*rng) - 0.5));
    cv::circle(im, cv::Point2d(c.x(), c.y()), side / 9, cv::Scalar::all(20), cv::FILLED, cv::LINE_AA);
    parts->push_back(c);
  }
  return im;
}

}  // namespace percept::recognition2d::testing
