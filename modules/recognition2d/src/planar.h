// Feature maps in planar layout (one plane per feature) for filter responses:
// there a response row is a sum of scaled plane rows, which vectorises
// without horizontal reductions. Private to the module.
#pragma once

#include <vector>

#include "percept/recognition2d/grid.h"
#include "percept/recognition2d/hog.h"

namespace percept::recognition2d::internal {

struct PlanarFeatures {
  int width = 0;
  int height = 0;
  std::vector<float> planes;  // (d * height + y) * width + x
  const float* row(int d, int y) const {
    return planes.data() + (static_cast<size_t>(d) * height + y) * width;
  }
};

PlanarFeatures ToPlanar(const FeatureMap& map);

// out = correlation of the map with the filter over the valid region.
void Correlate(const PlanarFeatures& map, const FeatureMap& filter, Grid* out);

}  // namespace percept::recognition2d::internal
