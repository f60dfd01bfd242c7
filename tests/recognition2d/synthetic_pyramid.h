// Random feature maps and hand-made pyramids for the part-model tests.
#pragma once

#include <random>
#include <vector>

#include "percept/recognition2d/hog.h"

namespace percept::recognition2d::testing {

inline FeatureMap RandomMap(int w, int h, std::mt19937* rng, float sigma = 1.f) {
  FeatureMap m(w, h);
  std::normal_distribution<float> n(0.f, sigma);
  for (float& v : m.data) v = n(*rng);
  return m;
}

struct LevelSize {
  int width, height;
  double cell_pixels;
};

// A pyramid of random levels (interval 1: each level half the resolution of
// the one before), padded by `pad` cells, over a 1000 x 1000 image.
inline FeaturePyramid SyntheticPyramid(std::mt19937* rng, int pad, const std::vector<LevelSize>& sizes) {
  FeaturePyramid p;
  p.interval = 1;
  p.pad_x = pad;
  p.pad_y = pad;
  p.image_width = 1000;
  p.image_height = 1000;
  for (const LevelSize& s : sizes) {
    PyramidLevel l;
    l.features = RandomMap(s.width, s.height, rng);
    l.cell_pixels = s.cell_pixels;
    p.levels.push_back(std::move(l));
  }
  return p;
}

}  // namespace percept::recognition2d::testing
