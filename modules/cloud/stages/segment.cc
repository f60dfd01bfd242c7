// segment: cloud -> segments (a folder: labelled.ply, segment_NNN.ply per
// segment, segments.json) and the labelled cloud.
//   table_top: the dominant plane, then Euclidean clusters above it inside the
//              table's outline (labels: 1 table, 2.. objects, 0 the rest);
//   planes:    iterative RANSAC planes (labels 1.. by size, 0 the rest);
//   euclidean: Euclidean clusters of the whole cloud (labels 1.. by size);
//   ground:    bare earth of airborne LiDAR (label 1 ground, 2 objects), with
//              type I / II errors when the input carries reference labels.
#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/ground.h"
#include "percept/cloud/io.h"
#include "percept/cloud/segment.h"
#include "percept/core/atomic_file.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

json SegmentJson(const PointSet& points, int label, const std::vector<int>& idx) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo, sum = Eigen::Vector3d::Zero();
  for (int i : idx) {
    const Eigen::Vector3d p = points.positions.col(i);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    sum += p;
  }
  const Eigen::Vector3d c = sum / std::max<size_t>(1, idx.size()) + points.origin;
  lo += points.origin;
  hi += points.origin;
  return {{"label", label},
          {"points", idx.size()},
          {"centroid", {c.x(), c.y(), c.z()}},
          {"bbox_min", {lo.x(), lo.y(), lo.z()}},
          {"bbox_max", {hi.x(), hi.y(), hi.z()}}};
}

