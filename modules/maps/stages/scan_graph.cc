// scan_graph: a scan sequence (a folder of scans with an optional pose file,
// or an OctoMap .graph) -> optimised poses, the pose graph, the merged cloud,
// and ATE / RPE against a ground truth when one is given.
#include <cmath>
#include <memory>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "maps_stages_internal.h"
#include "percept/cloud/io.h"
#include "percept/core/atomic_file.h"
#include "percept/core/progress.h"
#include "percept/maps/occupancy_map.h"
#include "percept/maps/scan_graph.h"
#include "percept/maps/trajectory.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

StatusOr<std::vector<maps::Scan>> LoadScans(const json& manifest, const std::string& where) {
  const std::string source = manifest.value("source", "");
  const std::string path = manifest.value("path", "");
  if (source == "graph") return maps::ReadScanGraph(path);
  if (source != "folder") return ParseError(where + ": unknown scan source '" + source + "'");
  maps::ReadScansOptions ro;
  PERCEPT_ASSIGN_OR_RETURN(ro.units, cloud::UnitsFromName(manifest.value("units", "m")));
  return maps::ReadScanFolder(path, ro);
}

json ManifestJson(const std::string& source, const std::string& path, const std::string& units,
                  const std::vector<maps::Scan>& scans) {
  json names = json::array();
  for (const maps::Scan& s : scans) names.push_back(s.name);
  return {{"format", "percept-scans"}, {"version", 1}, {"source", source},
          {"path", path},              {"units", units}, {"names", names}};
}

json AteJson(const maps::AteResult& a) {
  return {{"rmse_m", a.rmse_m},       {"mean_m", a.mean_m},
          {"median_m", a.median_m},   {"max_m", a.max_m},
          {"rotation_rmse_deg", a.rotation_rmse_deg}};
}

