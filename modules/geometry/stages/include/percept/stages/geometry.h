// Stage adapters of module geometry: `verification`, and the
// `two_view_geometries` artifact it writes (read by the mapper).
#pragma once

#include <string>
#include <vector>

#include "percept/core/status.h"
#include "percept/geometry/two_view.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterGeometryStages(pipeline::StageRegistry& registry);

struct VerifiedPair {
  uint32_t image1 = 0, image2 = 0;
  uint32_t num_matches = 0;          // putative matches tried
  geometry::TwoViewGeometry geometry;  // inliers index the pair's match list
};

// two_view_geometries.bin: magic "PTVG\0\0", uint32 version, uint64 count,
// then per pair the ids, config, E, F, H, pose, ratios, inliers and reason.
Status WriteTwoViewGeometries(const std::vector<VerifiedPair>& pairs, const std::string& path);
StatusOr<std::vector<VerifiedPair>> ReadTwoViewGeometries(const std::string& path);

}  // namespace percept::stages
