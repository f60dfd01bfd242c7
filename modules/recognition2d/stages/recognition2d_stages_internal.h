// Helpers shared by the recognition2d stage adapters.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "percept/core/atomic_file.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

// The image's name without extension, folders flattened with '_' (one output
// file per image in one folder).
inline std::string FlatStem(const std::string& name) {
  std::string s = std::filesystem::path(name).replace_extension("").string();
  for (char& c : s) if (c == '/') c = '_';
  return s;
}

// Encodes a drawing as PNG and writes it atomically.
inline Status WritePng(const std::string& path, const cv::Mat& image) {
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png)) return IoError(path + ": cannot encode the PNG");
  return WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

pipeline::StageDef DetectParts2dStage();
pipeline::StageDef Landmarks2dStage();

}  // namespace percept::stages