// ATE and RPE of `estimate` (and of the input poses, for comparison).
Status Evaluate(const std::string& gt_path, const std::vector<maps::Scan>& scans,
                const std::vector<Rigid3>& estimate, bool has_input_poses, json* m) {
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::PoseEntry> gt_entries, maps::ReadPoseFile(gt_path));
  PERCEPT_ASSIGN_OR_RETURN(std::vector<Rigid3> gt,
                           maps::PosesForScans(gt_entries, scans, gt_path,
                                               /*extra_poses_allowed=*/true));
  json& ev = (*m)["ground_truth"];
  ev["file"] = gt_path;
  PERCEPT_ASSIGN_OR_RETURN(maps::AteResult ate, maps::AbsoluteTrajectoryError(estimate, gt));
  ev["ate"] = AteJson(ate);
  (*m)["ate_m"] = ate.rmse_m;
  StatusOr<maps::RpeResult> rpe = maps::RelativePoseError(estimate, gt);
  if (rpe.ok()) {
    ev["rpe"] = {{"translation_percent", rpe->translation_rmse_percent},
                 {"rotation_deg_per_m", rpe->rotation_rmse_deg_per_m},
                 {"pairs", rpe->num_pairs}};
  } else {
    ev["rpe"] = {{"skipped", rpe.status().message()}};
  }
  if (has_input_poses) {
    std::vector<Rigid3> input;
    for (const maps::Scan& s : scans) input.push_back(s.world_from_sensor);
    StatusOr<maps::AteResult> input_ate = maps::AbsoluteTrajectoryError(input, gt);
    if (input_ate.ok()) {
      ev["input_ate"] = AteJson(*input_ate);
      (*m)["input_ate_m"] = input_ate->rmse_m;
    }
  }
  spdlog::info("scan_graph: ATE {:.4g} m (input poses {}), against {}", ate.rmse_m,
               m->contains("input_ate_m") ? fmt::format("{:.4g} m", (*m)["input_ate_m"].get<double>())
                                          : std::string("-"),
               gt_path);
  return Status::Ok();
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  const std::string scans_dir = p.value("scans", "");
  const std::string graph_file = p.value("graph", "");
  std::vector<maps::Scan> scans;
  json manifest;
  if (!graph_file.empty()) {
    PERCEPT_ASSIGN_OR_RETURN(scans, maps::ReadScanGraph(graph_file));
    manifest = ManifestJson("graph", graph_file, "m", scans);
  } else {
    maps::ReadScansOptions ro;
    PERCEPT_ASSIGN_OR_RETURN(ro.units, cloud::UnitsFromName(p["units"]));
    ro.pose_file = p.value("poses", "");
    PERCEPT_ASSIGN_OR_RETURN(scans, maps::ReadScanFolder(scans_dir, ro));
    manifest = ManifestJson("folder", scans_dir, p["units"], scans);
  }
  PERCEPT_RETURN_IF_ERROR(maps::CheckScanUnits(scans));
  const bool has_poses = scans.front().has_pose;
  // A map resolution too fine for the memory is refused now, not after the
  // matching (with the input poses, or none: the same extent per scan).
  if (p["check_map_resolution"].get<double>() > 0) {
    maps::OccupancyOptions oo;
    oo.resolution = p["check_map_resolution"];
    oo.max_range = p["check_map_max_range"];
    PERCEPT_RETURN_IF_ERROR(maps::OccupancyMap::CheckMemory(scans, oo).status());
  }
  auto& m = ctx.metrics();
  m["scans"] = scans.size();
  size_t points = 0;
  for (const maps::Scan& s : scans) points += s.points.size();
  m["points"] = points;
  spdlog::info("scan_graph: {} scans, {} points{}", scans.size(), points,
               has_poses ? ", with input poses" : ", no input poses");

  std::vector<Rigid3> poses;
  maps::ScanGraphResult result;
  const bool optimize = p["optimize"];
  if (!optimize) {
    if (!has_poses) {
      return InvalidArgument("scan_graph: optimize: false needs poses (a pose file or a .graph)");
    }
    for (const maps::Scan& s : scans) poses.push_back(s.world_from_sensor);
    result.poses = poses;
    result.graph.vertices.resize(scans.size());
    for (size_t k = 0; k < scans.size(); ++k) {
      result.graph.vertices[k].id = static_cast<int64_t>(k);
      result.graph.vertices[k].world_from_node = poses[k];
      if (k > 0) {
        optim::PoseGraphEdge e;
        e.from = static_cast<int64_t>(k - 1);
        e.to = static_cast<int64_t>(k);
        e.measurement = poses[k - 1].Inverse() * poses[k];
        result.graph.edges.push_back(e);
      }
    }
  } else {
    maps::ScanGraphOptions o;
    o.matcher = p["matcher"] == "mls" ? maps::ScanGraphOptions::Matcher::kMls
                                      : maps::ScanGraphOptions::Matcher::kIcp;
    o.mls_cell_size = p["mls_cell_size"];
    o.voxel = p["voxel"];
    o.max_correspondence_distance = p["max_distance"];
    o.max_iterations = static_cast<int>(p["max_iterations"]);
    o.min_fitness = p["min_fitness"];
    o.sequential_global = p["sequential_global"];
    o.pose_role = p["pose_role"] == "initial_guess" ? maps::ScanGraphOptions::PoseRole::kInitialGuess
                                                    : maps::ScanGraphOptions::PoseRole::kOdometry;
    o.odometry_weight = p["odometry_weight"];
    o.odometry_translation_sigma = p["odometry_translation_sigma"];
    o.loop_closure = p["loop_closure"];
    o.loop_radius = p["loop_radius"];
    o.loop_min_separation = static_cast<int>(p["loop_min_separation"]);
    o.loop_proximity_candidates = static_cast<int>(p["loop_proximity_candidates"]);
    o.loop_descriptor_candidates = static_cast<int>(p["loop_descriptor_candidates"]);
    o.loop_min_fitness = p["loop_min_fitness"];
    o.robustness = *optim::LoopClosureRobustnessFromName(p["robustness"]);
    o.threads = ctx.threads();
    o.seed = ctx.seed();
    o.cancelled = [&ctx] { return ctx.Cancelled(); };
    // One progress line per phase (prepare, sequential, loop closure).
    std::unique_ptr<Progress> progress;
    std::string last_phase;
    uint64_t last_done = 0;
    o.progress = [&](const std::string& phase, size_t done, size_t total) {
      if (phase != last_phase) {
        if (progress) progress->Finish();
        progress = std::make_unique<Progress>("scan_graph " + phase, total, "scans");
        last_phase = phase;
        last_done = 0;
      }
      if (done > last_done) progress->Add(done - last_done);
      last_done = std::max<uint64_t>(last_done, done);
    };
    PERCEPT_ASSIGN_OR_RETURN(result, maps::BuildScanGraph(scans, o));
    if (progress) progress->Finish();
    poses = result.poses;
    m["voxel"] = result.voxel;
    m["max_distance"] = result.max_correspondence_distance;
    m["loop_radius"] = result.loop_radius;
    m["sequential_edges"] = result.sequential_edges;
    m["sequential_failures"] = result.sequential_failures;
    m["loop_candidates"] = result.loop_candidates;
    m["loop_closures_accepted"] = result.loop_verified - result.loop_rejected;
    m["loop_closures_rejected"] = result.loop_rejected;
    m["loop_closures_verified"] = result.loop_verified;
    m["components"] = result.components;
    m["matched_pairs"] = result.matched_pairs;
    m["matching_time_s"] = result.matching_time_s;
    m["time_per_pair_ms"] =
        result.matched_pairs > 0 ? 1000 * result.matching_time_s / result.matched_pairs : 0.0;
    m["optimisation"] = {{"iterations", result.summary.iterations},
                         {"initial_cost", result.summary.initial_cost},
                         {"final_cost", result.summary.final_cost},
                         {"time_s", result.summary.time_s},
                         {"solver", result.summary.solver},
                         {"termination", result.summary.termination}};
    json edges = json::array();
    for (const maps::ScanEdgeReport& e : result.edges) {
      edges.push_back({{"from", scans[e.from].name}, {"to", scans[e.to].name},
                       {"kind", maps::EdgeKindName(e.kind)}, {"source", e.source},
                       {"accepted", e.accepted}, {"rejected_by_optimizer", e.rejected_by_optimizer},
                       {"fitness", e.fitness}, {"rmse", e.rmse}});
    }
    m["edges"] = edges;
    spdlog::info(
        "scan_graph: {} sequential edges ({} failed), {} loop closures verified of {} candidates, "
        "{} rejected by the optimiser; {:.2f} s matching ({:.1f} ms per pair), {:.3f} s "
        "optimising",
        result.sequential_edges, result.sequential_failures, result.loop_verified,
        result.loop_candidates, result.loop_rejected, result.matching_time_s,
        m["time_per_pair_ms"].get<double>(), result.optimisation_time_s);
    if (result.components > 1) {
      m["warning"] = "the graph is disconnected (" + std::to_string(result.components) +
                     " pieces): their relative poses are not known";
    }
  }
  const std::string gt = p.value("ground_truth", "");
  if (!gt.empty()) PERCEPT_RETURN_IF_ERROR(Evaluate(gt, scans, poses, has_poses, &m));

  const std::string out = ctx.output_dir() + "/scan_graph";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(out));
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(out + "/scans.json", manifest.dump(2) + "\n"));
  std::vector<maps::PoseEntry> entries;
  for (size_t k = 0; k < scans.size(); ++k) entries.push_back({scans[k].name, poses[k]});
  PERCEPT_RETURN_IF_ERROR(maps::WritePoseFile(
      out + "/poses.txt", entries,
      optimize ? "scan poses optimised by percept scan_graph" : "input scan poses"));
  PERCEPT_RETURN_IF_ERROR(optim::WritePoseGraph(out + "/graph.g2o", result.graph));
  const double merge_voxel = p["merge_voxel"].get<double>() > 0
                                 ? p["merge_voxel"].get<double>()
                                 : (result.voxel > 0 ? result.voxel : 0.05);
  PERCEPT_ASSIGN_OR_RETURN(PointSet merged, maps::MergeScans(scans, poses, merge_voxel));
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(out + "/merged.ply", merged));
  m["merged_points"] = merged.size();
  m["merge_voxel"] = merge_voxel;
  ctx.AddOutput("scan_graph", "scan_graph");
  ctx.AddOutput("cloud", "scan_graph/merged.ply");
  return Status::Ok();
}

