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

struct ImageList {
  std::vector<Camera> cameras;
  std::vector<ImportedImage> images;
  std::vector<std::pair<std::string, std::string>> skipped;  // path, reason
  std::string camera_source;  // "config" or "prior"
};

std::string ImageListToJson(const ImageList& list);
StatusOr<ImageList> ReadImageList(const std::string& path);

}  // namespace percept::stages
