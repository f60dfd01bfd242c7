// export: reconstruction -> COLMAP text and binary, and a PLY of the points
// with the camera centres. Published as WORKSPACE/sparse/0 and
// WORKSPACE/points.ply (the well-known outputs scripts rely on); the mapper's
// further models, when given, as WORKSPACE/sparse/1, sparse/2, ...
#include <algorithm>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "percept/core/atomic_file.h"
#include "percept/core/colmap_io.h"
#include "percept/core/ply.h"
#include "percept/core/point_set.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

// The points with their colours, then one magenta vertex per camera centre.
PointSet PointsWithCameras(const Reconstruction& rec, bool cameras) {
  PointSet ps;
  const size_t n = rec.points3D().size() + (cameras ? rec.images().size() : 0);
  ps.positions.resize(3, static_cast<Eigen::Index>(n));
  ps.colors.resize(3, static_cast<Eigen::Index>(n));
  Eigen::Index i = 0;
  for (const Point3D& p : rec.points3D()) {
    ps.positions.col(i) = p.xyz;
    ps.colors.col(i) << p.color[0], p.color[1], p.color[2];
    ++i;
  }
  if (cameras) {
    for (const Image& im : rec.images()) {
      ps.positions.col(i) = im.cam_from_world.Center();
      ps.colors.col(i) << 255, 0, 255;
      ++i;
    }
  }
  return ps;
}

// Writes `rec` into `dir` in each COLMAP format listed; false when the list
// has none.
StatusOr<bool> WriteColmapFormats(const Reconstruction& rec,
                                  const std::vector<std::string>& formats,
                                  const std::string& dir) {
  bool any = false;
  for (const std::string& format : formats) {
    if (format != "colmap_text" && format != "colmap_bin") continue;
    PERCEPT_RETURN_IF_ERROR(WriteColmapModel(
        rec, dir, format == "colmap_text" ? ColmapFormat::kText : ColmapFormat::kBinary));
    any = true;
  }
  return any;
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(Reconstruction rec,
                           ReadColmapModel(ctx.InputPath("reconstruction"), ColmapFormat::kBinary));
  const std::string out = ctx.output_dir();
  const auto formats = p["formats"].get<std::vector<std::string>>();
  PERCEPT_RETURN_IF_ERROR(ctx.Tick());
  PERCEPT_ASSIGN_OR_RETURN(const bool model, WriteColmapFormats(rec, formats, out + "/sparse/0"));
  if (std::find(formats.begin(), formats.end(), "ply") != formats.end()) {
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
    const bool cams = p["ply_cameras"];
    std::vector<std::string> comments;
    if (cams) {
      comments.push_back("percept: the last " + std::to_string(rec.images().size()) +
                         " vertices are camera centres (magenta)");
    }
    PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(
        out + "/points.ply",
        PointSetToPly(PointsWithCameras(rec, cams), p["ply_format"] == "binary", comments)));
    ctx.Publish("points.ply", "points.ply");
  }
  if (model) ctx.Publish("sparse/0", "sparse/0");
  // Further models of the mapper (models/1, models/2, ...) as sparse/1, ...
  size_t extra = 0;
  if (model && ctx.Input("models") != nullptr) {
    const std::string dir = ctx.InputPath("models");
    for (size_t m = 1;; ++m) {
      const std::string src = dir + "/" + std::to_string(m);
      if (!std::filesystem::is_directory(src)) break;
      PERCEPT_RETURN_IF_ERROR(ctx.Tick());
      PERCEPT_ASSIGN_OR_RETURN(Reconstruction other, ReadColmapModel(src, ColmapFormat::kBinary));
      const std::string rel = "sparse/" + std::to_string(m);
      PERCEPT_RETURN_IF_ERROR(WriteColmapFormats(other, formats, out + "/" + rel).status());
      ctx.Publish(rel, rel);
      ++extra;
    }
  }
  ctx.metrics()["further_models"] = extra;
  ctx.AddOutput("export", ".");
  ctx.metrics()["images"] = rec.images().size();
  ctx.metrics()["points"] = rec.points3D().size();
  spdlog::info("export: {} images, {} points", rec.images().size(), rec.points3D().size());
  return Status::Ok();
}

}  // namespace

pipeline::StageDef ExportStage() {
  pipeline::StageDef def;
  def.type = "export";
  def.module = "core";
  def.version = 1;
  def.summary = "Writes the model as COLMAP text/binary (WORKSPACE/sparse/0) and PLY (WORKSPACE/points.ply)";
  def.params = {
      ParamSpec::StringList("formats", {"colmap_text", "colmap_bin", "ply"},
                            {"colmap_text", "colmap_bin", "ply"})
          .Doc("what to write"),
      ParamSpec::Enum("ply_format", "binary", {"binary", "ascii"}).Doc("PLY encoding"),
      ParamSpec::Bool("ply_cameras", true).Doc("append the camera centres to the PLY, in magenta"),
  };
  def.inputs = {{"reconstruction", true, "the model to export (sparse/0)"},
                {"models", false, "the mapper's further models (sparse/1, ...)"}};
  def.outputs = {{"export", "sparse/0/ (COLMAP) and points.ply"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
