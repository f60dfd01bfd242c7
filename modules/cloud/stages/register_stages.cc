#include <cmath>

#include "cloud_stages_internal.h"
#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/stages/cloud.h"

namespace percept::stages {

StatusOr<PointSet> ReadCloudInput(const pipeline::StageContext& ctx, const std::string& slot) {
  cloud::ReadCloudOptions options;
  options.drop_non_finite = false;  // artifacts hold what the producing stage kept
  return cloud::ReadCloud(ctx.InputPath(slot), options);
}

Status WriteCloudOutput(pipeline::StageContext& ctx, const PointSet& points,
                        const std::string& file) {
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(ctx.output_dir() + "/" + file, points));
  ctx.AddOutput("cloud", file);
  return Status::Ok();
}

PointSet TransformedCloud(const PointSet& points, const Eigen::Matrix4d& t) {
  PointSet out = points;
  const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
  // World: y = R (p + o) + t = R p + (R o + t - o) + o, keeping the origin.
  const Eigen::Vector3d shift = r * points.origin + t.topRightCorner<3, 1>() - points.origin;
  out.positions = (r * points.positions).colwise() + shift;
  if (points.HasNormals()) out.normals = r.cast<float>() * points.normals;
  return out;
}

cloud::CloudFormat CloudFormatParam(const std::string& format) {
  return format == "ply"   ? cloud::CloudFormat::kPly
         : format == "pcd" ? cloud::CloudFormat::kPcd
         : format == "xyz" ? cloud::CloudFormat::kXyz
                           : cloud::CloudFormat::kAuto;
}

StatusOr<cloud::NormalOptions> NormalOptionsFromParams(const pipeline::StageContext& ctx) {
  const nlohmann::json& p = ctx.params();
  cloud::NormalOptions options;
  options.k = static_cast<int>(p["k"]);
  options.radius = p["radius"];
  if (p.contains("viewpoint") && p["viewpoint"].is_array()) options.viewpoint = Vec3(p["viewpoint"]);
  options.threads = ctx.threads();
  PERCEPT_RETURN_IF_ERROR(options.Check());
  return options;
}

Status EnsureNormals(PointSet* points, int threads) {
  if (points->HasNormals()) return Status::Ok();
  cloud::NormalOptions options;
  options.k = 20;
  options.threads = threads;
  return cloud::EstimateNormals(points, options);
}

void AddCloudMetrics(const PointSet& points, nlohmann::json* metrics) {
  auto& m = *metrics;
  m["points"] = points.size();
  m["normals"] = points.HasNormals();
  m["colors"] = points.HasColors();
  m["labels"] = points.HasLabels();
  if (points.empty()) return;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    if (!points.positions.col(i).allFinite()) continue;
    lo = lo.cwiseMin(points.positions.col(i));
    hi = hi.cwiseMax(points.positions.col(i));
  }
  if (!lo.allFinite()) return;
  lo += points.origin;
  hi += points.origin;
  m["bbox_min"] = {lo.x(), lo.y(), lo.z()};
  m["bbox_max"] = {hi.x(), hi.y(), hi.z()};
}

Status RegisterCloudStages(pipeline::StageRegistry& registry) {
  for (auto make : {LoadCloudStage, FilterStage, NormalsStage, AttributesStage, RegisterStage,
                    SegmentStage, CompareStage, FitPrimitivesStage, ExportCloudStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

}  // namespace percept::stages
