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
//   Model libraries  built models (surface with normals, keypoints,
//                    descriptors, the options they were built with) in one
//                    versioned binary file, so that `percept train-3d` does
//                    the model work once. Layout (little endian): "PRCPT3DL",
//                    u32 version (kModelLibraryVersion), u32 model count; per
//                    model: name; descriptor type, keypoint method (u32);
//                    voxel, keypoint radius, descriptor radius, minimum
//                    surface variation (f64); normal neighbours (i32);
//                    diameter, centroid xyz, origin xyz (f64); u64 points,
//                    positions (f64 x 3), normals (f32 x 3); u64 keypoints
//                    (i32 each); u32 bins, valid flags (u8), values (f32),
//                    u32 frame rows (9 or 0) and the frames (f32); u32 views
//                    (0: none), and when there are some: the global
//                    descriptor (u32), subdivisions (i32), distance and
//                    pixel (f64); per view its cam_from_model (16 f64,
//                    column major), camera (3 f64), valid flag (u8), u64
//                    visible points (i32 each); u32 bins, u64 descriptor
//                    columns, each column's view (i32), the values, the
//                    centroids and the normals (f32). Readers refuse another version, and name the
//                    byte offset of a truncated or inconsistent record.
#pragma once

#include <cstdint>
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

// BuildModel on each file (named by its stem), with the files' warnings.
// The models share their lengths (recognition describes the scene once for
// all of them): those left at 0 follow the largest diameter of the set
// (voxel D/100, keypoint cell D/20, descriptor radius D/5). A failure names
// the file.
StatusOr<std::vector<Model>> BuildModels(const std::vector<std::string>& files, cloud::Units units,
                                         const ModelOptions& options,
                                         std::vector<std::string>* warnings = nullptr);

// OK when `requested` asks for what the library model was built with: the
// same descriptor and keypoint method, and any length given (non-zero)
// equal to the model's. Otherwise FailedPrecondition saying what differs and
// how to rebuild.
Status CheckLibraryModel(const Model& model, const ModelOptions& requested);

// OK when the library model holds no views (the global strategy renders
// them) or views of `type` rendered with `views.subdivisions`; otherwise
// FailedPrecondition saying how to rebuild.
Status CheckLibraryViews(const Model& model, GlobalDescriptorType type, const ViewOptions& views);

nlohmann::json DetectionsJson(const RecognitionResult& result, const std::vector<Model>& models);

constexpr uint32_t kModelLibraryVersion = 2;  // 2: views

Status WriteModelLibrary(const std::string& path, const std::vector<Model>& models);
StatusOr<std::vector<Model>> ReadModelLibrary(const std::string& path);
// True when the file starts with the library's magic bytes.
bool IsModelLibrary(const std::string& path);

PointSet OverlayCloud(const PointSet& scene, const std::vector<Model>& models,
                      const std::vector<Detection>& detections);

}  // namespace percept::recognition3d
