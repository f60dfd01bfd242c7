// load_cloud: a point-cloud file (PLY, PCD, XYZ/TXT), a mesh sampled into
// points (PLY, OBJ, STL, OFF), or the points of a reconstruction -> `cloud`.
#include <filesystem>

#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/io.h"
#include "percept/core/colmap_io.h"
#include "percept/core/strings.h"

namespace percept::stages {
namespace {

using pipeline::ParamSpec;

bool IsMeshExtension(const std::string& path) {
  const std::string ext = ToLower(std::filesystem::path(path).extension().string());
  return ext == ".obj" || ext == ".stl" || ext == ".off";
}

StatusOr<PointSet> FromReconstruction(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(Reconstruction rec, ReadColmapModel(path, ColmapFormat::kBinary));
  PointSet points;
  points.positions.resize(3, static_cast<Eigen::Index>(rec.points3D().size()));
  points.colors.resize(3, points.positions.cols());
  Eigen::Index i = 0;
  for (const Point3D& p : rec.points3D()) {
    points.positions.col(i) = p.xyz;
    points.colors.col(i) << p.color[0], p.color[1], p.color[2];
    ++i;
  }
  return points;
}

Status Run(pipeline::StageContext& ctx) {
  const auto& p = ctx.params();
  const std::string path =
      p.contains("path") && p["path"].is_string() ? p["path"].get<std::string>() : "";
  PERCEPT_ASSIGN_OR_RETURN(cloud::Units units, cloud::UnitsFromName(p["units"]));
  const std::string as = p["as"];
  PointSet points;
  auto& m = ctx.metrics();
  if (path.empty()) {
    if (ctx.Input("reconstruction") == nullptr) {
      return InvalidArgument(
          "load_cloud: give `path`, or run after a stage that makes a reconstruction");
    }
    PERCEPT_ASSIGN_OR_RETURN(points, FromReconstruction(ctx.InputPath("reconstruction")));
    m["source"] = "reconstruction";
  } else if (as == "mesh" || (as == "auto" && IsMeshExtension(path))) {
    PERCEPT_ASSIGN_OR_RETURN(cloud::Mesh mesh, cloud::ReadMesh(path, units));
    const int64_t n = p["mesh_points"];
    points = cloud::SampleMesh(mesh, static_cast<size_t>(n), ctx.seed());
    m["source"] = "mesh";
    m["triangles"] = mesh.triangles.cols();
    m["mesh_area_m2"] = mesh.Area();
  } else {
    cloud::ReadCloudOptions options;
    options.units = units;
    options.drop_non_finite = !p["keep_non_finite"].get<bool>();
    options.format = CloudFormatParam(p["format"]);
    cloud::CloudFileInfo info;
    PERCEPT_ASSIGN_OR_RETURN(points, cloud::ReadCloud(path, options, &info));
    m["source"] = "file";
    m["format"] = info.format;
    m["fields"] = info.fields;
    m["points_in_file"] = info.points_in_file;
    m["non_finite_dropped"] = info.non_finite_dropped;
    if (info.non_finite_dropped > 0) {
      spdlog::info("load_cloud: dropped {} of {} points with NaN/Inf coordinates in {}",
                   info.non_finite_dropped, info.points_in_file, path);
    }
  }
  if (points.empty()) {
    return FailedPrecondition("load_cloud: " + (path.empty() ? std::string("the reconstruction")
                                                              : path) +
                              " has no points");
  }
  AddCloudMetrics(points, &m);
  if (points.origin != Eigen::Vector3d::Zero()) {
    m["local_origin"] = {points.origin.x(), points.origin.y(), points.origin.z()};
  }
  spdlog::info("load_cloud: {} points from {}", points.size(),
               path.empty() ? std::string("the reconstruction") : path);
  return WriteCloudOutput(ctx, points);
}

}  // namespace

pipeline::StageDef LoadCloudStage() {
  pipeline::StageDef def;
  def.type = "load_cloud";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Loads a point cloud (PLY, PCD, XYZ), samples a mesh, or takes a model's points";
  def.params = {
      ParamSpec::Path("path", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("cloud or mesh file; unset: the points of the latest reconstruction"),
      ParamSpec::Enum("format", "auto", {"auto", "ply", "pcd", "xyz"})
          .Doc("cloud file format; auto: by extension (.xyz/.txt/.pts/.csv are xyz)"),
      ParamSpec::Enum("as", "auto", {"auto", "cloud", "mesh"})
          .Doc("read the file as a cloud or as a mesh to sample; auto: .obj/.stl/.off are "
               "meshes"),
      ParamSpec::Enum("units", "m", {"m", "cm", "mm"})
          .Doc("units of the file's coordinates (clouds are kept in metres)"),
      ParamSpec::Int("mesh_points", 100000)
          .Range(1, 1e9)
          .Doc("points sampled uniformly over a mesh's area"),
      ParamSpec::Bool("keep_non_finite", false)
          .Doc("keep points with NaN/Inf coordinates (organized PCD pixels without depth)"),
  };
  def.inputs = {{"reconstruction", false, "used when `path` is unset"}};
  def.outputs = {{"cloud", "the points (binary PLY, float64, with every attribute present)"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
