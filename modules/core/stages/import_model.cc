// import_model: a COLMAP model folder (text or binary) -> `reconstruction`.
#include <spdlog/spdlog.h>

#include "percept/core/colmap_io.h"
#include "stages_internal.h"

namespace percept::stages {
namespace {

using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const std::string path = ctx.params()["path"];
  PERCEPT_ASSIGN_OR_RETURN(Reconstruction rec, ReadColmapModel(path));
  PERCEPT_RETURN_IF_ERROR(WriteColmapModel(rec, ctx.output_dir() + "/model", ColmapFormat::kBinary));
  ctx.AddOutput("reconstruction", "model");
  auto& m = ctx.metrics();
  m["cameras"] = rec.cameras().size();
  m["images"] = rec.images().size();
  m["points"] = rec.points3D().size();
  m["observations"] = rec.NumObservations();
  m["mean_track_length"] = rec.MeanTrackLength();
  m["mean_reprojection_error_px"] = rec.MeanReprojectionError();
  spdlog::info("import_model: {} cameras, {} images, {} points from {}", rec.cameras().size(),
               rec.images().size(), rec.points3D().size(), path);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef ImportModelStage() {
  pipeline::StageDef def;
  def.type = "import_model";
  def.module = "core";
  def.version = 1;
  def.summary = "Imports a COLMAP sparse model (cameras, images, points3D; text or binary)";
  def.params = {ParamSpec::Path("path", pipeline::PathKind::kExistingDir)
                    .Required()
                    .Doc("folder holding cameras, images and points3D as .bin or .txt")};
  def.outputs = {{"reconstruction", "the model, as a COLMAP binary folder"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
