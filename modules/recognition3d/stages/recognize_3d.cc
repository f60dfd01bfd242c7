// recognize_3d: a scene cloud + model files -> detections.json (model, 4x4
// model -> scene pose, score, inliers, verification terms) and
// scene_detections.ply (the scene in grey, each detection's posed model in
// a colour). The local or global strategy of percept/recognition3d/recognizer.h.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/cloud/filter.h"
#include "percept/cloud/io.h"
#include "percept/core/atomic_file.h"
#include "percept/recognition3d/model_io.h"
#include "percept/recognition3d/recognizer.h"
#include "percept/stages/recognition3d.h"
#include "recognition3d_stages_internal.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  cloud::ReadCloudOptions read;
  read.drop_non_finite = false;
  PERCEPT_ASSIGN_OR_RETURN(PointSet scene, cloud::ReadCloud(ctx.InputPath("cloud"), read));
  PERCEPT_ASSIGN_OR_RETURN(cloud::Units units, cloud::UnitsFromName(p["units"]));
  recognition3d::ModelOptions mo;
  PERCEPT_ASSIGN_OR_RETURN(mo.descriptor,
                           recognition3d::DescriptorTypeFromName(p["descriptor"]));
  PERCEPT_ASSIGN_OR_RETURN(mo.keypoints, recognition3d::KeypointMethodFromName(p["keypoints"]));
  mo.voxel = p["model_voxel"];
  mo.keypoint_radius = p["keypoint_radius"];
  mo.descriptor_radius = p["descriptor_radius"];
  mo.threads = ctx.threads();
  std::vector<recognition3d::Model> models;
  std::vector<std::string> warnings;
  const std::string models_path = p["models"].get<std::string>();
  if (!fs::is_directory(models_path) && recognition3d::IsModelLibrary(models_path)) {
    // A library from `percept train-3d`: its models as they were built; the
    // stage's model parameters must agree with it.
    PERCEPT_ASSIGN_OR_RETURN(models, recognition3d::ReadModelLibrary(models_path));
    for (const auto& m : models) {
      PERCEPT_RETURN_IF_ERROR(recognition3d::CheckLibraryModel(m, mo).WithContext(models_path));
    }
    spdlog::info("recognize_3d: {} models from the library {}", models.size(), models_path);
  } else {
    PERCEPT_ASSIGN_OR_RETURN(std::vector<std::string> files, recognition3d::ModelFiles(models_path));
    PERCEPT_ASSIGN_OR_RETURN(models, recognition3d::BuildModels(files, units, mo, &warnings));
  }
  recognition3d::RecognitionOptions ro;
  if (p["method"] == "global") {
    // Segmentation first: every model's views, from the library when it
    // holds them, else rendered and described here.
    ro.strategy = recognition3d::RecognitionOptions::Strategy::kGlobal;
    ro.global_candidates = static_cast<int>(p["global_candidates"]);
    if (p["orientation"] == "outward") {
      return InvalidArgument(
          "recognize_3d: method global needs the sensor's viewpoint (orientation: viewpoint); "
          "its rendered views are what a sensor sees");
    }
    recognition3d::ViewOptions vo;
    vo.subdivisions = static_cast<int>(p["view_subdivisions"]);
    PERCEPT_ASSIGN_OR_RETURN(const recognition3d::GlobalDescriptorType type,
                             recognition3d::GlobalDescriptorTypeFromName(p["global_descriptor"]));
    for (recognition3d::Model& m : models) {
      PERCEPT_RETURN_IF_ERROR(
          recognition3d::CheckLibraryViews(m, type, vo).WithContext(models_path));
      if (!m.views.empty()) continue;
      PERCEPT_RETURN_IF_ERROR(recognition3d::BuildModelViews(&m, vo, type, ctx.threads()));
    }
  }
  if (p["orientation"] == "outward") {
    ro.viewpoint.reset();
  } else {
    ro.viewpoint = pipeline::Vec3(p["viewpoint"]);
  }
  ro.scene_voxel = p["scene_voxel"];
  ro.scene_keypoint_radius = p["scene_keypoint_radius"];
  ro.consensus_size = p["consensus_size"];
  ro.grouping = p["grouping"] == "hough" ? recognition3d::RecognitionOptions::Grouping::kHough
                                         : recognition3d::RecognitionOptions::Grouping::kConsistency;
  ro.min_cluster_size = static_cast<int>(p["min_cluster_size"]);
  ro.inlier_distance = p["inlier_distance"];
  ro.min_support = p["min_support"];
  ro.max_violation = p["max_violation"];
  ro.refine_icp = p["icp"];
  ro.global_verification = p["global_verification"];
  ro.seed = ctx.seed();
  ro.threads = ctx.threads();
  ro.cancelled = [&ctx] { return ctx.Cancelled(); };
  PERCEPT_ASSIGN_OR_RETURN(recognition3d::RecognitionResult result,
                           recognition3d::Recognize(scene, models, ro));
  for (const std::string& w : warnings) result.warnings.push_back(w);
  for (const std::string& w : result.warnings) spdlog::warn("recognize_3d: {}", w);

  json doc = recognition3d::DetectionsJson(result, models);
  PERCEPT_RETURN_IF_ERROR(
      WriteFileAtomic(ctx.output_dir() + "/detections.json", doc.dump(2) + "\n"));
  ctx.AddOutput("detections", "detections.json");
  if (p["ply"]) {
    const PointSet overlay = recognition3d::OverlayCloud(
        cloud::RemoveNonFinite(scene), models, result.detections);
    PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(ctx.output_dir() + "/scene_detections.ply", overlay));
    ctx.AddOutput("cloud", "scene_detections.ply");
  }
  auto& m = ctx.metrics();
  m["models"] = models.size();
  m["detections"] = result.detections.size();
  m["hypotheses"] = result.detections.size() + result.rejected.size();
  m["scene_points"] = result.scene_points;
  m["scene_keypoints"] = result.scene_keypoints;
  m["scene_clusters"] = result.scene_clusters;
  m["correspondences"] = result.correspondences;
  m["time_s"] = doc["time_s"];
  json found = json::array();
  for (const auto& d : result.detections) found.push_back({{"model", d.model}, {"score", d.score}});
  m["found"] = found;
  spdlog::info("recognize_3d: {} detections of {} hypotheses in {:.2f} s", result.detections.size(),
               result.detections.size() + result.rejected.size(), result.time_s);
  return Status::Ok();
}

