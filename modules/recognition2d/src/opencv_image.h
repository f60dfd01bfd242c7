// Conversions between Image and cv::Mat (private to the module).
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "percept/recognition2d/image.h"

namespace percept::recognition2d::internal {

// A CV_32FC(channels) header over the image's samples (no copy).
inline cv::Mat AsMat(const Image& image) {
  return cv::Mat(image.height, image.width, CV_32FC(image.channels),
                 const_cast<float*>(image.data.data()));
}

// Copies any 8-bit, 16-bit or float Mat with 1 or 3 channels into an Image on
// the 0..255 scale.
inline Image FromMat(const cv::Mat& mat) {
  Image image;
  image.width = mat.cols;
  image.height = mat.rows;
  image.channels = mat.channels();
  image.data.resize(static_cast<size_t>(mat.total()) * mat.channels());
  cv::Mat dst(mat.rows, mat.cols, CV_32FC(mat.channels()), image.data.data());
  const double scale = mat.depth() == CV_16U ? 1.0 / 257.0 : 1.0;
  mat.convertTo(dst, CV_32F, scale);
  return image;
}

}  // namespace percept::recognition2d::internal
