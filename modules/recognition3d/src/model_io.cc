#include "percept/recognition3d/model_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/binary_io.h"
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

StatusOr<std::vector<Model>> BuildModels(const std::vector<std::string>& files, cloud::Units units,
                                         const ModelOptions& options,
                                         std::vector<std::string>* warnings) {
  // One scene is described once for all models, so they share their
  // lengths: those left at 0 follow the largest diameter of the set.
  std::vector<PointSet> points;
  double diameter = 0;
  for (const std::string& file : files) {
    PERCEPT_ASSIGN_OR_RETURN(PointSet p, LoadModelPoints(file, units, warnings));
    diameter = std::max(diameter, CloudDiameter(p));
    points.push_back(std::move(p));
  }
  ModelOptions shared = options;
  if (diameter > 0) {
    if (shared.voxel == 0) shared.voxel = diameter / 100;
    if (shared.keypoint_radius == 0) shared.keypoint_radius = diameter / 20;
    if (shared.descriptor_radius == 0) shared.descriptor_radius = diameter / 5;
  }
  std::vector<Model> models;
  for (size_t i = 0; i < files.size(); ++i) {
    auto model = BuildModel(fs::path(files[i]).stem().string(), points[i], shared);
    if (!model.ok()) return model.status().WithContext(files[i]);
    models.push_back(std::move(*model));
  }
  return models;
}

Status CheckLibraryModel(const Model& model, const ModelOptions& requested) {
  std::string differs;
  auto add = [&](const std::string& what) { differs += (differs.empty() ? "" : ", ") + what; };
  if (requested.descriptor != model.options.descriptor) {
    add(std::string("descriptor ") + DescriptorTypeName(model.options.descriptor) + " (asked: " +
        DescriptorTypeName(requested.descriptor) + ")");
  }
  if (requested.keypoints != model.options.keypoints) {
    add(std::string("keypoints ") + KeypointMethodName(model.options.keypoints) + " (asked: " +
        KeypointMethodName(requested.keypoints) + ")");
  }
  auto length = [&](const char* name, double asked, double built) {
    if (asked != 0 && std::abs(asked - built) > 1e-12 * std::max(1.0, built)) {
      add(std::string(name) + " " + FormatNumber(built) + " (asked: " + FormatNumber(asked) + ")");
    }
  };
  length("model_voxel", requested.voxel, model.options.voxel);
  length("keypoint_radius", requested.keypoint_radius, model.options.keypoint_radius);
  length("descriptor_radius", requested.descriptor_radius, model.options.descriptor_radius);
  if (differs.empty()) return Status::Ok();
  return FailedPrecondition("model '" + model.name + "' of the library was built with other parameters: " +
                            differs + "; ask for what it was built with, or rebuild it with "
                            "`percept train-3d`");
}

nlohmann::json DetectionsJson(const RecognitionResult& result, const std::vector<Model>& models) {
  using nlohmann::json;
  auto one = [&](const Detection& d) {
    json pose = json::array();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) pose.push_back(d.pose(r, c));
    }
    const Verification& v = d.verification;
    json j{{"model", d.model},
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
    if (d.view >= 0) {  // the global strategy: which rendered view matched
      j["view"] = d.view;
      j["descriptor_distance"] = d.descriptor_distance;
    }
    return j;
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
                          {"descriptors", m.descriptors.NumValid()},
                          {"views", m.views.size()}});
  }
  out["models"] = model_list;
  out["detections"] = json::array();
  for (const Detection& d : result.detections) out["detections"].push_back(one(d));
  out["rejected"] = json::array();
  for (const Detection& d : result.rejected) out["rejected"].push_back(one(d));
  out["scene"] = {{"points", result.scene_points},
                  {"keypoints", result.scene_keypoints},
                  {"descriptors", result.scene_descriptors},
                  {"clusters", result.scene_clusters}};
  out["correspondences"] = result.correspondences;
  out["warnings"] = result.warnings;
  out["time_s"] = {{"total", result.time_s},
                   {"scene", result.time_scene_s},
                   {"matching", result.time_match_s},
                   {"hypotheses", result.time_hypotheses_s},
                   {"verification", result.time_verify_s}};
  return out;
}

namespace {
constexpr char kMagic[8] = {'P', 'R', 'C', 'P', 'T', '3', 'D', 'L'};
}  // namespace

bool IsModelLibrary(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  in.read(magic, 8);
  return in.gcount() == 8 && std::equal(magic, magic + 8, kMagic);
}

