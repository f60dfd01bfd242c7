// register: two clouds -> the transform taking the source onto the target
// (4x4, row-major text), the aligned source cloud, and Open3D-style metrics.
// A failed alignment (fitness below min_fitness) fails the stage: no pose is
// written that could be mistaken for a good one.
#include <cmath>

#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/registration.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

double Diagonal(const PointSet& points) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    if (!points.positions.col(i).allFinite()) continue;
    lo = lo.cwiseMin(points.positions.col(i));
    hi = hi.cwiseMax(points.positions.col(i));
  }
  return lo.allFinite() ? (hi - lo).norm() : 0.0;
}

json ResultJson(const cloud::RegistrationResult& r) {
  return {{"method", r.method},       {"success", r.success},
          {"fitness", r.fitness},     {"inlier_rmse", r.inlier_rmse},
          {"correspondences", r.correspondences},
          {"median_nn_distance", r.median_nn_distance},
          {"iterations", r.iterations}, {"converged", r.converged},
          {"time_s", r.time_s}};
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet source, ReadCloudInput(ctx, "source"));
  PERCEPT_ASSIGN_OR_RETURN(PointSet target, ReadCloudInput(ctx, "target"));
  auto& m = ctx.metrics();
  m["source_points"] = source.size();
  m["target_points"] = target.size();

  // Mismatched units: extents differing by about 1000x (mm against m).
  const double ds = Diagonal(source), dt = Diagonal(target);
  if (ds > 0 && dt > 0 && std::max(ds / dt, dt / ds) > 200) {
    spdlog::warn(
        "register: the source spans {:.4g} m and the target {:.4g} m ({:.0f}x apart): are "
        "both in the same units? (load_cloud's `units`)",
        ds, dt, std::max(ds / dt, dt / ds));
    m["units_warning"] = true;
  }

  Eigen::Matrix4d init = Eigen::Matrix4d::Identity();
  const std::string init_mode = p["init"];
  if (init_mode == "file") {
    PERCEPT_ASSIGN_OR_RETURN(init, cloud::ReadTransform(p["init_file"]));
  } else if (init_mode == "global") {
    cloud::GlobalOptions g;
    g.voxel = p["global_voxel"];
    if (g.voxel <= 0) g.voxel = std::max(dt, ds) / 40.0;
    g.max_iterations = static_cast<int>(p["global_iterations"]);
    g.min_fitness = p["min_fitness"];
    g.seed = ctx.seed();
    g.threads = ctx.threads();
    g.cancelled = [&ctx] { return ctx.Cancelled(); };
    PERCEPT_RETURN_IF_ERROR(g.Check());
    PERCEPT_ASSIGN_OR_RETURN(cloud::RegistrationResult gr,
                             cloud::GlobalRegistration(source, target, g));
    m["global"] = ResultJson(gr);
    m["global"]["voxel"] = g.voxel;
    spdlog::info("register: global ({}): fitness {:.3f}, rmse {:.4g} m, {} trials, {:.2f} s",
                 gr.method, gr.fitness, gr.inlier_rmse, gr.iterations, gr.time_s);
    if (!gr.success) {
      return FailedPrecondition("register: global registration failed: " + gr.failure +
                                " (do the clouds overlap? try a larger global_voxel)");
    }
    init = gr.transformation;
  }

  cloud::IcpOptions icp;
  PERCEPT_ASSIGN_OR_RETURN(icp.method, cloud::IcpMethodFromName(p["method"]));
  icp.max_correspondence_distance = p["max_distance"];
  if (icp.max_correspondence_distance <= 0) icp.max_correspondence_distance = dt / 50.0;
  icp.max_iterations = static_cast<int>(p["max_iterations"]);
  icp.relative_fitness = p["relative_change"];
  icp.relative_rmse = p["relative_change"];
  PERCEPT_ASSIGN_OR_RETURN(icp.kernel, cloud::RobustKernelFromName(p["kernel"]));
  icp.kernel_scale = p["kernel_scale"];
  for (const json& v : p.value("voxel_levels", json::array())) {
    icp.voxel_levels.push_back(v.get<double>());
  }
  icp.min_fitness = p["min_fitness"];
  icp.threads = ctx.threads();
  icp.cancelled = [&ctx] { return ctx.Cancelled(); };
  PERCEPT_RETURN_IF_ERROR(icp.Check());
  PERCEPT_ASSIGN_OR_RETURN(cloud::RegistrationResult r, cloud::Icp(source, target, init, icp));
  if (ctx.Cancelled()) return Cancelled("register: interrupted");
  m["icp"] = ResultJson(r);
  m["max_distance"] = icp.max_correspondence_distance;
  m["fitness"] = r.fitness;
  m["inlier_rmse"] = r.inlier_rmse;
  m["median_nn_distance"] = r.median_nn_distance;
  spdlog::info(
      "register: {}: fitness {:.4f}, inlier rmse {:.4g} m, median NN {:.4g} m, {} iterations "
      "({}), {:.3f} s",
      r.method, r.fitness, r.inlier_rmse, r.median_nn_distance, r.iterations,
      r.converged ? "converged" : "iteration cap", r.time_s);
  if (!r.success) {
    return FailedPrecondition("register: alignment failed: " + r.failure +
                              " (do the clouds overlap? is the initial pose close enough? "
                              "try init: global or a larger max_distance)");
  }
  PERCEPT_RETURN_IF_ERROR(cloud::WriteTransform(
      ctx.output_dir() + "/transform.txt", r.transformation,
      "source -> target (p_target = T p_source), row-major; fitness " +
          std::to_string(r.fitness) + ", inlier rmse " + std::to_string(r.inlier_rmse) + " m"));
  ctx.AddOutput("transform", "transform.txt");
  return WriteCloudOutput(ctx, TransformedCloud(source, r.transformation), "aligned.ply");
}

