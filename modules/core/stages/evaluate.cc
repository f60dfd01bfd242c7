// evaluate: a reconstruction's cameras against ground truth (Strecha .camera
// files, a COLMAP model or Middlebury *_par.txt), after a robust similarity
// alignment. Reports camera-centre and rotation errors, the part of the
// rotation errors all cameras share, and the gauge-free relative rotation errors.
#include <filesystem>

#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/colmap_io.h"
#include "percept/geometry/camera_evaluation.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::ParamSpec;

StatusOr<std::string> DetectFormat(const std::string& path) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) {
    if (path.size() >= 8 && path.substr(path.size() - 8) == "_par.txt") return std::string("middlebury");
    return InvalidArgument(path + ": cannot tell the ground-truth format; set format: "
                           "strecha, colmap or middlebury");
  }
  for (const auto& de : fs::directory_iterator(path, ec)) {
    if (de.path().extension() == ".camera") return std::string("strecha");
  }
  if (fs::exists(path + "/cameras.bin") || fs::exists(path + "/cameras.txt")) {
    return std::string("colmap");
  }
  return InvalidArgument(path + ": no .camera files and no COLMAP model here; set format");
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  const std::string gt_path = p["ground_truth"];
  std::string format = p["format"];
  if (format == "auto") {
    PERCEPT_ASSIGN_OR_RETURN(format, DetectFormat(gt_path));
  }
  std::vector<geometry::NamedPose> gt;
  if (format == "strecha") {
    PERCEPT_ASSIGN_OR_RETURN(gt, geometry::ReadStrechaCameras(gt_path));
  } else if (format == "middlebury") {
    PERCEPT_ASSIGN_OR_RETURN(gt, geometry::ReadMiddleburyPar(gt_path));
  } else {
    PERCEPT_ASSIGN_OR_RETURN(Reconstruction gt_rec, ReadColmapModel(gt_path));
    gt = geometry::PosesFromReconstruction(gt_rec);
  }
  PERCEPT_ASSIGN_OR_RETURN(Reconstruction rec,
                           ReadColmapModel(ctx.InputPath("reconstruction"), ColmapFormat::kBinary));
  geometry::CameraEvaluationOptions options;
  options.max_center_error = p["max_center_error"];
  options.seed = ctx.seed();
  PERCEPT_ASSIGN_OR_RETURN(
      geometry::CameraEvaluation ev,
      geometry::EvaluateCameras(geometry::PosesFromReconstruction(rec), gt, options));

  json j;
  j["ground_truth"] = gt_path;
  j["format"] = format;
  j["ground_truth_images"] = ev.num_ground_truth;
  j["estimated_images"] = ev.num_estimated;
  j["matched_images"] = ev.num_matched;
  j["inlier_images"] = ev.num_inliers;
  j["inlier_threshold"] = ev.threshold;
  j["center_error"] = {{"median", ev.center_error.median},
                       {"mean", ev.center_error.mean},
                       {"max", ev.center_error.max}};
  j["rotation_error_deg"] = {{"median", ev.rotation_error.median},
                             {"mean", ev.rotation_error.mean},
                             {"max", ev.rotation_error.max}};
  j["relative_rotation_error_deg"] = {{"median", ev.relative_rotation_error.median},
                                      {"mean", ev.relative_rotation_error.mean},
                                      {"max", ev.relative_rotation_error.max}};
  j["shared_rotation_deg"] = ev.shared_rotation_deg;
  j["alignment_rotation_sigma_deg"] = ev.alignment_rotation_sigma_deg;
  j["alignment_rotation_sigma_axis"] = {ev.alignment_rotation_sigma_axis.x(),
                                        ev.alignment_rotation_sigma_axis.y(),
                                        ev.alignment_rotation_sigma_axis.z()};
  j["scale"] = ev.gt_from_estimated.scale;
  j["missing"] = ev.missing;
  j["images"] = json::array();
  for (const auto& im : ev.images) {
    j["images"].push_back({{"name", im.name},
                           {"center_error", im.center_error},
                           {"center_residual",
                            {im.center_residual.x(), im.center_residual.y(), im.center_residual.z()}},
                           {"rotation_error_deg", im.rotation_error_deg},
                           {"inlier", im.inlier}});
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/evaluation.json", j.dump(2) + "\n"));
  ctx.AddOutput("evaluation", "evaluation.json");
  json m = j;
  m.erase("images");
  ctx.metrics() = m;
  spdlog::info("evaluate: {}/{} images matched, centre error median {:.4g} max {:.4g}, "
               "rotation error median {:.3g} deg (shared by all cameras {:.3g} deg; "
               "relative rotation error median {:.3g} deg; the centre alignment fixes its "
               "rotation to {:.3g} deg, 1 sigma)",
               ev.num_matched, ev.num_ground_truth, ev.center_error.median, ev.center_error.max,
               ev.rotation_error.median, ev.shared_rotation_deg,
               ev.relative_rotation_error.median, ev.alignment_rotation_sigma_deg);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef EvaluateStage() {
  pipeline::StageDef def;
  def.type = "evaluate";
  def.module = "core";
  def.version = 3;  // 2: relative and shared rotation errors; 3: the alignment's rotation sigma
  def.summary = "Compares the cameras to ground truth after a robust similarity alignment";
  def.params = {
      ParamSpec::Path("ground_truth", pipeline::PathKind::kExistingPath)
          .Required()
          .Doc("Strecha .camera folder, COLMAP model folder or Middlebury *_par.txt"),
      ParamSpec::Enum("format", "auto", {"auto", "strecha", "colmap", "middlebury"})
          .Doc("ground-truth format; auto detects it from the path"),
      ParamSpec::Double("max_center_error", 0.0)
          .Min(0)
          .Doc("inlier threshold of the alignment in ground-truth units; 0 = 5% of the scene radius"),
  };
  def.inputs = {{"reconstruction", true, "the model to evaluate"}};
  def.outputs = {{"evaluation", "evaluation.json: per-image and summary errors"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