Status WriteModelLibrary(const std::string& path, const std::vector<Model>& models) {
  BinaryWriter w;
  w.PutBytes(kMagic, 8);
  w.Put<uint32_t>(kModelLibraryVersion);
  w.Put<uint32_t>(static_cast<uint32_t>(models.size()));
  for (const Model& m : models) {
    w.PutString(m.name);
    w.Put<uint32_t>(static_cast<uint32_t>(m.options.descriptor));
    w.Put<uint32_t>(static_cast<uint32_t>(m.options.keypoints));
    w.Put<double>(m.options.voxel);
    w.Put<double>(m.options.keypoint_radius);
    w.Put<double>(m.options.descriptor_radius);
    w.Put<double>(m.options.min_surface_variation);
    w.Put<int32_t>(m.options.normal_neighbors);
    w.Put<double>(m.diameter);
    for (int a = 0; a < 3; ++a) w.Put<double>(m.centroid(a));
    for (int a = 0; a < 3; ++a) w.Put<double>(m.surface.origin(a));
    const auto n = static_cast<uint64_t>(m.surface.size());
    w.Put<uint64_t>(n);
    w.PutBytes(m.surface.positions.data(), n * 3 * sizeof(double));
    w.PutBytes(m.surface.normals.data(), n * 3 * sizeof(float));
    w.Put<uint64_t>(m.keypoints.size());
    for (int k : m.keypoints) w.Put<int32_t>(k);
    w.Put<uint32_t>(static_cast<uint32_t>(m.descriptors.values.rows()));
    for (char v : m.descriptors.valid) w.Put<uint8_t>(static_cast<uint8_t>(v));
    w.PutBytes(m.descriptors.values.data(),
               static_cast<size_t>(m.descriptors.values.size()) * sizeof(float));
    w.Put<uint32_t>(static_cast<uint32_t>(m.descriptors.frames.cols() > 0 ? 9 : 0));
    w.PutBytes(m.descriptors.frames.data(),
               static_cast<size_t>(m.descriptors.frames.size()) * sizeof(float));
    // The global strategy's views (version 2).
    w.Put<uint32_t>(static_cast<uint32_t>(m.views.size()));
    if (m.views.empty()) continue;
    w.Put<uint32_t>(static_cast<uint32_t>(m.view_descriptor));
    w.Put<int32_t>(m.view_options.subdivisions);
    w.Put<double>(m.view_options.distance);
    w.Put<double>(m.view_options.pixel);
    for (size_t v = 0; v < m.views.size(); ++v) {
      const ModelView& view = m.views[v];
      w.PutBytes(view.cam_from_model.data(), 16 * sizeof(double));
      w.PutBytes(view.camera.data(), 3 * sizeof(double));
      w.Put<uint8_t>(m.view_valid[v] ? 1 : 0);
      w.Put<uint64_t>(view.visible.size());
      for (int i : view.visible) w.Put<int32_t>(i);
    }
    w.Put<uint32_t>(static_cast<uint32_t>(m.view_descriptors.rows()));
    w.Put<uint64_t>(static_cast<uint64_t>(m.view_descriptors.cols()));
    for (int v : m.view_descriptor_view) w.Put<int32_t>(v);
    w.PutBytes(m.view_descriptors.data(), static_cast<size_t>(m.view_descriptors.size()) * sizeof(float));
    w.PutBytes(m.view_descriptor_centroids.data(),
               static_cast<size_t>(m.view_descriptor_centroids.size()) * sizeof(float));
    w.PutBytes(m.view_descriptor_normals.data(),
               static_cast<size_t>(m.view_descriptor_normals.size()) * sizeof(float));
  }
  return WriteFileAtomic(path, w.data());
}

