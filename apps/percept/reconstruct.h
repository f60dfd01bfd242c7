// `percept reconstruct`: the whole SfM pipeline with good defaults, as a
// generated config (saved in the workspace as reconstruct.yaml so that the
// run can be repeated or edited with `percept run`).
#pragma once

#include <string>
#include <vector>

namespace percept::app {

struct ReconstructArgs {
  std::string images;        // folder of images
  std::string workspace;     // output folder
  std::string camera_model;  // COLMAP name; empty = SIMPLE_RADIAL (PINHOLE with intrinsics)
  std::vector<double> intrinsics;  // fx, fy, cx, cy; empty = EXIF or the prior
  bool single_camera = false;
  std::string ground_truth;  // optional: evaluate against it
};

// The pipeline: import_images, features, matching, verification, sfm,
// bundle_adjustment, export (and evaluate with ground truth). Paths are
// absolute. Returns "" and sets *error for invalid arguments.
std::string ReconstructConfigYaml(const ReconstructArgs& args, std::string* error);

}  // namespace percept::app