json PlaneJson(const cloud::Plane& plane, const PointSet& points) {
  // n . (p_world - origin) + d = 0  ->  n . p_world + (d - n . origin) = 0.
  const double d = plane.d - plane.normal.dot(points.origin);
  return {plane.normal.x(), plane.normal.y(), plane.normal.z(), d};
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, ReadCloudInput(ctx, "cloud"));
  const std::string method = p["method"];
  cloud::PlaneRansacOptions plane;
  plane.distance = p["plane_distance"];
  plane.max_iterations = static_cast<int>(p["plane_iterations"]);
  plane.seed = ctx.seed();
  cloud::ClusterOptions clusters;
  clusters.tolerance = p["cluster_tolerance"];
  clusters.min_size = p["min_cluster_size"];
  clusters.max_size = p["max_cluster_size"];

  std::vector<std::vector<int>> segments;  // segments[k] gets label k + 1
  json planes = json::array();
  std::vector<int> plane_families;  // em_planes: the family of each plane
  auto& m = ctx.metrics();
  if (method == "table_top") {
    cloud::TableTopOptions o;
    o.plane = plane;
    o.clusters = clusters;
    o.min_height = p["min_height"];
    o.max_height = p["max_height"];
    if (p.contains("viewpoint") && p["viewpoint"].is_array()) {
      o.viewpoint = Vec3(p["viewpoint"]);
    }
    o.inside_table_only = p["inside_table_only"];
    PERCEPT_ASSIGN_OR_RETURN(cloud::Segmentation seg, cloud::TableTop(points, o));
    std::vector<int> table;
    for (Eigen::Index i = 0; i < seg.labels.size(); ++i) {
      if (seg.labels(i) == 1) table.push_back(static_cast<int>(i));
    }
    segments.push_back(std::move(table));
    for (auto& obj : seg.objects) segments.push_back(std::move(obj));
    planes.push_back(PlaneJson(seg.table, points));
    m["table_points"] = seg.table_points;
    m["objects"] = seg.objects.size();
  } else if (method == "planes") {
    PERCEPT_ASSIGN_OR_RETURN(
        std::vector<cloud::PlaneFit> fits,
        cloud::ExtractPlanes(points, plane, static_cast<int>(p["max_planes"]), clusters.min_size));
    for (auto& f : fits) {
      planes.push_back(PlaneJson(f.plane, points));
      segments.push_back(std::move(f.inliers));
    }
  } else if (method == "ground") {
    cloud::GroundOptions g;
    g.cell_size = p["ground_cell_size"];
    g.max_window = p["ground_max_window"];
    g.slope = p["ground_slope"];
    g.elevation_threshold = p["ground_threshold"];
    g.threads = ctx.threads();
    PERCEPT_RETURN_IF_ERROR(g.Check());
    cloud::GroundReport report;
    PERCEPT_ASSIGN_OR_RETURN(std::vector<bool> ground, cloud::ExtractGround(points, g, &report));
    segments.assign(2, {});
    for (size_t i = 0; i < ground.size(); ++i) segments[ground[i] ? 0 : 1].push_back(static_cast<int>(i));
    m["ground_points"] = report.ground_points;
    m["object_points"] = report.object_points;
    m["grid"] = {report.grid_cols, report.grid_rows};
    const int64_t truth_label = p["ground_truth_label"];
    if (truth_label >= 0 && points.HasLabels()) {
      PERCEPT_ASSIGN_OR_RETURN(cloud::GroundErrors e,
                               cloud::EvaluateGround(ground, points.labels,
                                                     static_cast<int>(truth_label)));
      m["type_i_error"] = e.type1;
      m["type_ii_error"] = e.type2;
      m["total_error"] = e.total;
      spdlog::info("segment (ground): type I {:.2f}%, type II {:.2f}%, total {:.2f}% against the "
                   "input's labels",
                   100 * e.type1, 100 * e.type2, 100 * e.total);
    }
  } else if (method == "em_planes") {
    cloud::EmPlanesOptions em;
    em.ransac = plane;
    em.max_planes = static_cast<int>(p["max_planes"]);
    em.min_inliers = clusters.min_size;
    em.parallel_deg = p["em_parallel_deg"];
    em.max_iterations = static_cast<int>(p["em_iterations"]);
    PERCEPT_ASSIGN_OR_RETURN(cloud::EmPlanesResult fit, cloud::EmPlanes(points, em));
    for (auto& e : fit.planes) {
      planes.push_back(PlaneJson(e.plane, points));
      plane_families.push_back(e.family);
      segments.push_back(std::move(e.points));
    }
    m["families"] = fit.directions.size();
    m["em_iterations"] = fit.iterations;
    m["mean_log_likelihood"] = fit.mean_log_likelihood;
  } else if (method == "min_cut") {
    cloud::MinCutOptions mc;
    mc.seed = Vec3(p["min_cut_seed"]);
    if (p.contains("min_cut_up") && p["min_cut_up"].is_array()) {
      mc.up = Vec3(p["min_cut_up"]);
    }
    mc.radius = p["min_cut_radius"];
    mc.sigma = p["min_cut_sigma"];
    mc.k = static_cast<int>(p["min_cut_k"]);
    mc.source_weight = p["min_cut_source_weight"];
    PERCEPT_ASSIGN_OR_RETURN(cloud::MinCutResult cut, cloud::MinCutSegment(points, mc));
    std::vector<bool> in_object(points.size(), false);
    for (int i : cut.foreground) in_object[static_cast<size_t>(i)] = true;
    segments.assign(2, {});
    for (size_t i = 0; i < points.size(); ++i) {
      if (points.positions.col(static_cast<Eigen::Index>(i)).allFinite()) {
        segments[in_object[i] ? 0 : 1].push_back(static_cast<int>(i));
      }
    }
    m["object_points"] = segments[0].size();
    m["background_points"] = segments[1].size();
    m["max_flow"] = cut.max_flow;
    m["sigma"] = cut.sigma;
  } else if (method == "region_growing") {
    cloud::RegionGrowingOptions r;
    r.k = static_cast<int>(p["region_k"]);
    r.max_angle_deg = p["region_max_angle_deg"];
    r.max_curvature = p["region_max_curvature"];
    r.min_size = clusters.min_size;
    r.max_size = clusters.max_size;
    r.threads = ctx.threads();
    PERCEPT_ASSIGN_OR_RETURN(segments, cloud::RegionGrowing(points, r));
  } else {
    PERCEPT_ASSIGN_OR_RETURN(segments, cloud::EuclideanClusters(points, clusters));
  }

  PointSet labelled = points;
  labelled.labels = Eigen::VectorXi::Zero(static_cast<Eigen::Index>(points.size()));
  json list = json::array();
  const std::string dir = ctx.output_dir() + "/segments";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dir));
  size_t assigned = 0;
  for (size_t k = 0; k < segments.size(); ++k) {
    const int label = static_cast<int>(k) + 1;
    for (int i : segments[k]) labelled.labels(i) = label;
    assigned += segments[k].size();
    json s = SegmentJson(points, label, segments[k]);
    if (k < planes.size()) s["plane"] = planes[k];
    if (k < plane_families.size()) s["family"] = plane_families[k];
    char name[32];
    std::snprintf(name, sizeof(name), "segment_%03d.ply", label);
    s["file"] = name;
    std::vector<bool> mask(points.size(), false);
    for (int i : segments[k]) mask[static_cast<size_t>(i)] = true;
    PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(dir + "/" + name, points.Select(mask)));
    list.push_back(std::move(s));
    PERCEPT_RETURN_IF_ERROR(ctx.Tick());
  }
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(dir + "/labelled.ply", labelled));
  const json doc = {{"method", method},
                    {"labels", method == "table_top"
                                   ? "0 unassigned, 1 table plane, 2.. objects (largest first)"
                               : method == "ground"  ? "1 ground, 2 objects"
                               : method == "min_cut" ? "1 object, 2 background"
                                                    : "0 unassigned, 1.. segments (largest first)"},
                    {"points", points.size()},
                    {"segments", list}};
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(dir + "/segments.json", doc.dump(2) + "\n"));
  ctx.AddOutput("segments", "segments");
  m["segments"] = segments.size();
  m["points"] = points.size();
  m["unassigned_points"] = points.size() - assigned;
  std::vector<size_t> sizes;
  for (const auto& s : segments) sizes.push_back(s.size());
  m["segment_sizes"] = sizes;
  spdlog::info("segment ({}): {} segments over {} points, {} unassigned", method, segments.size(),
               points.size(), points.size() - assigned);
  return WriteCloudOutput(ctx, labelled, "labelled.ply");
}

}  // namespace

