// filter: cloud -> cloud (non-finite removal, crop box, voxel grid,
// statistical and radius outlier removal, in that order).
// normals: cloud -> cloud with normals (and surface variation in metrics).
#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/filter.h"
#include "percept/cloud/normals.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;


Status RunFilter(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  json steps = json::array();
  auto step = [&](const char* name, size_t before) {
    steps.push_back({{"step", name}, {"in", before}, {"out", points.size()}});
  };
  size_t before = points.size();
  if (p["remove_non_finite"].get<bool>()) {
    points = cloud::RemoveNonFinite(points);
    step("remove_non_finite", before);
  }
  if (p.contains("crop_min") && p["crop_min"].is_array()) {
    before = points.size();
    PERCEPT_ASSIGN_OR_RETURN(points, cloud::CropBox(points, Vec3(p["crop_min"]),
                                                    Vec3(p["crop_max"]), p["crop_invert"]));
    step("crop_box", before);
  }
  if (const double voxel = p["voxel"]; voxel > 0) {
    before = points.size();
    PERCEPT_ASSIGN_OR_RETURN(points, cloud::VoxelDownsample(points, voxel));
    step("voxel", before);
  }
  if (const int64_t k = p["sor_k"]; k > 0) {
    before = points.size();
    PERCEPT_ASSIGN_OR_RETURN(points, cloud::StatisticalOutlierRemoval(
                                         points, static_cast<int>(k), p["sor_std_ratio"],
                                         ctx.threads()));
    step("statistical_outlier_removal", before);
  }
  if (const double r = p["radius"]; r > 0) {
    before = points.size();
    PERCEPT_ASSIGN_OR_RETURN(points, cloud::RadiusOutlierRemoval(
                                         points, r, static_cast<int>(p["radius_min_neighbors"]),
                                         ctx.threads()));
    step("radius_outlier_removal", before);
  }
  if (points.empty()) {
    return FailedPrecondition("filter: no points are left (steps: " + steps.dump() +
                              "); loosen the filters");
  }
  ctx.metrics()["steps"] = steps;
  AddCloudMetrics(points, &ctx.metrics());
  for (const json& s : steps) {
    spdlog::info("filter: {}: {} -> {} points", s["step"].get<std::string>(),
                 s["in"].get<size_t>(), s["out"].get<size_t>());
  }
  return WriteCloudOutput(ctx, points);
}

std::vector<std::pair<std::string, std::string>> ValidateFilter(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  const bool has_min = p.contains("crop_min") && p["crop_min"].is_array();
  const bool has_max = p.contains("crop_max") && p["crop_max"].is_array();
  if (has_min != has_max) {
    errors.emplace_back(has_min ? "crop_min" : "crop_max",
                        "give both crop_min and crop_max, or neither");
  } else if (has_min) {
    for (int d = 0; d < 3; ++d) {
      if (p["crop_min"][d].get<double>() > p["crop_max"][d].get<double>()) {
        errors.emplace_back("crop_min", "must not exceed crop_max on any axis");
        break;
      }
    }
  }
  return errors;
}

Status RunNormals(pipeline::StageContext& ctx) {
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  PERCEPT_ASSIGN_OR_RETURN(const cloud::NormalOptions options, NormalOptionsFromParams(ctx));
  Eigen::VectorXf variation;
  PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&points, options, &variation));
  size_t invalid = 0;
  for (Eigen::Index i = 0; i < points.normals.cols(); ++i) invalid += !points.normals.col(i).allFinite();
  auto& m = ctx.metrics();
  AddCloudMetrics(points, &m);
  m["normals_undefined"] = invalid;
  if (variation.size() > 0) {
    std::vector<float> v(variation.data(), variation.data() + variation.size());
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    m["median_surface_variation"] = v[v.size() / 2];
  }
  spdlog::info("normals: {} points ({} without a defined normal)", points.size(), invalid);
  return WriteCloudOutput(ctx, points);
}

}  // namespace

pipeline::StageDef FilterStage() {
  pipeline::StageDef def;
  def.type = "filter";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Filters a cloud: NaN removal, crop box, voxel grid, outlier removal";
  def.params = {
      ParamSpec::Bool("remove_non_finite", true).Doc("drop points with NaN/Inf coordinates"),
      ParamSpec::DoubleList("crop_min").Items(3, 3).Optional().Doc(
          "crop box minimum corner [x, y, z] (metres, world); needs crop_max"),
      ParamSpec::DoubleList("crop_max").Items(3, 3).Optional().Doc("crop box maximum corner"),
      ParamSpec::Bool("crop_invert", false).Doc("keep the points outside the box instead"),
      ParamSpec::Double("voxel", 0).Range(0, 1e6).Doc(
          "voxel grid edge in metres (centroid per voxel); 0: off"),
      ParamSpec::Int("sor_k", 0).Range(0, 10000).Doc(
          "statistical outlier removal: neighbours per point; 0: off"),
      ParamSpec::Double("sor_std_ratio", 2.0).Range(0, 1e6).Doc(
          "statistical outlier removal: drop points whose mean neighbour distance exceeds "
          "mean + ratio * stddev"),
      ParamSpec::Double("radius", 0).Range(0, 1e6).Doc(
          "radius outlier removal: radius in metres; 0: off"),
      ParamSpec::Int("radius_min_neighbors", 5).Range(0, 100000).Doc(
          "radius outlier removal: fewest neighbours a point must have"),
  };
  def.inputs = {{"cloud", true, "the cloud to filter"}};
  def.outputs = {{"cloud", "the filtered cloud"}};
  def.run = RunFilter;
  def.validate = ValidateFilter;
  return def;
}

pipeline::StageDef NormalsStage() {
  pipeline::StageDef def;
  def.type = "normals";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Estimates surface normals by PCA of local neighbourhoods";
  def.params = {
      ParamSpec::Int("k", 30).Range(3, 10000).Doc(
          "neighbours per point (with radius > 0: the most taken within the radius)"),
      ParamSpec::Double("radius", 0).Range(0, 1e6).Doc(
          "neighbourhood radius in metres; 0: the k nearest"),
      ParamSpec::DoubleList("viewpoint").Items(3, 3).Optional().Doc(
          "normals face this point [x, y, z] (e.g. the scanner); unset: the world origin"),
  };
  def.inputs = {{"cloud", true, "the cloud"}};
  def.outputs = {{"cloud", "the cloud with unit normals"}};
  def.run = RunNormals;
  return def;
}

}  // namespace percept::stages
