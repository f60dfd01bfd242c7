#include "percept/recognition3d/model_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "percept/core/strings.h"

namespace percept::recognition3d {
namespace {

namespace fs = std::filesystem;

std::string Extension(const std::string& path) {
  return ToLower(fs::path(path).extension().string());
}

bool IsMeshOnly(const std::string& ext) { return ext == ".obj" || ext == ".stl" || ext == ".off"; }

bool IsModelExtension(const std::string& ext) {
  return IsMeshOnly(ext) || ext == ".ply" || ext == ".pcd" || ext == ".xyz" || ext == ".txt";
}

}  // namespace

StatusOr<PointSet> LoadModelPoints(const std::string& path, cloud::Units units,
                                   std::vector<std::string>* warnings) {
  const std::string ext = Extension(path);
  std::error_code ec;
  if (!fs::exists(path, ec)) return NotFound(path + ": no such model file");
  if (IsMeshOnly(ext) || ext == ".ply") {
    auto mesh = cloud::ReadMesh(path, units);
    if (mesh.ok()) {
      size_t degenerate = 0;
      for (Eigen::Index t = 0; t < mesh->triangles.cols(); ++t) {
        const Eigen::Vector3d a = mesh->vertices.col(mesh->triangles(0, t));
        const Eigen::Vector3d b = mesh->vertices.col(mesh->triangles(1, t));
        const Eigen::Vector3d c = mesh->vertices.col(mesh->triangles(2, t));
        degenerate += !((b - a).cross(c - a).norm() > 0);
      }
      const double area = mesh->Area();
      if (!(area > 0)) {
        return FailedPrecondition(path + ": every one of the mesh's " +
                                  std::to_string(mesh->triangles.cols()) +
                                  " triangles is degenerate (zero area): nothing to sample");
      }
      if (degenerate > 0 && warnings) {
        warnings->push_back(path + ": " + std::to_string(degenerate) + " of " +
                            std::to_string(mesh->triangles.cols()) +
                            " triangles are degenerate (zero area) and were skipped");
      }
      // About (diameter / 200)^2 per point.
      const Eigen::Vector3d lo = mesh->vertices.rowwise().minCoeff();
      const Eigen::Vector3d hi = mesh->vertices.rowwise().maxCoeff();
      const double spacing = (hi - lo).norm() / 200;
      const double wanted = area / (spacing * spacing);
      const size_t count = static_cast<size_t>(std::clamp(wanted, 2e4, 5e5));
      return cloud::SampleMesh(*mesh, count, 0);
    }
    if (IsMeshOnly(ext)) return mesh.status();  // e.g. a mesh with no faces
    // A PLY without faces: a point cloud.
  }
  cloud::ReadCloudOptions options;
  options.units = units;
  return cloud::ReadCloud(path, options);
}

StatusOr<std::vector<std::string>> ModelFiles(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return NotFound(path + ": no such model file or folder");
  if (!fs::is_directory(path, ec)) return std::vector<std::string>{path};
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(path, ec)) {
    if (entry.is_regular_file() && IsModelExtension(Extension(entry.path().string()))) {
      files.push_back(entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    return NotFound(path + ": no model files (.ply .pcd .xyz .txt .obj .stl .off) in the folder");
  }
  return files;
}

nlohmann::json DetectionsJson(const RecognitionResult& result, const std::vector<Model>& models) {
  using nlohmann::json;
  auto one = [&](const Detection& d) {
    json pose = json::array();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) pose.push_back(d.pose(r, c));
    }
    const Verification& v = d.verification;
    return json{{"model", d.model},
                {"model_index", d.model_index},
                {"pose", pose},
                {"score", d.score},
                {"inliers", d.ransac_inliers},
                {"correspondences", d.correspondences},
                {"icp_fitness", d.icp_fitness},
                {"icp_rmse", d.icp_rmse},
                {"passed", d.passed},
                {"accepted", d.accepted},
                {"verification",
                 {{"model_points", v.model_points},
                  {"facing", v.facing},
                  {"supported", v.supported},
                  {"occluded", v.occluded},
                  {"violating", v.violating},
                  {"unseen", v.unseen},
                  {"support", v.support},
                  {"violation", v.violation},
                  {"mean_nn_distance", v.mean_nn_distance},
                  {"explained", v.explained},
                  {"clutter", v.clutter}}}};
  };
  json out;
  out["convention"] = "p_scene = pose * [p_model; 1]; pose is 4x4 row-major; metres";
  json model_list = json::array();
  for (const Model& m : models) {
    model_list.push_back({{"name", m.name},
                          {"diameter", m.diameter},
                          {"centroid", {m.centroid.x(), m.centroid.y(), m.centroid.z()}},
                          {"surface_points", m.surface.size()},
                          {"keypoints", m.keypoints.size()},
                          {"descriptors", m.descriptors.NumValid()}});
  }
  out["models"] = model_list;
  out["detections"] = json::array();
  for (const Detection& d : result.detections) out["detections"].push_back(one(d));
  out["rejected"] = json::array();
  for (const Detection& d : result.rejected) out["rejected"].push_back(one(d));
  out["scene"] = {{"points", result.scene_points},
                  {"keypoints", result.scene_keypoints},
                  {"descriptors", result.scene_descriptors}};
  out["correspondences"] = result.correspondences;
  out["warnings"] = result.warnings;
  out["time_s"] = {{"total", result.time_s},
                   {"scene", result.time_scene_s},
                   {"matching", result.time_match_s},
                   {"hypotheses", result.time_hypotheses_s},
                   {"verification", result.time_verify_s}};
  return out;
}

PointSet OverlayCloud(const PointSet& scene, const std::vector<Model>& models,
                      const std::vector<Detection>& detections) {
  static const uint8_t kColours[][3] = {{230, 25, 75},  {60, 180, 75},  {0, 130, 200},
                                        {245, 130, 48}, {145, 30, 180}, {70, 240, 240},
                                        {240, 50, 230}, {210, 245, 60}};
  size_t total = scene.size();
  for (const Detection& d : detections) {
    total += models[static_cast<size_t>(d.model_index)].surface.size();
  }
  PointSet out;
  out.origin = scene.origin;
  out.positions.resize(3, static_cast<Eigen::Index>(total));
  out.colors.resize(3, static_cast<Eigen::Index>(total));
  out.labels.resize(static_cast<Eigen::Index>(total));
  Eigen::Index k = 0;
  for (size_t i = 0; i < scene.size(); ++i, ++k) {
    out.positions.col(k) = scene.positions.col(static_cast<Eigen::Index>(i));
    out.colors.col(k).setConstant(160);
    out.labels(k) = 0;
  }
  for (size_t di = 0; di < detections.size(); ++di) {
    const Detection& d = detections[di];
    const PointSet& s = models[static_cast<size_t>(d.model_index)].surface;
    const Eigen::Matrix3d r = d.pose.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = d.pose.topRightCorner<3, 1>();
    const uint8_t* c = kColours[di % (sizeof(kColours) / sizeof(kColours[0]))];
    for (size_t i = 0; i < s.size(); ++i, ++k) {
      const Eigen::Vector3d world = r * s.World(i) + t;
      out.positions.col(k) = world - out.origin;
      out.colors.col(k) << c[0], c[1], c[2];
      out.labels(k) = static_cast<int>(di + 1);
    }
  }
  return out;
}

}  // namespace percept::recognition3d
