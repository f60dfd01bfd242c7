// elevation_map and mls_map: 2.5D maps of the scans of a scan_graph.
//   elevation_map -> elevation.png (plain: one height per cell, obstacles red)
//                    and elevation_extended.png (floor heights, vertical gaps
//                    such as underpasses marked), plus cell counts;
//   mls_map       -> map.mls (docs/mls_format.md), patches.ply (one box per
//                    patch, coloured by class), top.png (classes).
// Both insert every scan's points in world coordinates with its sensor
// origin (range-dependent height noise).
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "maps_stages_internal.h"
#include "percept/core/progress.h"
#include "percept/maps/elevation_map.h"
#include "percept/maps/mls_map.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

// Parameters both maps share.
std::vector<ParamSpec> SurfaceParams() {
  return {
      ParamSpec::Double("cell_size", 0.2).Range(1e-4, 100).Doc("cell edge in metres"),
      ParamSpec::Double("gap", 2.0).Range(1e-3, 1e3).Doc(
          "vertical gap (metres; a vehicle's height) that separates two levels"),
      ParamSpec::Double("max_step", 0.3).Range(1e-4, 1e3).Doc(
          "traversable step height to a neighbour cell (metres)"),
      ParamSpec::Double("sigma", 0.02).Range(1e-6, 10).Doc("height noise of a measurement (m)"),
      ParamSpec::Double("sigma_per_metre", 0).Range(0, 10).Doc(
          "height noise growth per metre of range"),
  };
}

// Inserts every scan into `map` (ElevationMap or MlsMap), with progress.
template <class Map>
Status InsertScans(const std::vector<maps::Scan>& scans, const char* label,
                   pipeline::StageContext& ctx, Map* map) {
  Progress progress(label, scans.size(), "scans");
  for (const maps::Scan& s : scans) {
    if (ctx.Cancelled()) return Cancelled(std::string(label) + ": interrupted");
    PERCEPT_RETURN_IF_ERROR(map->Insert(maps::WorldPoints(s), s.world_from_sensor.translation));
    progress.Add();
  }
  progress.Finish();
  return Status::Ok();
}

maps::HeightNoiseModel Noise(const json& p) {
  maps::HeightNoiseModel n;
  n.sigma = p["sigma"];
  n.sigma_per_metre = p["sigma_per_metre"];
  return n;
}

Status RunElevation(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::Scan> scans, ReadScanGraphInput(ctx));
  maps::ElevationMapOptions o;
  o.cell_size = p["cell_size"];
  o.gap = p["gap"];
  o.max_step = p["max_step"];
  o.noise = Noise(p);
  PERCEPT_RETURN_IF_ERROR(o.Check());
  maps::ElevationMap map(o);
  PERCEPT_RETURN_IF_ERROR(InsertScans(scans, "elevation_map", ctx, &map));
  size_t obstacles = 0, obstacles_extended = 0, gaps = 0;
  for (const maps::CellIndex& c : map.Cells()) {
    obstacles += map.IsObstacle(c, false) ? 1 : 0;
    obstacles_extended += map.IsObstacle(c, true) ? 1 : 0;
    gaps += map.HasGap(c) ? 1 : 0;
  }
  maps::ElevationPngOptions png;
  PERCEPT_RETURN_IF_ERROR(map.WritePng(ctx.output_dir() + "/elevation.png", png));
  png.extended = true;
  PERCEPT_RETURN_IF_ERROR(map.WritePng(ctx.output_dir() + "/elevation_extended.png", png));
  ctx.AddOutput("image", "elevation.png");
  ctx.AddOutput("image", "elevation_extended.png");
  auto& m = ctx.metrics();
  m["cells"] = map.num_cells();
  m["obstacle_cells"] = obstacles;
  m["obstacle_cells_extended"] = obstacles_extended;
  m["gap_cells"] = gaps;
  spdlog::info("elevation_map: {} cells; obstacles {} (plain), {} (extended); {} cells with a "
               "vertical gap",
               map.num_cells(), obstacles, obstacles_extended, gaps);
  return Status::Ok();
}