pipeline::StageDef Recognize3dStage() {
  pipeline::StageDef def;
  def.type = "recognize_3d";
  def.module = "recognition3d";
  def.version = 3;  // 2: method global; 3: the scene at the model voxel, our SHOT, CVFH
  def.summary =
      "rigid models in a scene cloud: keypoints and local descriptors (or segmentation and "
      "global descriptors against rendered views), ICP poses, hypothesis verification";
  def.params = {
      ParamSpec::Path("models", pipeline::PathKind::kExistingPath).Required().Doc(
          "a model file, a folder of them (meshes .ply .obj .stl .off; clouds .ply .pcd .xyz), "
          "or a model library from `percept train-3d`"),
      ParamSpec::Enum("units", "m", {"m", "cm", "mm"}).Doc("units of the model files"),
      ParamSpec::Enum("descriptor", "shot", {"shot", "fpfh", "spin", "pfh", "3dsc"}).Doc(
          "local descriptor: SHOT (352), FPFH (33), spin images (153), PFH (125) or 3D shape "
          "context (1960)"),
      ParamSpec::Enum("keypoints", "uniform", {"uniform", "iss", "lsp", "harris"}).Doc(
          "keypoints: uniform sampling, intrinsic shape signatures, local surface patches or Harris 3D"),
      ParamSpec::Double("model_voxel", 0).Range(0, 1e3).Doc(
          "model surface voxel in metres; 0: diameter / 100"),
      ParamSpec::Double("keypoint_radius", 0).Range(0, 1e3).Doc(
          "keypoint cell (ISS: salient radius) in metres; 0: diameter / 20"),
      ParamSpec::Double("descriptor_radius", 0).Range(0, 1e3).Doc(
          "descriptor support radius in metres; 0: diameter / 5"),
      ParamSpec::Double("scene_voxel", 0).Range(0, 1e3).Doc(
          "downsample the scene first (metres); 0: to the model voxel; a voxel below the scan's spacing keeps every point"),
      ParamSpec::Double("scene_keypoint_radius", 0).Range(0, 1e3).Doc(
          "scene keypoint cell in metres; 0: the models' keypoint radius"),
      ParamSpec::Enum("orientation", "viewpoint", {"viewpoint", "outward"}).Doc(
          "scene normals face `viewpoint` (one sensor), or point outward (fused scenes)"),
      ParamSpec::DoubleList("viewpoint")
          .Items(3, 3)
          .Default(json::array({0.0, 0.0, 0.0}))
          .Doc("the sensor position in scene coordinates (default: the origin)"),
      ParamSpec::Double("consensus_size", 0).Range(0, 1e3).Doc(
          "geometric consistency tolerance in metres; 0: diameter / 20"),
      ParamSpec::Int("min_cluster_size", 5).Range(3, 1e6).Doc(
          "fewest consistent correspondences for a hypothesis"),
      ParamSpec::Double("inlier_distance", 0).Range(0, 1e3).Doc(
          "verification inlier distance in metres; 0: twice the model voxel"),
      ParamSpec::Double("min_support", 0.3).Range(0, 1).Doc(
          "fewest supported model points among those judged"),
      ParamSpec::Double("max_violation", 0.15).Range(0, 1).Doc(
          "most model points seen through (free-space violations) among those judged"),
      ParamSpec::Bool("icp", true).Doc("refine each hypothesis by point-to-plane ICP"),
      ParamSpec::Bool("global_verification", true).Doc(
          "keep the jointly best subset (explained points against overlap and clutter)"),
      ParamSpec::Bool("ply", true).Doc("write scene_detections.ply"),
      ParamSpec::Enum("method", "local", {"local", "global"}).Doc(
          "local: keypoints and local descriptors; global: segmentation first (table plane, "
          "clusters above it), one global descriptor per cluster against rendered model views"),
      ParamSpec::Enum("global_descriptor", "vfh", {"vfh", "esf", "cvfh"}).Doc(
          "method global: the cluster descriptor, VFH (308 bins), ESF (640) or CVFH (308 per "
          "smooth region)"),
      ParamSpec::Int("view_subdivisions", 1).Range(0, 3).Doc(
          "method global: views on an icosahedron subdivided this often (0: 12, 1: 42, 2: 162)"),
      ParamSpec::Int("global_candidates", 8).Range(1, 100).Doc(
          "method global: nearest views per model and cluster that become hypotheses"),
      ParamSpec::Enum("grouping", "consistency", {"consistency", "hough"}).Doc(
          "method local: geometric consistency, or Hough voting in SHOT's local reference frames "
          "(descriptor shot only)"),
  };
  def.inputs = {{"cloud", true, "the scene (load_cloud / filter)"}};
  def.outputs = {{"detections", "detections.json: models, poses, scores, verification terms"},
                 {"cloud", "scene_detections.ply: the scene with the detected models overlaid"}};
  def.run = Run;
  return def;
}

}  // namespace

Status RegisterRecognition3dStages(pipeline::StageRegistry& registry) {
  for (auto make : {Recognize3dStage, Keypoints3dStage, Descriptors3dStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

}  // namespace percept::stages
