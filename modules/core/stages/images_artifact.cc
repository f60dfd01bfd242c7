#include "percept/stages/images_artifact.h"

#include <nlohmann/json.hpp>

#include "percept/core/atomic_file.h"

namespace percept::stages {

using nlohmann::json;

std::string ImageListToJson(const ImageList& list) {
  json j = {{"format", "percept-images"}, {"version", 1}};
  j["cameras"] = json::array();
  for (const ImportedCamera& ic : list.cameras) {
    const Camera& c = ic.camera;
    j["cameras"].push_back({{"id", c.id.value()},
                            {"model", c.ModelName()},
                            {"width", c.width},
                            {"height", c.height},
                            {"params", c.params},
                            {"focal_source", ic.focal_source}});
  }
  j["images"] = json::array();
  for (const ImportedImage& im : list.images) {
    j["images"].push_back({{"id", im.id},
                           {"name", im.name},
                           {"path", im.path},
                           {"width", im.width},
                           {"height", im.height},
                           {"camera_id", im.camera_id}});
  }
  j["skipped"] = json::array();
  for (const auto& [path, reason] : list.skipped) {
    j["skipped"].push_back({{"path", path}, {"reason", reason}});
  }
  return j.dump(2) + "\n";
}

StatusOr<ImageList> ReadImageList(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  ImageList list;
  try {
    const json j = json::parse(text);
    if (j.value("format", "") != "percept-images") {
      return ParseError(path + ": not a percept images artifact (format field)");
    }
    for (const json& c : j.at("cameras")) {
      Camera cam;
      cam.id = CameraId(c.at("id").get<uint32_t>());
      const auto model = CameraModelFromName(c.at("model").get<std::string>());
      if (!model) return ParseError(path + ": unknown camera model " + c.at("model").dump());
      cam.model = *model;
      cam.width = c.at("width").get<uint64_t>();
      cam.height = c.at("height").get<uint64_t>();
      cam.params = c.at("params").get<std::vector<double>>();
      PERCEPT_RETURN_IF_ERROR(cam.Check().WithContext(path));
      list.cameras.push_back({cam, c.value("focal_source", "default")});
    }
    for (const json& im : j.at("images")) {
      ImportedImage i;
      i.id = im.at("id").get<uint32_t>();
      i.name = im.at("name").get<std::string>();
      i.path = im.at("path").get<std::string>();
      i.width = im.at("width").get<uint32_t>();
      i.height = im.at("height").get<uint32_t>();
      i.camera_id = im.at("camera_id").get<uint32_t>();
      list.images.push_back(i);
    }
    for (const json& s : j.value("skipped", json::array())) {
      list.skipped.emplace_back(s.value("path", ""), s.value("reason", ""));
    }
  } catch (const json::exception& e) {
    return ParseError(path + ": " + e.what());
  }
  return list;
}

}  // namespace percept::stages
