// fit_primitives: cloud -> primitives.json: a plane (closed form), a
// biquadratic height field (least squares), or a sphere / cylinder (RANSAC,
// refined on the inliers), with residuals. Parameters are in world
// coordinates (metres).
#include <cmath>

#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/primitives.h"
#include "percept/cloud/segment.h"
#include "percept/core/atomic_file.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  const std::string shape = p["shape"];
  const Eigen::Vector3d o = points.origin;
  cloud::PrimitiveRansacOptions ro;
  ro.distance = p["distance"];
  ro.max_iterations = static_cast<int>(p["max_iterations"]);
  ro.seed = ctx.seed();
  json out = {{"shape", shape}, {"points", points.size()}};
  if (shape == "plane") {
    double rms = 0;
    PERCEPT_ASSIGN_OR_RETURN(cloud::Plane plane, cloud::FitPlane(points.positions, {}, &rms));
    out["normal"] = Vec(plane.normal);
    out["d"] = plane.d - plane.normal.dot(o);  // n . p_world + d = 0
    out["rms_m"] = rms;
    out["inliers"] = points.size();
  } else if (shape == "biquadratic") {
    PERCEPT_ASSIGN_OR_RETURN(cloud::Biquadratic q, cloud::FitBiquadratic(points.positions));
    // Local coordinates: z - oz = f(x - ox, y - oy); reported with the origin.
    out["coefficients"] = {q.a(0), q.a(1), q.a(2), q.a(3), q.a(4), q.a(5)};
    out["frame_origin"] = Vec(o);
    out["equation"] =
        "z - oz = a1 + a2 (x-ox) + a3 (y-oy) + a4 (x-ox)^2 + a5 (x-ox)(y-oy) + a6 (y-oy)^2";
    out["rms_m"] = q.rms;
    out["inliers"] = points.size();
  } else if (shape == "sphere") {
    PERCEPT_ASSIGN_OR_RETURN(auto fit, cloud::RansacSphere(points, ro));
    out["center"] = Vec(fit.shape.center + o);
    out["radius_m"] = fit.shape.radius;
    out["rms_m"] = fit.rms;
    out["inliers"] = fit.inliers.size();
    out["trials"] = fit.trials;
  } else {
    PERCEPT_RETURN_IF_ERROR(EnsureNormals(&points, ctx.threads()));
    PERCEPT_ASSIGN_OR_RETURN(auto fit, cloud::RansacCylinder(points, ro));
    out["axis_point"] = Vec(fit.shape.point + o);
    out["axis"] = Vec(fit.shape.axis);
    out["radius_m"] = fit.shape.radius;
    out["rms_m"] = fit.rms;
    out["inliers"] = fit.inliers.size();
    out["trials"] = fit.trials;
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/primitives.json", out.dump(2) + "\n"));
  ctx.AddOutput("primitives", "primitives.json");
  ctx.metrics() = out;
  spdlog::info("fit_primitives: {} over {} points, rms {:.4g} m, {} inliers", shape,
               points.size(), out["rms_m"].get<double>(), out["inliers"].get<size_t>());
  return Status::Ok();
}

}  // namespace

pipeline::StageDef FitPrimitivesStage() {
  pipeline::StageDef def;
  def.type = "fit_primitives";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Fits a plane, biquadratic surface, sphere or cylinder to a cloud, with residuals";
  def.params = {
      ParamSpec::Enum("shape", "plane", {"plane", "biquadratic", "sphere", "cylinder"})
          .Doc("plane and biquadratic: least squares over all points; sphere and cylinder: RANSAC "
               "(the cylinder uses normals, estimated when absent)"),
      ParamSpec::Double("distance", 0.005).Range(1e-9, 1e6).Doc(
          "sphere/cylinder: RANSAC inlier distance to the surface in metres"),
      ParamSpec::Int("max_iterations", 2000).Range(1, 1e8).Doc("sphere/cylinder: RANSAC trials"),
  };
  def.inputs = {{"cloud", true, "the points to fit (e.g. one segment)"}};
  def.outputs = {{"primitives", "primitives.json: the shape's parameters and residuals"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
