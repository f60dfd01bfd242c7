// Feature maps in planar layout (one plane per feature) for filter responses:
// there a response row is a sum of scaled plane rows, which vectorises
// without horizontal reductions. Private to the module.
#pragma once

#include <memory>
#include <vector>

#include "percept/recognition2d/grid.h"
#include "percept/recognition2d/hog.h"
#include "pool.h"

namespace percept::recognition2d::internal {

struct PlanarFeatures {
  int width = 0;
  int height = 0;
  int dims = kHogDims;
  std::vector<float> planes;  // (d * height + y) * width + x
  const float* row(int d, int y) const {
    return planes.data() + (static_cast<size_t>(d) * height + y) * width;
  }
};

PlanarFeatures ToPlanar(const FeatureMap& map);

// out = correlation of the map with the filter over the valid region.
void Correlate(const PlanarFeatures& map, const FeatureMap& filter, Grid* out);

// The same for a filter of fw x fh cells with map.dims values each,
// ((y * fw) + x) * map.dims + d.
void Correlate(const PlanarFeatures& map, const float* filter, int fw, int fh, Grid* out);

// BuildPyramid into *out, reusing its levels' storage (no fresh memory to
// page in when the sizes repeat).
void BuildPyramidInto(const Image& image, const PyramidOptions& options, FeaturePyramid* out);

// A process-wide pool of pyramids for DetectParts on images: acquire one,
// build into it, release it.
Pool<FeaturePyramid>& PyramidPool();

}  // namespace percept::recognition2d::internal
