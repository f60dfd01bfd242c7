// Model files and detection outputs of 3D recognition.
//
//   LoadModelPoints  a model file -> surface points with normals: meshes
//                    (OBJ, STL, OFF, and PLY with faces) are sampled
//                    uniformly by area with their face normals (enough
//                    points for a spacing of about 1/200 of the diameter);
//                    point clouds (PCD, XYZ, PLY without faces) are read as
//                    they are.
//   ModelFiles       the model files of a folder (sorted), or the one file.
//   DetectionsJson   the contract of detections.json (docs/recognition3d.md).
//   OverlayCloud     the scene in grey with each accepted detection's posed
//                    model in its own colour.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/cloud/io.h"
#include "percept/core/point_set.h"
#include "percept/core/status.h"
#include "percept/recognition3d/recognizer.h"

namespace percept::recognition3d {

StatusOr<PointSet> LoadModelPoints(const std::string& path, cloud::Units units,
                                   std::vector<std::string>* warnings = nullptr);

// Files with a cloud or mesh extension (.ply .pcd .xyz .txt .obj .stl .off),
// sorted; a path that is a file is returned alone. NotFound when none.
StatusOr<std::vector<std::string>> ModelFiles(const std::string& path);

nlohmann::json DetectionsJson(const RecognitionResult& result, const std::vector<Model>& models);

PointSet OverlayCloud(const PointSet& scene, const std::vector<Model>& models,
                      const std::vector<Detection>& detections);

}  // namespace percept::recognition3d
