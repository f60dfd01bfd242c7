// Star-cascade inference of part models (Felzenszwalb, Girshick & McAllester,
// "Cascade object detection with deformable part models", CVPR 2010): PCA
// features and filters, parts added one at a time per root hypothesis with
// pruning, lazily evaluated and cached part responses in a window around each
// anchor, PCA scores replaced by full ones stage by stage. Private to the
// module; DetectParts dispatches here.
#pragma once

#include <vector>

#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/hog.h"
#include "percept/recognition2d/part_model.h"
#include "planar.h"

namespace percept::recognition2d::internal {

// One pyramid level projected on the model's PCA basis: interleaved cells
// ((y * width) + x) * dims + d, and planar (for root responses).
struct PcaLevel {
  int width = 0;
  int height = 0;
  int dims = 0;
  std::vector<float> cells;
  PlanarFeatures planar;
};

// Projects `map` (kHogDims per cell) with coeff (kHogDims x dims, row-major).
// Fills the interleaved and/or planar layout.
void ProjectFeatures(const FeatureMap& map, const std::vector<float>& coeff,
                     int dims, bool interleaved, bool planar, PcaLevel* out);

// The detections of the cascade over every component and root level with
// scores above `threshold`, in no particular order and before non-maximum
// suppression; boxes unclipped. Needs model.HasCascade().
std::vector<Detection> DetectCascade(const PartModel& model,
                                     const FeaturePyramid& pyramid,
                                     const DetectOptions& options,
                                     double threshold);

}  // namespace percept::recognition2d::internal
