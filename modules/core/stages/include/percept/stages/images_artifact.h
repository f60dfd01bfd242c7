// The `images` artifact (images.json): the imported image list with sizes and
// cameras. Written by import_images, read by later stages.
#pragma once

#include <string>
#include <vector>

#include "percept/core/camera.h"
#include "percept/core/status.h"

namespace percept::stages {

struct ImportedImage {
  uint32_t id = 0;
  std::string name;  // file name relative to the image folder (or list entry)
  std::string path;  // absolute
  uint32_t width = 0, height = 0;
  uint32_t camera_id = 0;
};

struct ImportedCamera {
  Camera camera;
  // Where the focal length came from: "config", "exif" or "default" (the
  // prior 1.2 max(w, h)). Only config and exif count as known intrinsics.
  std::string focal_source = "default";
  bool KnownIntrinsics() const { return focal_source != "default"; }
};

struct ImageList {
  std::vector<ImportedCamera> cameras;
  std::vector<ImportedImage> images;
  std::vector<std::pair<std::string, std::string>> skipped;  // path, reason
  const ImportedCamera* FindCamera(uint32_t id) const {
    for (const auto& c : cameras) {
      if (c.camera.id.value() == id) return &c;
    }
    return nullptr;
  }
};

std::string ImageListToJson(const ImageList& list);
StatusOr<ImageList> ReadImageList(const std::string& path);

}  // namespace percept::stages
