// Stage adapters of module features: `features` and `matching`.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterFeaturesStages(pipeline::StageRegistry& registry);

// The `features` artifact: a folder with one binary file per image
// (IMAGE_ID.pfeat, see percept/features/features.h) and index.json.
struct FeatureIndexEntry {
  uint32_t image_id = 0;
  std::string file;  // relative to the folder
  size_t num_keypoints = 0;
};
struct FeatureIndex {
  std::string type;  // sift, rootsift, orb, akaze
  std::vector<FeatureIndexEntry> images;
  std::vector<std::pair<uint32_t, std::string>> failed;  // image id, reason
  const FeatureIndexEntry* Find(uint32_t image_id) const;
};
StatusOr<FeatureIndex> ReadFeatureIndex(const std::string& dir);

}  // namespace percept::stages
