// `percept recognize`: a generated pipeline, load_cloud (the scene) ->
// recognize_3d, run in a temporary workspace (or --workspace); detections.json
// and scene_detections.ply are copied into --out and a summary is printed.
#pragma once

#include <string>

#include "percept/pipeline/runner.h"

namespace percept::app {

struct RecognizeArgs {
  std::string scene;                  // scene cloud file
  std::string models;                 // model file or folder
  std::string out;                    // folder; required
  std::string method = "local";       // local or global (segmentation first)
  std::string global_descriptor = "vfh";  // global: vfh, esf or cvfh
  int view_subdivisions = 1;              // global: views on a subdivided icosahedron
  std::string grouping = "consistency";   // local: consistency or hough (SHOT)
  std::string keypoints = "uniform";  // uniform, iss
  std::string descriptor = "shot";    // shot, fpfh, spin
  std::string units = "m";            // of the model files
  std::string scene_units = "m";
  std::string viewpoint = "0,0,0";    // x,y,z, or "outward" for fused scenes
  double keypoint_radius = 0;         // metres; 0: the stage default (diameter / 20)
  double scene_keypoint_radius = 0;   // 0: keypoint_radius
  double descriptor_radius = 0;       // 0: diameter / 5
  std::string workspace;
};

struct Train3dArgs {
  std::string models;                 // model file or folder
  std::string out;                    // library file
  std::string units = "m";
  std::string keypoints = "uniform";
  std::string descriptor = "shot";
  double keypoint_radius = 0;
  double descriptor_radius = 0;
  std::string global_descriptor = "vfh";  // views for --method global; "none": no views
  int view_subdivisions = 1;
  int threads = 0;
};

// `percept train-3d --models DIR --out LIB`: builds every model once (surface,
// keypoints, descriptors, and unless --global-descriptor none the rendered
// views with their global descriptors) and writes the versioned library that `percept
// recognize --models LIB` reads. Exit 2 for usage errors, 1 for a model that
// cannot be built or an unwritable output; a model whose views cannot be
// described is stored without views, with a warning.
int RunTrain3d(const Train3dArgs& args);

std::string RecognizeConfigYaml(const RecognizeArgs& args, std::string* error);
int FinishRecognize(const RecognizeArgs& args, const pipeline::RunReport& report);

}  // namespace percept::app
