// The 2D recognition commands, each a generated pipeline run in a temporary
// workspace (or --workspace), whose results are then copied where the user
// asked:
//   `percept detect-parts`: import_images -> detect_parts_2d; writes
//                           detections.json (and the drawn PNGs).
#pragma once

#include <string>

#include "percept/pipeline/runner.h"

namespace percept::app {

struct DetectPartsArgs {
  std::string model;        // percept JSON or OpenCV dpm XML
  std::string images;       // folder (or one image file)
  std::string out;          // detections.json; required
  std::string visualize;    // optional folder for the drawn PNGs
  bool has_threshold = false;
  double threshold = 0;     // with has_threshold: replaces the model's
  int max_detections = 0;
  std::string workspace;
};

std::string DetectPartsConfigYaml(const DetectPartsArgs& args, std::string* error);
int FinishDetectParts(const DetectPartsArgs& args, const pipeline::RunReport& report);

}  // namespace percept::app
