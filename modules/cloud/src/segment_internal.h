// Private to the segmentation units (segment.cc, em_planes.cc,
// pcl_segmentation.cc).
#pragma once

#include <vector>

#include "percept/core/point_set.h"

namespace percept::cloud::internal {

// The indices among `candidates` (all points when empty) that are in range
// and have finite positions, in the given order.
std::vector<int> FiniteIndices(const PointSet& points, const std::vector<int>& candidates);

}  // namespace percept::cloud::internal