pipeline::StageDef SegmentStage() {
  pipeline::StageDef def;
  def.type = "segment";
  def.module = "cloud";
  def.version = 1;
  def.summary =
      "Segments a cloud: table top (plane + objects), RANSAC or EM planes, Euclidean clusters, "
      "region growing on normals and curvature, min-cut from a seed, airborne ground";
  def.params = {
      ParamSpec::Enum("method", "table_top",
                      {"table_top", "planes", "em_planes", "euclidean", "region_growing", "min_cut",
                       "ground"})
          .Doc("table_top: dominant plane then clusters above it; planes: iterative RANSAC "
               "planes; em_planes: RANSAC planes refined by EM, parallel ones sharing a normal; "
               "euclidean: clusters of the whole cloud; region_growing: smooth surfaces "
               "split at edges (normals and curvature); min_cut: the object around a seed point "
               "(label 1) against the background (label 2); ground: bare earth of airborne LiDAR "
               "(label 1) and objects (label 2)"),
      ParamSpec::Double("plane_distance", 0.01).Range(1e-9, 1e6).Doc(
          "RANSAC plane inlier distance in metres"),
      ParamSpec::Int("plane_iterations", 1000).Range(1, 1e7).Doc("RANSAC trials per plane"),
      ParamSpec::Int("max_planes", 10).Range(1, 1000).Doc("planes, em_planes: the most extracted"),
      ParamSpec::Double("em_parallel_deg", 5.0).Range(0, 89.9).Doc(
          "em_planes: planes within this angle form a family sharing one normal"),
      ParamSpec::Int("em_iterations", 50).Range(1, 10000).Doc("em_planes: EM iterations at most"),
      ParamSpec::Double("cluster_tolerance", 0.02).Range(1e-9, 1e6).Doc(
          "points closer than this (metres) join one cluster"),
      ParamSpec::Int("min_cluster_size", 100).Range(1, 1e9).Doc(
          "smaller clusters (and planes, regions) are dropped"),
      ParamSpec::Int("max_cluster_size", 0).Range(0, 1e9).Doc(
          "larger clusters are dropped; 0: no limit"),
      ParamSpec::Int("region_k", 30).Range(3, 1000).Doc(
          "region_growing: neighbours per point for normals, curvature and growth"),
      ParamSpec::Double("region_max_angle_deg", 3.0).Range(1e-3, 89.9).Doc(
          "region_growing: a neighbour joins when its normal is within this angle"),
      ParamSpec::Double("region_max_curvature", 0.05).Range(1e-9, 1.0).Doc(
          "region_growing: joined points grow the region only below this surface variation "
          "(lambda0 / sum of eigenvalues; 1/3 is the largest)"),
      ParamSpec::DoubleList("min_cut_seed").Items(3, 3).Optional().Doc(
          "min_cut: a point [x, y, z] on the object (required)"),
      ParamSpec::Double("min_cut_radius", 0.1).Range(1e-9, 1e6).Doc(
          "min_cut: a little above the object's horizontal radius (metres)"),
      ParamSpec::Double("min_cut_sigma", 0.0).Range(0, 1e6).Doc(
          "min_cut: smoothness distance (metres); 0 = three times the median point spacing"),
      ParamSpec::Int("min_cut_k", 14).Range(2, 1000).Doc("min_cut: neighbours per point in the graph"),
      ParamSpec::Double("min_cut_source_weight", 0.8).Range(1e-9, 1e6).Doc(
          "min_cut: what any point costs as background (as foreground: its horizontal distance "
          "to the seed / min_cut_radius)"),
      ParamSpec::DoubleList("min_cut_up").Items(3, 3).Optional().Doc(
          "min_cut: the up axis [x, y, z] (unset: z); distances to the seed are measured across "
          "it"),
      ParamSpec::Double("min_height", 0.01).Range(0, 1e6).Doc(
          "table_top: object points lie at least this high above the table (metres)"),
      ParamSpec::Double("max_height", 1.0).Range(0, 1e6).Doc(
          "table_top: and at most this high"),
      ParamSpec::DoubleList("viewpoint").Items(3, 3).Optional().Doc(
          "table_top: the sensor position [x, y, z]; objects are on its side of the table "
          "(unset: the world origin, the camera of RGB-D frames)"),
      ParamSpec::Bool("inside_table_only", true).Doc(
          "table_top: keep only points above the table's convex outline"),
      ParamSpec::Double("ground_cell_size", 1.0).Range(1e-6, 1e6).Doc(
          "ground: grid cell in metres, about the point spacing"),
      ParamSpec::Double("ground_max_window", 18.0).Range(1e-6, 1e6).Doc(
          "ground: the largest opening radius in metres (above the largest building's half width)"),
      ParamSpec::Double("ground_slope", 0.15).Range(0, 100).Doc(
          "ground: terrain slope (rise over run) the opening tolerates"),
      ParamSpec::Double("ground_threshold", 0.45).Range(1e-6, 1e6).Doc(
          "ground: points this close (metres) above or below the terrain model are ground"),
      ParamSpec::Int("ground_truth_label", -1).Range(-1, 1e9).Doc(
          "ground: when >= 0 and the input has labels, the label of reference ground points; "
          "type I / II errors go to the metrics"),
  };
  def.inputs = {{"cloud", true, "the cloud to segment"}};
  def.outputs = {
      {"segments", "segments/: labelled.ply, segment_NNN.ply per segment, segments.json"},
      {"cloud", "labelled.ply: the input with a label per point"}};
  def.run = Run;
  def.validate = [](const json& p) {
    std::vector<std::pair<std::string, std::string>> errors;
    if (p["max_height"].get<double>() <= p["min_height"].get<double>()) {
      errors.emplace_back("max_height", "must exceed min_height");
    }
    const int64_t mx = p["max_cluster_size"], mn = p["min_cluster_size"];
    if (mx != 0 && mx < mn) errors.emplace_back("max_cluster_size", "is below min_cluster_size");
    if (p["method"] == "min_cut" && !(p.contains("min_cut_seed") && p["min_cut_seed"].is_array())) {
      errors.emplace_back("min_cut_seed", "is required by method min_cut: a point [x, y, z] on the object");
    }
    return errors;
  };
  return def;
}

}  // namespace percept::stages
