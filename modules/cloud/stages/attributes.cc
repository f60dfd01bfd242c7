// attributes: principal curvatures k1 >= k2, Gaussian K = k1 k2 and mean
// H = (k1 + k2) / 2 per point (the cloud module's quadric fit), written as
// extra PLY properties.
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/normals.h"
#include "percept/core/atomic_file.h"
#include "percept/core/ply.h"
#include "percept/core/statistics.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

// The median of the finite values (NaN when there are none).
double FiniteMedian(const Eigen::VectorXf& v, bool absolute) {
  std::vector<double> f;
  f.reserve(static_cast<size_t>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (std::isfinite(v(i))) f.push_back(absolute ? std::abs(v(i)) : v(i));
  }
  return f.empty() ? std::nan("") : Median(std::move(f));
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  PERCEPT_ASSIGN_OR_RETURN(const cloud::NormalOptions options, NormalOptionsFromParams(ctx));
  const bool had_normals = points.HasNormals();
  if (!had_normals) PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&points, options));
  PERCEPT_ASSIGN_OR_RETURN(cloud::Curvatures c, cloud::PrincipalCurvatures(points, options));

  const std::vector<PlyScalarField> extra = {
      {"k1", c.k1},
      {"k2", c.k2},
      {"gaussian_curvature", c.gaussian},
      {"mean_curvature", c.mean},
      {"k1_dir_x", c.direction1.row(0).transpose()},
      {"k1_dir_y", c.direction1.row(1).transpose()},
      {"k1_dir_z", c.direction1.row(2).transpose()}};
  const std::string file = "attributes.ply";
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(
      ctx.output_dir() + "/" + file,
      PointSetToPly(points, !p["ascii"].get<bool>(),
                    {"principal curvatures k1 >= k2 (1/m), K = k1 k2, H = (k1 + k2) / 2, positive "
                     "where the surface bends away from its normal; k1_dir: the direction of k1"},
                    extra)));
  ctx.AddOutput("attributes", file);

  size_t undefined = 0;
  for (Eigen::Index i = 0; i < c.k1.size(); ++i) undefined += !std::isfinite(c.k1(i));
  auto& m = ctx.metrics();
  AddCloudMetrics(points, &m);
  m["normals_estimated"] = !had_normals;
  m["curvature_undefined"] = undefined;
  const double k1 = FiniteMedian(c.k1, false), k2 = FiniteMedian(c.k2, false);
  m["median_k1"] = k1;
  m["median_k2"] = k2;
  m["median_abs_gaussian"] = FiniteMedian(c.gaussian, true);
  m["median_mean"] = FiniteMedian(c.mean, false);
  spdlog::info("attributes: {} points, {} without a defined curvature; median k1 {:.4g}, k2 {:.4g} 1/m",
               points.size(), undefined, k1, k2);
  return WriteCloudOutput(ctx, points);
}

}  // namespace

pipeline::StageDef AttributesStage() {
  pipeline::StageDef def;
  def.type = "attributes";
  def.module = "cloud";
  def.version = 1;
  def.summary =
      "Principal curvatures, Gaussian and mean curvature per point (quadric fit in the tangent frame)";
  def.params = {
      ParamSpec::Int("k", 30).Range(6, 10000).Doc(
          "neighbours per point (with radius > 0: the most taken within the radius)"),
      ParamSpec::Double("radius", 0).Range(0, 1e6).Doc(
          "neighbourhood radius in metres; 0: the k nearest"),
      ParamSpec::DoubleList("viewpoint").Items(3, 3).Optional().Doc(
          "when the cloud has no normals, they are estimated facing this point [x, y, z]; unset: "
          "the world origin"),
      ParamSpec::Bool("ascii", false).Doc("write attributes.ply as ASCII instead of binary"),
  };
  def.inputs = {{"cloud", true, "the cloud (its normals are used when it has them)"}};
  def.outputs = {
      {"attributes", "attributes.ply: the cloud with float properties k1, k2, gaussian_curvature, "
                     "mean_curvature and k1_dir_x/y/z"},
      {"cloud", "the cloud with its normals, for the next stage"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