std::vector<std::pair<std::string, std::string>> Validate(const json& p) {
  std::vector<std::pair<std::string, std::string>> errors;
  const bool has_scans = p.contains("scans") && p["scans"].is_string();
  const bool has_graph = p.contains("graph") && p["graph"].is_string();
  if (has_scans == has_graph) {
    errors.emplace_back("scans", "give exactly one of scans (a folder of scans) and graph (an "
                                 "OctoMap .graph file)");
  }
  if (has_graph && p.contains("poses") && p["poses"].is_string()) {
    errors.emplace_back("poses", "a .graph holds its poses; poses is only read with scans");
  }
  if (!optim::LoopClosureRobustnessFromName(p["robustness"])) {
    errors.emplace_back("robustness", "expected switchable, cauchy, huber or none");
  }
  return errors;
}

}  // namespace

StatusOr<std::vector<maps::Scan>> ReadScanGraphInput(const pipeline::StageContext& ctx) {
  const std::string dir = ctx.InputPath("scan_graph");
  PERCEPT_ASSIGN_OR_RETURN(std::string text, ReadFile(dir + "/scans.json"));
  json manifest;
  try {
    manifest = json::parse(text);
  } catch (const std::exception& e) {
    return ParseError(dir + "/scans.json: " + e.what());
  }
  if (manifest.value("format", "") != "percept-scans") {
    return ParseError(dir + "/scans.json: not a percept scans manifest (format field)");
  }
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::Scan> scans, LoadScans(manifest, dir + "/scans.json"));
  PERCEPT_ASSIGN_OR_RETURN(std::vector<maps::PoseEntry> poses,
                           maps::ReadPoseFile(dir + "/poses.txt"));
  if (poses.size() != scans.size()) {
    return FailedPrecondition(dir + "/poses.txt: " + std::to_string(poses.size()) +
                              " poses for " + std::to_string(scans.size()) +
                              " scans (did the scans change since scan_graph ran?)");
  }
  for (size_t k = 0; k < scans.size(); ++k) {
    if (poses[k].name != scans[k].name) {
      return FailedPrecondition(dir + "/poses.txt: pose " + std::to_string(k + 1) + " is for '" +
                                poses[k].name + "', the scan is '" + scans[k].name + "'");
    }
    scans[k].world_from_sensor = poses[k].world_from_sensor;
    scans[k].has_pose = true;
  }
  return scans;
}