std::vector<std::pair<std::string, std::string>> Validate(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  if (!p["target"].is_string() || p["target"].get<std::string>().empty()) {
    errors.emplace_back("target", "name the entry (its `id:`) whose cloud is the target");
  }
  const bool has_file = p.contains("init_file") && p["init_file"].is_string();
  if (p["init"] == "file" && !has_file) {
    errors.emplace_back("init", "init: file needs init_file (a 4x4 row-major text file)");
  }
  if (p["init"] != "file" && has_file) {
    errors.emplace_back("init_file", "is only read with init: file");
  }
  double last = INFINITY;
  for (const json& v : p.value("voxel_levels", json::array())) {
    const double x = v.get<double>();
    if (x < 0 || x > last) {
      errors.emplace_back("voxel_levels", "expected decreasing sizes >= 0 (0: full resolution)");
      break;
    }
    last = x;
  }
  return errors;
}

}  // namespace

pipeline::StageDef RegisterStage() {
  pipeline::StageDef def;
  def.type = "register";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Aligns a source cloud to a target: global (FPFH + RANSAC) and/or ICP, GICP";
  def.params = {
      ParamSpec::String("source", "").Doc(
          "entry whose cloud is moved; empty: the latest cloud (or `input:`)"),
      ParamSpec::String("target", "").Doc("entry whose cloud stays fixed (required)"),
      ParamSpec::Enum("init", "identity", {"identity", "global", "file"})
          .Doc("initial pose: identity, global registration, or init_file"),
      ParamSpec::Path("init_file", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("4x4 row-major source -> target matrix, with init: file"),
      ParamSpec::Enum("method", "point_to_plane", {"point_to_plane", "point_to_point", "gicp"})
          .Doc("ICP variant (point_to_plane estimates target normals when missing)"),
      ParamSpec::Double("max_distance", 0).Range(0, 1e6).Doc(
          "ICP correspondence distance in metres; 0: the target's bounding-box diagonal / 50"),
      ParamSpec::Int("max_iterations", 50).Range(1, 100000).Doc("ICP iterations per level"),
      ParamSpec::Double("relative_change", 1e-6).Range(0, 1).Doc(
          "ICP stops when fitness and RMSE change by less than this (relative)"),
      ParamSpec::Enum("kernel", "none", {"none", "huber", "tukey"}).Doc("robust ICP kernel"),
      ParamSpec::Double("kernel_scale", 0).Range(0, 1e6).Doc(
          "kernel scale in metres; 0: max_distance / 3"),
      ParamSpec::DoubleList("voxel_levels").Optional().Doc(
          "coarse-to-fine ICP voxel sizes in metres, decreasing (0: full resolution); empty: one "
          "level"),
      ParamSpec::Double("global_voxel", 0).Range(0, 1e6).Doc(
          "voxel for global registration features; 0: the larger bounding-box diagonal / 40"),
      ParamSpec::Int("global_iterations", 100000).Range(1, 1e8).Doc("global RANSAC trials"),
      ParamSpec::Double("min_fitness", 0.1).Range(0, 1).Doc(
          "alignments whose inlier fraction is below this fail"),
  };
  def.inputs = {{"cloud", true, "the source cloud", "source", "source"},
                {"cloud", true, "the target cloud", "target", "target"}};
  def.outputs = {{"transform", "transform.txt: the 4x4 source -> target matrix, row-major"},
                 {"cloud", "aligned.ply: the source moved onto the target"}};
  def.run = Run;
  def.validate = Validate;
  return def;
}

}  // namespace percept::stages
