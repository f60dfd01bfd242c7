// export_cloud: a cloud artifact -> WORKSPACE/<file> as PLY, PCD or XYZ, in
// the units asked for. The cloud side of `export`: core's export stage writes
// reconstructions, and cannot use the cloud module's writers (core must not
// depend on cloud, DESIGN §2).
#include <filesystem>

#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/io.h"

namespace percept::stages {
namespace {

using pipeline::ParamSpec;

// A plain file name: what WORKSPACE/<file> may be (no folders, nothing that
// could leave the workspace).
Status CheckFileName(const std::string& file) {
  const std::filesystem::path p(file);
  if (file.empty() || p.has_parent_path() || p.is_absolute() || file == "." || file == "..") {
    return InvalidArgument("export_cloud: file '" + file + "'" +
                           ": expected a plain file name such as cloud.pcd (it is written as "
                           "WORKSPACE/<file>)");
  }
  return Status::Ok();
}

Status Run(pipeline::StageContext& ctx) {
  const auto& p = ctx.params();
  const std::string file = p["file"];
  PERCEPT_RETURN_IF_ERROR(CheckFileName(file));
  cloud::WriteCloudOptions options;
  options.format = CloudFormatParam(p["format"]);
  // An unknown extension under `auto` is refused here, before any work.
  PERCEPT_RETURN_IF_ERROR(cloud::FormatForPath(file, options.format).status());
  options.binary = p["encoding"] == "binary";
  PERCEPT_ASSIGN_OR_RETURN(options.units, cloud::UnitsFromName(p["units"]));
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  PERCEPT_RETURN_IF_ERROR(ctx.Tick());
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(ctx.output_dir() + "/" + file, points, options));
  ctx.AddOutput("export", file);
  ctx.Publish(file, file);
  auto& m = ctx.metrics();
  AddCloudMetrics(points, &m);
  m["file"] = file;
  m["bytes"] = std::filesystem::file_size(ctx.output_dir() + "/" + file);
  spdlog::info("export_cloud: {} points to WORKSPACE/{}", points.size(), file);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef ExportCloudStage() {
  pipeline::StageDef def;
  def.type = "export_cloud";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Writes a cloud as WORKSPACE/<file>: PLY, PCD or XYZ, in metres, cm or mm";
  def.params = {
      ParamSpec::String("file", "cloud.ply")
          .Doc("file name in the workspace; its extension picks the format under format: auto "
               "(.ply; .pcd; .xyz, .txt, .pts, .csv)"),
      ParamSpec::Enum("format", "auto", {"auto", "ply", "pcd", "xyz"}).Doc("file format"),
      ParamSpec::Enum("encoding", "binary", {"binary", "ascii"})
          .Doc("PLY binary_little_endian or ascii; PCD binary or ascii (XYZ is always text)"),
      ParamSpec::Enum("units", "m", {"m", "cm", "mm"}).Doc("units of the written coordinates"),
  };
  def.inputs = {{"cloud", true, "the cloud to write"}};
  def.outputs = {{"export", "<file>, also published as WORKSPACE/<file>"}};
  def.run = Run;
  return def;
}

}  // namespace percept::stages
