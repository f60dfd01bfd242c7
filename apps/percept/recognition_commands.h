// The 2D recognition commands, each a generated pipeline run in a temporary
// workspace (or --workspace), whose results are then copied where the user
// asked:
//   `percept detect-parts`: import_images -> detect_parts_2d; writes
//                           detections.json (and the drawn PNGs);
//   `percept landmarks`:    import_images -> landmarks_2d; writes NAME.pts per
//                           image and summary.json (and the drawn PNGs).
// `percept train-landmarks` and `percept train-parts` train directly (no
// pipeline).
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
  std::string nms = "first";  // first | union: what nms_overlap measures
  double nms_overlap = 0.5;
  bool box_prediction = false;
  std::string workspace;
};

std::string DetectPartsConfigYaml(const DetectPartsArgs& args, std::string* error);
int FinishDetectParts(const DetectPartsArgs& args, const pipeline::RunReport& report);

struct LandmarksArgs {
  std::string model;
  std::string images;
  std::string out;          // folder
  bool visualize = false;
  std::string workspace;
};

std::string LandmarksConfigYaml(const LandmarksArgs& args, std::string* error);
int FinishLandmarks(const LandmarksArgs& args, const pipeline::RunReport& report);

struct TrainLandmarksArgs {
  std::string images;       // NAME.jpg + NAME.pts pairs
  std::string out;          // the model
  std::string config;       // optional YAML of training options
  int threads = 0;
};

// Returns the exit code.
int RunTrainLandmarks(const TrainLandmarksArgs& args);

struct TrainPartsArgs {
  std::string images;       // NAME.jpg + NAME.parts (box and named parts), or NAME.pts (68-point faces)
  std::string negatives;    // images without the object
  std::string out;          // the part model (percept JSON)
  std::string config;       // optional YAML of training options
  int threads = 0;
};

// Returns the exit code.
int RunTrainParts(const TrainPartsArgs& args);

}  // namespace percept::app
