// occupancy_map: the scans of a scan_graph, inserted from their sensor
// origins into an OctoMap OcTree (the same tree graph2tree builds with the
// same settings) -> map.ot (probabilities), map.bt (maximum likelihood),
// occupied.ply, top.png and the memory table.
#include <cmath>
#include <filesystem>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "maps_stages_internal.h"
#include "percept/core/progress.h"
#include "percept/maps/occupancy_map.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::ParamSpec;

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::Scan> scans, ReadScanGraphInput(ctx));
  maps::OccupancyOptions o;
  o.resolution = p["resolution"];
  o.max_range = p["max_range"];
  o.discretize = p["discretize"];
  o.prob_hit = p["prob_hit"];
  o.prob_miss = p["prob_miss"];
  o.clamping_min = p["clamping_min"];
  o.clamping_max = p["clamping_max"];
  o.max_memory_bytes = static_cast<uint64_t>(p["max_memory_gb"].get<double>() * 1e9);
  o.threads = ctx.threads();
  o.cancelled = [&ctx] { return ctx.Cancelled(); };
  Progress progress("occupancy_map", scans.size(), "scans");
  o.progress = [&](size_t, size_t) { progress.Add(); };
  PERCEPT_RETURN_IF_ERROR(o.Check());
  maps::OccupancyMap map(o);
  PERCEPT_ASSIGN_OR_RETURN(maps::InsertStats ins, map.Insert(scans));
  progress.Finish();
  auto& m = ctx.metrics();
  m["scans"] = ins.scans;
  m["points"] = ins.points;
  m["insert_time_s"] = ins.time_s;
  m["estimated_bytes"] = ins.estimated_bytes;
  m["free_updates"] = ins.free_updates;
  m["occupied_updates"] = ins.occupied_updates;
  m["resolution"] = o.resolution;

  const std::string ot = ctx.output_dir() + "/map.ot";
  const std::string bt = ctx.output_dir() + "/map.bt";
  const maps::OccupancyStats full = map.Stats();
  PERCEPT_RETURN_IF_ERROR(map.WriteOt(ot));
  PERCEPT_RETURN_IF_ERROR(map.WriteBt(bt));  // converts to maximum likelihood
  const maps::OccupancyStats ml = map.Stats();
  std::error_code ec;
  const uint64_t ot_bytes = fs::file_size(ot, ec), bt_bytes = fs::file_size(bt, ec);
  // The OctoMap paper's memory table: a full 3D grid against the octree in
  // memory, and the full-probability file against the compact binary one.
  m["nodes"] = full.nodes;
  m["leaves"] = full.leaves;
  m["occupied_leaves"] = ml.occupied_leaves;
  m["free_leaves"] = ml.free_leaves;
  m["memory"] = {{"full_grid_bytes", full.full_grid_bytes},
                 {"octree_bytes", full.memory_bytes},
                 {"octree_ml_bytes", ml.memory_bytes},
                 {"ot_file_bytes", ot_bytes},
                 {"bt_file_bytes", bt_bytes},
                 {"ml_nodes", ml.nodes}};
  m["bbox_min"] = {full.min.x(), full.min.y(), full.min.z()};
  m["bbox_max"] = {full.max.x(), full.max.y(), full.max.z()};
  ctx.AddOutput("octomap", "map.bt");
  ctx.AddOutput("octomap_full", "map.ot");
  if (p["ply"]) {
    PERCEPT_RETURN_IF_ERROR(map.WriteOccupiedPly(ctx.output_dir() + "/occupied.ply"));
    ctx.AddOutput("cloud", "occupied.ply");
  }
  if (p["png"] && ml.nodes > 0) {
    PERCEPT_RETURN_IF_ERROR(map.WriteTopViewPng(ctx.output_dir() + "/top.png"));
    ctx.AddOutput("image", "top.png");
  }
  spdlog::info(
      "occupancy_map: {} scans in {:.2f} s; {} nodes ({} after maximum likelihood), memory "
      "{:.2f} MB (full grid {:.2f} MB); map.ot {:.2f} MB, map.bt {:.2f} MB",
      ins.scans, ins.time_s, full.nodes, ml.nodes, full.memory_bytes / 1e6,
      full.full_grid_bytes / 1e6, ot_bytes / 1e6, bt_bytes / 1e6);
  return Status::Ok();
}

std::vector<std::pair<std::string, std::string>> Validate(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  if (!(p["prob_miss"].get<double>() < p["prob_hit"].get<double>())) {
    errors.emplace_back("prob_miss", "must be below prob_hit");
  }
  if (!(p["clamping_min"].get<double>() < p["clamping_max"].get<double>())) {
    errors.emplace_back("clamping_min", "must be below clamping_max");
  }
  return errors;
}

}  // namespace

pipeline::StageDef OccupancyMapStage() {
  pipeline::StageDef def;
  def.type = "occupancy_map";
  def.module = "maps";
  def.version = 1;
  def.summary = "OctoMap occupancy map of the scans (ray casting from each sensor origin)";
  // Defaults: graph2tree's.
  def.params = {
      ParamSpec::Double("resolution", 0.1).Range(1e-4, 100).Doc("leaf size in metres"),
      ParamSpec::Double("max_range", -1).Range(-1, 1e6).Doc(
          "rays are cut at this range in metres (no hit beyond); -1: unlimited"),
      ParamSpec::Bool("discretize", false).Doc(
          "one ray per distinct end voxel (faster, approximate)"),
      ParamSpec::Double("prob_hit", 0.7).Range(0.5, 1).Doc("sensor model: P(occupied | hit)"),
      ParamSpec::Double("prob_miss", 0.4).Range(0, 0.5).Doc("sensor model: P(occupied | miss)"),
      ParamSpec::Double("clamping_min", 0.1192).Range(0, 1).Doc("lower clamping probability"),
      ParamSpec::Double("clamping_max", 0.971).Range(0, 1).Doc("upper clamping probability"),
      ParamSpec::Double("max_memory_gb", 0).Range(0, 1e4).Doc(
          "refuse a run whose estimated tree is larger; 0: 80% of the memory available"),
      ParamSpec::Bool("ply", true).Doc("write occupied.ply (occupied voxel centres)"),
      ParamSpec::Bool("png", true).Doc("write top.png (height-coloured top view)"),
  };
  def.inputs = {{"scan_graph", true, "scans and their poses (scan_graph)"}};
  def.outputs = {{"octomap", "map.bt: OctoMap binary tree (maximum likelihood)"},
                 {"octomap_full", "map.ot: OctoMap tree with occupancy probabilities"},
                 {"cloud", "occupied.ply: occupied voxel centres, coloured by height"},
                 {"image", "top.png: top view coloured by the highest occupied voxel"}};
  def.run = Run;
  def.validate = Validate;
  return def;
}

}  // namespace percept::stages