namespace {

// A library model's views (WriteModelLibrary): none, or the descriptor, view
// options, cameras and visible points (indices below the n surface points),
// and the descriptor columns with their views.
Status ReadViews(BinaryReader* r, uint64_t n, Model* m) {
  uint32_t count = 0;
  PERCEPT_RETURN_IF_ERROR(r->Get(&count, "the view count"));
  if (count == 0) return Status::Ok();
  PERCEPT_RETURN_IF_ERROR(r->CheckCount(count, 16 * sizeof(double), "views"));
  uint32_t type = 0;
  const size_t type_at = r->offset();
  PERCEPT_RETURN_IF_ERROR(r->Get(&type, "the view descriptor"));
  if (type > 2) return r->Error(type_at, "expected a view descriptor 0-2, got " + std::to_string(type));
  m->view_descriptor = static_cast<GlobalDescriptorType>(type);
  PERCEPT_RETURN_IF_ERROR(r->Get(&m->view_options.subdivisions, "the view subdivisions"));
  PERCEPT_RETURN_IF_ERROR(r->Get(&m->view_options.distance, "the view distance"));
  PERCEPT_RETURN_IF_ERROR(r->Get(&m->view_options.pixel, "the view pixel"));
  m->views.resize(count);
  m->view_valid.resize(count);
  for (uint32_t v = 0; v < count; ++v) {
    ModelView& view = m->views[v];
    PERCEPT_RETURN_IF_ERROR(r->GetBytes(view.cam_from_model.data(), 16 * sizeof(double), "a view pose"));
    PERCEPT_RETURN_IF_ERROR(r->GetBytes(view.camera.data(), 3 * sizeof(double), "a view camera"));
    uint8_t valid = 0;
    PERCEPT_RETURN_IF_ERROR(r->Get(&valid, "a view validity flag"));
    m->view_valid[v] = valid ? 1 : 0;
    uint64_t visible = 0;
    PERCEPT_RETURN_IF_ERROR(r->Get(&visible, "the visible point count"));
    PERCEPT_RETURN_IF_ERROR(r->CheckCount(visible, sizeof(int32_t), "visible points"));
    view.visible.resize(visible);
    const std::string points = "the " + std::to_string(n) + " points";
    for (uint64_t k = 0; k < visible; ++k)
      PERCEPT_RETURN_IF_ERROR(r->GetIndex(&view.visible[k], n, "a visible point", points));
  }
  uint32_t rows = 0;
  uint64_t cols = 0;
  const size_t rows_at = r->offset();
  PERCEPT_RETURN_IF_ERROR(r->Get(&rows, "the view descriptor size"));
  if (static_cast<int>(rows) != GlobalDescriptorSize(m->view_descriptor)) {
    return r->Error(rows_at, std::string("expected the bin count of ") +
                                 GlobalDescriptorTypeName(m->view_descriptor) + ", got " +
                                 std::to_string(rows));
  }
  PERCEPT_RETURN_IF_ERROR(r->Get(&cols, "the view descriptor count"));
  PERCEPT_RETURN_IF_ERROR(
      r->CheckCount(cols, sizeof(int32_t) + (rows + 6) * sizeof(float), "view descriptors"));
  m->view_descriptor_view.resize(cols);
  for (uint64_t c = 0; c < cols; ++c) {
    PERCEPT_RETURN_IF_ERROR(
        r->GetIndex(&m->view_descriptor_view[c], count, "a descriptor's view", std::to_string(count)));
  }
  m->view_descriptors.resize(rows, static_cast<Eigen::Index>(cols));
  m->view_descriptor_centroids.resize(3, static_cast<Eigen::Index>(cols));
  m->view_descriptor_normals.resize(3, static_cast<Eigen::Index>(cols));
  PERCEPT_RETURN_IF_ERROR(
      r->GetBytes(m->view_descriptors.data(), cols * rows * sizeof(float), "view descriptors"));
  PERCEPT_RETURN_IF_ERROR(r->GetBytes(m->view_descriptor_centroids.data(), cols * 3 * sizeof(float),
                                      "view descriptor centroids"));
  return r->GetBytes(m->view_descriptor_normals.data(), cols * 3 * sizeof(float),
                     "view descriptor normals");
}

}  // namespace

Status CheckLibraryViews(const Model& model, GlobalDescriptorType type, const ViewOptions& views) {
  if (model.views.empty()) return Status::Ok();
  if (model.view_descriptor == type && model.view_options.subdivisions == views.subdivisions) {
    return Status::Ok();
  }
  return FailedPrecondition(
      "library model '" + model.name + "' holds " + std::to_string(model.views.size()) + " " +
      GlobalDescriptorTypeName(model.view_descriptor) + " views (subdivisions " +
      std::to_string(model.view_options.subdivisions) + "), not the requested " +
      GlobalDescriptorTypeName(type) + " (subdivisions " + std::to_string(views.subdivisions) +
      "): rebuild it with `percept train-3d --global-descriptor " + GlobalDescriptorTypeName(type) +
      " --view-subdivisions " + std::to_string(views.subdivisions) + "`, or give the model files");
}