Status RunMls(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::Scan> scans, ReadScanGraphInput(ctx));
  maps::MlsMapOptions o;
  o.cell_size = p["cell_size"];
  o.gap = p["gap"];
  o.max_step = p["max_step"];
  o.noise = Noise(p);
  o.vertical_depth_threshold = p["vertical_depth_threshold"];
  o.max_slope_deg = p["max_slope_deg"];
  PERCEPT_RETURN_IF_ERROR(o.Check());
  maps::MlsMap map(o);
  PERCEPT_RETURN_IF_ERROR(InsertScans(scans, "mls_map", ctx, &map));
  map.Classify();
  PERCEPT_RETURN_IF_ERROR(map.Write(ctx.output_dir() + "/map.mls"));
  PERCEPT_RETURN_IF_ERROR(map.WritePly(ctx.output_dir() + "/patches.ply"));
  PERCEPT_RETURN_IF_ERROR(map.WritePng(ctx.output_dir() + "/top.png"));
  ctx.AddOutput("mls_map", "map.mls");
  ctx.AddOutput("mesh", "patches.ply");
  ctx.AddOutput("image", "top.png");
  auto& m = ctx.metrics();
  m["cells"] = map.num_cells();
  m["patches"] = map.num_patches();
  m["traversable"] = map.CountByClass(maps::PatchClass::kTraversable);
  m["non_traversable"] = map.CountByClass(maps::PatchClass::kNonTraversable);
  m["vertical"] = map.CountByClass(maps::PatchClass::kVertical);
  spdlog::info("mls_map: {} cells, {} patches ({} traversable, {} non-traversable, {} vertical)",
               map.num_cells(), map.num_patches(), m["traversable"].get<size_t>(),
               m["non_traversable"].get<size_t>(), m["vertical"].get<size_t>());
  return Status::Ok();
}

std::vector<std::pair<std::string, std::string>> ValidateMls(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  if (!(p["vertical_depth_threshold"].get<double>() < p["gap"].get<double>())) {
    errors.emplace_back("vertical_depth_threshold", "must be below gap");
  }
  return errors;
}

}  // namespace

pipeline::StageDef ElevationMapStage() {
  pipeline::StageDef def;
  def.type = "elevation_map";
  def.module = "maps";
  def.version = 1;
  def.summary = "Elevation map (Kalman height per cell) and extended elevation map (gaps)";
  def.params = SurfaceParams();
  def.inputs = {{"scan_graph", true, "scans and their poses (scan_graph)"}};
  def.outputs = {{"image", "elevation.png: heights, obstacle cells red"},
                 {"image", "elevation_extended.png: floor heights, vertical gaps marked"}};
  def.run = RunElevation;
  return def;
}

pipeline::StageDef MlsMapStage() {
  pipeline::StageDef def;
  def.type = "mls_map";
  def.module = "maps";
  def.version = 1;
  def.summary = "Multi-level surface map: patches per cell, classified for traversability";
  def.params = SurfaceParams();
  def.params.push_back(ParamSpec::Double("vertical_depth_threshold", 0.3).Range(1e-4, 1e3).Doc(
      "intervals deeper than this (metres) are vertical"));
  def.params.push_back(ParamSpec::Double("max_slope_deg", 25).Range(0.1, 89.9).Doc(
      "traversable slope to the neighbours (degrees)"));
  def.inputs = {{"scan_graph", true, "scans and their poses (scan_graph)"}};
  def.outputs = {{"mls_map", "map.mls: the MLS map (docs/mls_format.md)"},
                 {"mesh", "patches.ply: a box per patch; green traversable, red not, blue vertical"},
                 {"image", "top.png: top view coloured by class"}};
  def.run = RunMls;
  def.validate = ValidateMls;
  return def;
}

}  // namespace percept::stages
