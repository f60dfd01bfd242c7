// A float image for recognition: samples on the 0..255 scale whatever the
// file's depth (16-bit samples are divided by 257), row-major, channels
// interleaved (1 grey or 3 colour, in the file's BGR order; alpha dropped).
#pragma once

#include <string>
#include <vector>

#include "percept/core/status.h"

namespace percept::recognition2d {

struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<float> data;  // (y * width + x) * channels + c

  bool empty() const { return width == 0 || height == 0; }
  float at(int x, int y, int c) const {
    return data[(static_cast<size_t>(y) * width + x) * channels + c];
  }
  float& at(int x, int y, int c) {
    return data[(static_cast<size_t>(y) * width + x) * channels + c];
  }
};

// Decodes an image file (JPEG, PNG, TIFF, ... as OpenCV reads them; 8- or
// 16-bit, grey or colour). Errors name the file and what was expected.
StatusOr<Image> ReadImage(const std::string& path);

// Resizes to (width, height) with area averaging when shrinking and bilinear
// interpolation when enlarging.
Image ResizeImage(const Image& image, int width, int height);

// Converts to one grey channel (OpenCV's luminance weights).
Image ToGrey(const Image& image);

}  // namespace percept::recognition2d