StatusOr<std::vector<Model>> ReadModelLibrary(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string data, ReadFile(path));
  BinaryReader r(path, data);
  char magic[8] = {};
  PERCEPT_RETURN_IF_ERROR(r.GetBytes(magic, 8, "the magic bytes PRCPT3DL"));
  if (!std::equal(magic, magic + 8, kMagic)) {
    return r.Error(0, "expected a percept model library (magic PRCPT3DL, from `percept train-3d`)");
  }
  uint32_t version = 0, count = 0;
  PERCEPT_RETURN_IF_ERROR(r.Get(&version, "the library version"));
  if (version != kModelLibraryVersion) {
    return r.Error(8, "library version " + std::to_string(version) + "; this percept reads version " +
                          std::to_string(kModelLibraryVersion) +
                          ": rebuild it with `percept train-3d`");
  }
  PERCEPT_RETURN_IF_ERROR(r.Get(&count, "the model count"));
  PERCEPT_RETURN_IF_ERROR(r.CheckCount(count, 64, "models"));
  std::vector<Model> models(count);
  for (Model& m : models) {
    PERCEPT_RETURN_IF_ERROR(r.GetString(&m.name, "a model name"));
    uint32_t descriptor = 0, keypoints = 0;
    const size_t type_at = r.offset();
    PERCEPT_RETURN_IF_ERROR(r.Get(&descriptor, "the descriptor type"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&keypoints, "the keypoint method"));
    if (descriptor > 4 || keypoints > 3) {
      return r.Error(type_at, "expected a descriptor type 0-4 and a keypoint method 0-3, got " +
                                  std::to_string(descriptor) + " and " + std::to_string(keypoints));
    }
    m.options.descriptor = static_cast<DescriptorType>(descriptor);
    m.options.keypoints = static_cast<KeypointMethod>(keypoints);
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.options.voxel, "the voxel"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.options.keypoint_radius, "the keypoint radius"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.options.descriptor_radius, "the descriptor radius"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.options.min_surface_variation, "the surface variation"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.options.normal_neighbors, "the normal neighbours"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&m.diameter, "the diameter"));
    for (int a = 0; a < 3; ++a) PERCEPT_RETURN_IF_ERROR(r.Get(&m.centroid(a), "the centroid"));
    for (int a = 0; a < 3; ++a) PERCEPT_RETURN_IF_ERROR(r.Get(&m.surface.origin(a), "the origin"));
    uint64_t n = 0;
    PERCEPT_RETURN_IF_ERROR(r.Get(&n, "the point count"));
    PERCEPT_RETURN_IF_ERROR(r.CheckCount(n, 3 * sizeof(double) + 3 * sizeof(float), "points"));
    m.surface.positions.resize(3, static_cast<Eigen::Index>(n));
    m.surface.normals.resize(3, static_cast<Eigen::Index>(n));
    PERCEPT_RETURN_IF_ERROR(r.GetBytes(m.surface.positions.data(), n * 3 * sizeof(double), "positions"));
    PERCEPT_RETURN_IF_ERROR(r.GetBytes(m.surface.normals.data(), n * 3 * sizeof(float), "normals"));
    uint64_t nk = 0;
    PERCEPT_RETURN_IF_ERROR(r.Get(&nk, "the keypoint count"));
    PERCEPT_RETURN_IF_ERROR(r.CheckCount(nk, sizeof(int32_t) + 1, "keypoints"));
    m.keypoints.resize(nk);
    const std::string points = "the " + std::to_string(n) + " points";
    for (uint64_t k = 0; k < nk; ++k)
      PERCEPT_RETURN_IF_ERROR(r.GetIndex(&m.keypoints[k], n, "a keypoint index", points));
    uint32_t bins = 0;
    const size_t bins_at = r.offset();
    PERCEPT_RETURN_IF_ERROR(r.Get(&bins, "the descriptor size"));
    DescriptorOptions dop;
    dop.type = m.options.descriptor;
    if (bins == 0 || (m.options.descriptor != DescriptorType::kSpin &&
                      static_cast<int>(bins) != DescriptorSize(dop))) {
      return r.Error(bins_at, std::string("expected the bin count of ") +
                                  DescriptorTypeName(m.options.descriptor) + ", got " +
                                  std::to_string(bins));
    }
    m.descriptors.type = m.options.descriptor;
    m.descriptors.valid.resize(nk);
    for (uint64_t k = 0; k < nk; ++k) {
      uint8_t v = 0;
      PERCEPT_RETURN_IF_ERROR(r.Get(&v, "a validity flag"));
      m.descriptors.valid[k] = v ? 1 : 0;
    }
    PERCEPT_RETURN_IF_ERROR(r.CheckCount(nk, bins * sizeof(float), "descriptors"));
    m.descriptors.values.resize(bins, static_cast<Eigen::Index>(nk));
    PERCEPT_RETURN_IF_ERROR(
        r.GetBytes(m.descriptors.values.data(), nk * bins * sizeof(float), "descriptor values"));
    uint32_t frame_rows = 0;
    const size_t frames_at = r.offset();
    PERCEPT_RETURN_IF_ERROR(r.Get(&frame_rows, "the frame rows"));
    if (frame_rows != 0 && frame_rows != 9) {
      return r.Error(frames_at, "expected 0 or 9 frame rows, got " + std::to_string(frame_rows));
    }
    if (frame_rows == 9) {
      m.descriptors.frames.resize(9, static_cast<Eigen::Index>(nk));
      PERCEPT_RETURN_IF_ERROR(
          r.GetBytes(m.descriptors.frames.data(), nk * 9 * sizeof(float), "frames"));
    }
    PERCEPT_RETURN_IF_ERROR(ReadViews(&r, n, &m));
  }
  PERCEPT_RETURN_IF_ERROR(r.ExpectEnd());
  return models;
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
