#include <nlohmann/json.hpp>

#include "percept/core/atomic_file.h"
#include "percept/stages/features.h"
#include "stages_internal.h"

namespace percept::stages {

Status RegisterFeaturesStages(pipeline::StageRegistry& registry) {
  for (auto make : {FeaturesStage, MatchingStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

const FeatureIndexEntry* FeatureIndex::Find(uint32_t image_id) const {
  for (const auto& e : images) {
    if (e.image_id == image_id) return &e;
  }
  return nullptr;
}

StatusOr<FeatureIndex> ReadFeatureIndex(const std::string& dir) {
  const std::string path = dir + "/index.json";
  PERCEPT_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  FeatureIndex index;
  try {
    const auto j = nlohmann::json::parse(text);
    if (j.value("format", "") != "percept-features") {
      return ParseError(path + ": not a percept features index (format field)");
    }
    index.type = j.at("type").get<std::string>();
    for (const auto& e : j.at("images")) {
      index.images.push_back({e.at("image_id").get<uint32_t>(), e.at("file").get<std::string>(),
                              e.at("keypoints").get<size_t>()});
    }
    for (const auto& e : j.value("failed", nlohmann::json::array())) {
      index.failed.emplace_back(e.at("image_id").get<uint32_t>(), e.value("reason", ""));
    }
  } catch (const nlohmann::json::exception& e) {
    return ParseError(path + ": " + e.what());
  }
  return index;
}

}  // namespace percept::stages