pipeline::StageDef ScanGraphStage() {
  pipeline::StageDef def;
  def.type = "scan_graph";
  def.module = "maps";
  def.version = 1;
  def.summary =
      "Graph SLAM: sequential ICP seeded by odometry, loop closures, pose-graph optimisation";
  def.params = {
      ParamSpec::Path("scans", pipeline::PathKind::kExistingDir)
          .Optional()
          .Doc("folder of scans (.ply, .pcd, .xyz, .txt; sensor frame), read in name order"),
      ParamSpec::Path("graph", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("OctoMap scan graph (.graph): scans with poses, instead of scans"),
      ParamSpec::Path("poses", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("pose file for scans: lines `name tx ty tz qx qy qz qw` (sensor -> world)"),
      ParamSpec::Path("ground_truth", pipeline::PathKind::kExistingFile)
          .Optional()
          .Doc("ground-truth poses (same format): reports ATE and RPE per metre"),
      ParamSpec::Enum("units", "m", {"m", "cm", "mm"}).Doc("units of the scan files"),
      ParamSpec::Bool("optimize", true)
          .Doc("false: take the input poses as they are (maps only, as graph2tree does)"),
      ParamSpec::Enum("pose_role", "odometry", {"odometry", "initial_guess"})
          .Doc("input poses are odometry (a prior and fallback edges) or only a start"),
      ParamSpec::Enum("matcher", "icp", {"icp", "mls"})
          .Doc("constraint source: point-to-plane ICP, or MLS map matching (ground vehicles)"),
      ParamSpec::Double("mls_cell_size", 0.2).Range(1e-3, 100).Doc(
          "MLS cell size in metres (matcher: mls)"),
      ParamSpec::Double("voxel", 0).Range(0, 1e3).Doc(
          "matching voxel in metres; 0: 1/100 of the median scan extent"),
      ParamSpec::Double("max_distance", 0).Range(0, 1e3).Doc(
          "ICP correspondence distance in metres; 0: 4 x voxel"),
      ParamSpec::Int("max_iterations", 30).Range(1, 1000).Doc("ICP iterations per pass"),
      ParamSpec::Double("min_fitness", 0.3).Range(0, 1).Doc(
          "sequential matches below this inlier fraction fall back to odometry"),
      ParamSpec::Bool("sequential_global", false)
          .Doc("scans without poses: also start every sequential match from a global registration "
               "(FPFH + RANSAC) and keep the better fit (object scans all around)"),
      ParamSpec::Double("odometry_weight", 1.0).Range(0, 1e6).Doc(
          "weight of the odometry prior in the ICP cost (0: none)"),
      ParamSpec::Double("odometry_translation_sigma", 0.02).Range(1e-6, 1).Doc(
          "odometry translation noise as a fraction of the step"),
      ParamSpec::Bool("loop_closure", true).Doc("search and verify loop closures"),
      ParamSpec::Double("loop_radius", 0).Range(0, 1e6).Doc(
          "loop candidates within this distance (metres); 0: 10 x the median step"),
      ParamSpec::Int("loop_min_separation", 10).Range(1, 1000000).Doc(
          "loop candidates are at least this many scans apart"),
      ParamSpec::Int("loop_proximity_candidates", 3).Range(0, 1000).Doc(
          "per scan, the closest earlier scans within loop_radius tried"),
      ParamSpec::Int("loop_descriptor_candidates", 2).Range(0, 1000).Doc(
          "per scan, earlier scans with the closest global descriptor tried (FPFH + ICP)"),
      ParamSpec::Double("loop_min_fitness", 0.5).Range(0, 1).Doc(
          "loop closures below this inlier fraction are refused"),
      ParamSpec::Enum("robustness", "switchable", {"switchable", "cauchy", "huber", "none"})
          .Doc("what keeps a wrong loop closure from bending the map"),
      ParamSpec::Double("check_map_resolution", 0).Range(0, 100).Doc(
          "refuse at once when an occupancy map at this resolution (metres) would not fit the "
          "memory; 0: no check"),
      ParamSpec::Double("check_map_max_range", -1).Range(-1, 1e6).Doc(
          "the max_range of that occupancy map (-1: unlimited)"),
      ParamSpec::Double("merge_voxel", 0).Range(0, 1e3).Doc(
          "voxel of merged.ply in metres; 0: the matching voxel"),
  };
  def.inputs = {};
  def.outputs = {{"scan_graph", "scan_graph/: scans.json, poses.txt (optimised), graph.g2o"},
                 {"cloud", "scan_graph/merged.ply: every scan in the world, voxel-filtered"}};
  def.run = Run;
  def.validate = Validate;
  return def;
}

}  // namespace percept::stages
