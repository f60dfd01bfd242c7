// bundle_adjustment: reconstruction -> reconstruction, refined by
// percept::optim::BundleAdjust over every image (gauge fixed as the module
// documents).
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "percept/core/colmap_io.h"
#include "percept/optim/bundle_adjustment.h"
#include "percept/stages/optim.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  optim::BundleAdjustmentOptions options;
  options.loss = *optim::LossTypeFromName(p["loss"].get<std::string>());
  options.loss_scale = p["loss_scale"];
  options.refine_focal_length = p["refine_focal_length"];
  options.refine_principal_point = p["refine_principal_point"];
  options.refine_extra_params = p["refine_extra_params"];
  options.refine_extrinsics = p["refine_extrinsics"];
  options.max_iterations = static_cast<int>(p["max_iterations"].get<int64_t>());
  options.function_tolerance = p["function_tolerance"];
  options.solver = *optim::SolverOptionFromName(p["solver"].get<std::string>());
  options.num_threads = ctx.threads();
  options.cancelled = [&ctx] { return ctx.Cancelled(); };
  PERCEPT_RETURN_IF_ERROR(options.Check());

  PERCEPT_ASSIGN_OR_RETURN(
      Reconstruction rec,
      ReadColmapModel(ctx.InputPath("reconstruction"), ColmapFormat::kBinary));
  PERCEPT_ASSIGN_OR_RETURN(
      optim::BundleAdjustmentReport r,
      optim::BundleAdjust(&rec, optim::BundleAdjustmentConfig{}, options));
  if (!r.success)
    return Internal("bundle_adjustment: the solver failed: " + r.termination);
  PERCEPT_RETURN_IF_ERROR(WriteColmapModel(rec, ctx.output_dir() + "/model",
                                           ColmapFormat::kBinary));
  ctx.AddOutput("reconstruction", "model");

  auto& m = ctx.metrics();
  m["images"] = r.num_images;
  m["points"] = r.num_points;
  m["observations"] = r.num_residuals;
  m["skipped_behind_camera"] = r.num_skipped_behind;
  m["initial_cost"] = r.initial_cost;
  m["final_cost"] = r.final_cost;
  m["initial_rms_px"] = r.initial_rms_px;
  m["final_rms_px"] = r.final_rms_px;
  m["iterations"] = r.iterations;
  m["solver"] = r.solver;
  m["threads"] = r.num_threads;
  m["solve_time_s"] = r.time_s;
  m["termination"] = r.termination;
  m["mean_reprojection_error_px"] = rec.MeanReprojectionError();
  spdlog::info(
      "bundle_adjustment: {} images, {} points, {} observations; rms {:.4f} -> "
      "{:.4f} px, "
      "cost {:.6g} -> {:.6g}, {} iterations, {:.2f} s ({}, {} threads)",
      r.num_images, r.num_points, r.num_residuals, r.initial_rms_px,
      r.final_rms_px, r.initial_cost, r.final_cost, r.iterations, r.time_s,
      r.solver, r.num_threads);
  return Status::Ok();
}

pipeline::StageDef BundleAdjustmentStage() {
  pipeline::StageDef def;
  def.type = "bundle_adjustment";
  def.module = "optim";
  def.version = 1;
  def.summary =
      "Refines poses, intrinsics and points by bundle adjustment (Ceres)";
  def.params = {
      ParamSpec::Enum("loss", "trivial",
                      {"trivial", "soft_l1", "huber", "cauchy"})
          .Doc("robust loss on the reprojection error"),
      ParamSpec::Double("loss_scale", 1.0)
          .Range(1e-6, 1e6)
          .Doc("scale of the robust loss in pixels (errors below it count as "
               "squared)"),
      ParamSpec::Bool("refine_focal_length", true)
          .Doc("refine the focal length(s)"),
      ParamSpec::Bool("refine_principal_point", false)
          .Doc("refine the principal point"),
      ParamSpec::Bool("refine_extra_params", true)
          .Doc("refine the distortion coefficients"),
      ParamSpec::Bool("refine_extrinsics", true)
          .Doc("refine the poses (the first image's pose and the scale stay "
               "fixed)"),
      ParamSpec::Int("max_iterations", 100)
          .Range(0, 100000)
          .Doc("Levenberg-Marquardt iteration cap"),
      ParamSpec::Double("function_tolerance", 1e-6)
          .Range(0, 1)
          .Doc("stop when the relative cost decrease falls below this"),
      ParamSpec::Enum(
          "solver", "auto",
          {"auto", "dense_schur", "sparse_schur", "iterative_schur"})
          .Doc("linear solver; auto: dense Schur <= 50 images, sparse <= 1000, "
               "else iterative"),
  };
  def.inputs = {{"reconstruction", true, "the model to refine"}};
  def.outputs = {
      {"reconstruction", "the refined model, as a COLMAP binary folder"}};
  def.run = Run;
  return def;
}

}  // namespace

Status RegisterOptimStages(pipeline::StageRegistry& registry) {
  return registry.Register(BundleAdjustmentStage());
}

}  // namespace percept::stages
