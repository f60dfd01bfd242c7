// Felzenszwalb's 31-dimensional HOG (Felzenszwalb, Girshick, McAllester,
// Ramanan, TPAMI 2010, section 6), as voc-release computes it, plus the
// all-zero 32nd "truncation" feature that marks cells outside the image in a
// padded pyramid. Our own implementation.
//
// Per cell (sbin x sbin pixels, gradients spread bilinearly over the four
// nearest cells): 18 contrast-sensitive orientation bins, 9 contrast-
// insensitive bins, 4 texture features (the sums over the 18 bins under each of
// the four block normalisations, times 0.2357), and the truncation feature.
// Each bin is normalised by the four 2x2-cell block energies, clipped at 0.2,
// and the four are averaged (times 0.5). The one-cell border, which lacks a
// full block, is dropped: an image of W x H pixels gives
// (round(W / sbin) - 2) x (round(H / sbin) - 2) cells.
#pragma once

#include <vector>

#include "percept/recognition2d/grid.h"
#include "percept/recognition2d/image.h"

namespace percept::recognition2d {

// Feature index layout.
inline constexpr int kHogDims = 32;
inline constexpr int kHogSigned = 0;       // 18 bins, 20 degrees each from +x
inline constexpr int kHogUnsigned = 18;    // 9 bins
inline constexpr int kHogTexture = 27;     // 4 features
inline constexpr int kHogTruncation = 31;  // 1 outside the image, else 0

// A map of cells, each a kHogDims vector; also the layout of a linear filter.
struct FeatureMap {
  int width = 0;   // cells
  int height = 0;  // cells
  std::vector<float> data;  // ((y * width) + x) * kHogDims + d

  FeatureMap() = default;
  FeatureMap(int w, int h) : width(w), height(h), data(static_cast<size_t>(w) * h * kHogDims, 0.f) {}
  bool empty() const { return width <= 0 || height <= 0; }
  const float* cell(int x, int y) const {
    return data.data() + (static_cast<size_t>(y) * width + x) * kHogDims;
  }
  float* cell(int x, int y) { return data.data() + (static_cast<size_t>(y) * width + x) * kHogDims; }
};

// HOG of an image (grey or colour: per pixel the channel with the strongest
// gradient is used). sbin >= 2.
FeatureMap ComputeHog(const Image& image, int sbin);

// The feature map of a horizontally mirrored image, from the map itself:
// cells reversed in x, orientation bins reflected, texture features of the
// left and right blocks swapped.
FeatureMap FlipHog(const FeatureMap& map);

struct PyramidOptions {
  int sbin = 8;
  int interval = 10;   // levels per octave
  bool part_octave = true;  // first `interval` levels at sbin / 2 (twice the resolution)
  // With part_octave: `interval` more levels at sbin / 4 before those
  // (voc-release5's extra octave), so that roots can also sit at sbin / 2.
  bool extra_octave = false;
  int pad_x = 0;       // cells added left and right of every level
  int pad_y = 0;       // cells added above and below
  int min_cells = 5;   // the coarsest level's shorter side is >= min_cells * sbin pixels
  int threads = 1;     // 0 = all cores
};

struct PyramidLevel {
  FeatureMap features;  // padded
  // Pixels of the input image per cell of this level: sbin (or sbin / 2) divided
  // by the image scale factor of the level.
  double cell_pixels = 0.0;
};

struct FeaturePyramid {
  std::vector<PyramidLevel> levels;
  int interval = 0;
  int pad_x = 0;
  int pad_y = 0;
  int image_width = 0;
  int image_height = 0;
  // Image position of the top-left corner of level l's (padded) cell x or y.
  // Unpadded cell u starts at pixel (u + 1) * cell size of the scaled image,
  // because ComputeHog drops the first row and column of cells.
  double ToImageX(size_t l, double x) const { return (x - pad_x + 1) * levels[l].cell_pixels; }
  double ToImageY(size_t l, double y) const { return (y - pad_y + 1) * levels[l].cell_pixels; }
};

// The multiscale pyramid: scale factors 2^(-i / interval); with part_octave,
// levels 0..interval-1 hold sbin / 2 features of the images that levels
// interval..2*interval-1 hold at sbin, so the level `interval` below any root
// level has twice its resolution; with extra_octave too, levels
// 0..interval-1 hold sbin / 4 features and everything else moves up by
// `interval`. Levels stop when the image is smaller than
// min_cells * sbin pixels. Padding cells are zero with the truncation feature 1.
// Images are resized as OpenCV's dpm module does (so that its models score as
// they were meant to): bilinearly from the input for the first octave, each
// further octave by halving the image one octave above, sizes rounded half
// to even.
FeaturePyramid BuildPyramid(const Image& image, const PyramidOptions& options);

// Adds `pad_x` / `pad_y` cells on every side (zero, truncation feature 1).
FeatureMap PadFeatures(const FeatureMap& map, int pad_x, int pad_y);

// Linear filter response (correlation over the valid region): out(y, x) =
// sum over the filter's cells and dims of map(x + i, y + j) . filter(i, j).
// Empty when the filter is larger than the map.
Grid FilterResponse(const FeatureMap& map, const FeatureMap& filter);

}  // namespace percept::recognition2d
