// PCL's side of tests/bench/recognition3d.sh: the recipe of PCL's
// correspondence-grouping tutorial, run as the reference for percept's 3D
// recognition pipeline.
//
//   recognition3d_pcl_bench --model M.pcd|.ply --scene S.pcd|.ply --out OUT.json
//       [--model-ss 0.01] [--scene-ss 0.03] [--rf-rad 0.015] [--descr-rad 0.02]
//       [--cg-size 0.01] [--cg-thresh 5] [--threads 0] [--normal-k 10]
//
// Recipe (PCL 1.13): both clouds are read as pcl::PointXYZ (a PLY mesh gives
// its vertices), NaN points removed; normals by NormalEstimationOMP from the
// normal-k nearest neighbours; keypoints by UniformSampling (model-ss on the
// model, scene-ss on the scene); SHOT352 by SHOTEstimationOMP at descr-rad
// with the full cloud as search surface; for every finite scene descriptor
// the nearest model descriptor (KdTreeFLANN), kept when its squared distance
// is < 0.25; GeometricConsistencyGrouping (cg-size, cg-thresh) of these
// correspondences. rf-rad (the tutorial's reference-frame radius) is only
// used by the tutorial's Hough grouping: it is accepted and recorded in the
// output, not used. --threads sets the OpenMP threads of the OMP classes
// (0 = all cores).
//
// Output: OUT.json (written to OUT.json.tmp, then renamed)
//   {"tool":"pcl-correspondence-grouping","pcl_version":...,"params":{...},
//    "model_keypoints":N,"scene_keypoints":N,"correspondences":N,
//    "time_s":{"normals","keypoints","descriptors","matching","grouping","total"},
//    "detections":[{"pose":[16, row-major, p_scene = pose * p_model],
//                   "correspondences":N}, ...]}
// and a one-line summary on stdout. Times: std::chrono::steady_clock, file
// reading excluded; total is the wall time from the start of the normals to
// the end of the grouping.
//
// Exit codes: 0 success, 1 runtime failure (unreadable or empty cloud, no
// keypoints, output not writable), 2 usage error.
#include <pcl/common/centroid.h>
#include <pcl/correspondence.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/shot_omp.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/uniform_sampling.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/pcl_config.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/recognition/cg/geometric_consistency.h>
// The project's PCL lookup (third_party_cmake/UsePCL.cmake) does not request
// the recognition component, so the grouping template is instantiated here
// from its implementation header instead of linking libpcl_recognition.
#include <pcl/recognition/impl/cg/geometric_consistency.hpp>

#include <Eigen/Core>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;
using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Normals = pcl::PointCloud<pcl::Normal>;
using Descriptors = pcl::PointCloud<pcl::SHOT352>;

constexpr const char* kUsage =
    "usage: recognition3d_pcl_bench --model M.pcd|.ply --scene S.pcd|.ply --out OUT.json\n"
    "         [--model-ss 0.01] [--scene-ss 0.03] [--rf-rad 0.015] [--descr-rad 0.02]\n"
    "         [--cg-size 0.01] [--cg-thresh 5] [--threads 0] [--normal-k 10]\n"
    "         [--model-normals-outward]\n";

struct Params {
  std::string model_path;
  std::string scene_path;
  std::string out_path;
  double model_ss = 0.01;
  double scene_ss = 0.03;
  double rf_rad = 0.015;
  double descr_rad = 0.02;
  double cg_size = 0.01;
  int cg_thresh = 5;
  int threads = 0;
  int normal_k = 10;
  // Not in the tutorial: PCL orients normals toward the origin, which suits
  // a model seen from one side (the milk) but flips about half the normals
  // of a complete model; this turns the model's away from its centroid.
  bool model_normals_outward = false;
};

// Thrown for runtime failures (exit 1); usage errors exit 2 directly.
struct RuntimeError {
  std::string message;
};

[[noreturn]] void UsageError(const std::string& message) {
  std::fprintf(stderr, "recognition3d_pcl_bench: %s\n%s", message.c_str(), kUsage);
  std::exit(2);
}

double ParsePositive(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  double value = 0.0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || !std::isfinite(value) || value <= 0.0)
    UsageError(flag + " needs a positive number, got '" + text + "'");
  return value;
}

int ParseInt(const std::string& flag, const std::string& text, int min_value) {
  std::size_t used = 0;
  long value = 0;
  try {
    value = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty() || value < min_value || value > 1000000000L)
    UsageError(flag + " needs an integer >= " + std::to_string(min_value) + ", got '" + text +
               "'");
  return static_cast<int>(value);
}

Params ParseArgs(int argc, char** argv) {
  Params p;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "-h" || flag == "--help") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    }
    if (flag.rfind("--", 0) != 0) UsageError("unexpected argument '" + flag + "'");
    if (flag == "--model-normals-outward") {
      p.model_normals_outward = true;
      continue;
    }
    static const char* const kKnown[] = {"--model",     "--scene",   "--out",       "--model-ss",
                                         "--scene-ss",  "--rf-rad",  "--descr-rad", "--cg-size",
                                         "--cg-thresh", "--threads", "--normal-k"};
    if (std::find(std::begin(kKnown), std::end(kKnown), flag) == std::end(kKnown))
      UsageError("unknown flag '" + flag + "'");
    if (i + 1 >= argc) UsageError(flag + " needs a value");
    const std::string value = argv[++i];
    if (flag == "--model") p.model_path = value;
    else if (flag == "--scene") p.scene_path = value;
    else if (flag == "--out") p.out_path = value;
    else if (flag == "--model-ss") p.model_ss = ParsePositive(flag, value);
    else if (flag == "--scene-ss") p.scene_ss = ParsePositive(flag, value);
    else if (flag == "--rf-rad") p.rf_rad = ParsePositive(flag, value);
    else if (flag == "--descr-rad") p.descr_rad = ParsePositive(flag, value);
    else if (flag == "--cg-size") p.cg_size = ParsePositive(flag, value);
    else if (flag == "--cg-thresh") p.cg_thresh = ParseInt(flag, value, 1);
    else if (flag == "--threads") p.threads = ParseInt(flag, value, 0);
    else if (flag == "--normal-k") p.normal_k = ParseInt(flag, value, 1);
  }
  if (p.model_path.empty()) UsageError("--model is required");
  if (p.scene_path.empty()) UsageError("--scene is required");
  if (p.out_path.empty()) UsageError("--out is required");
  return p;
}

std::string LowerExtension(const std::string& path) {
  const std::size_t dot = path.find_last_of('.');
  const std::size_t slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot + 1);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

bool HasXyzFields(const pcl::PCLPointCloud2& cloud) {
  int found = 0;
  for (const pcl::PCLPointField& f : cloud.fields)
    if (f.name == "x" || f.name == "y" || f.name == "z") ++found;
  return found == 3;
}

// Reads a .pcd or .ply file as XYZ points and removes the NaN ones.
Cloud::Ptr LoadCloud(const std::string& what, const std::string& path) {
  if (!std::ifstream(path, std::ios::binary).good())
    throw RuntimeError{what + " file '" + path + "' does not exist or cannot be opened"};
  const std::string ext = LowerExtension(path);
  Cloud::Ptr raw(new Cloud);
  int status = -1;
  if (ext == "pcd") {
    // PCL 1.13's PCDReader::read crashes on a file without a valid header
    // (e.g. a text file renamed .pcd): check the header first.
    pcl::PCLPointCloud2 header;
    pcl::PCDReader reader;
    if (reader.readHeader(path, header) != 0 || header.width * header.height == 0 ||
        !HasXyzFields(header))
      throw RuntimeError{what + " file '" + path + "' has no valid PCD header with x, y, z points"};
    status = pcl::io::loadPCDFile(path, *raw);
  } else if (ext == "ply") {
    status = pcl::io::loadPLYFile(path, *raw);
  } else {
    throw RuntimeError{what + " file '" + path + "' is neither .pcd nor .ply"};
  }
  if (status < 0) throw RuntimeError{what + " file '" + path + "' is not a readable point cloud"};
  Cloud::Ptr cloud(new Cloud);
  pcl::Indices kept;
  pcl::removeNaNFromPointCloud(*raw, *cloud, kept);
  if (cloud->empty()) throw RuntimeError{what + " file '" + path + "' has no finite points"};
  return cloud;
}

double Seconds(Clock::time_point begin, Clock::time_point end) {
  return std::chrono::duration<double>(end - begin).count();
}

void WriteJsonAtomically(const std::string& path, const nlohmann::json& doc) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out) throw RuntimeError{"cannot write '" + tmp + "'"};
    out << doc.dump(2) << "\n";
    out.flush();
    if (!out) throw RuntimeError{"cannot write '" + tmp + "'"};
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw RuntimeError{"cannot rename '" + tmp + "' to '" + path + "'"};
  }
}

int Run(const Params& p) {
  const Cloud::Ptr model = LoadCloud("model", p.model_path);
  const Cloud::Ptr scene = LoadCloud("scene", p.scene_path);
  const auto threads = static_cast<unsigned int>(p.threads);

  const Clock::time_point t_start = Clock::now();

  // Normals.
  Normals::Ptr model_normals(new Normals);
  Normals::Ptr scene_normals(new Normals);
  {
    pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne;
    ne.setNumberOfThreads(threads);
    ne.setKSearch(p.normal_k);
    ne.setInputCloud(model);
    ne.compute(*model_normals);
    if (p.model_normals_outward) {
      Eigen::Vector4f centroid;
      pcl::compute3DCentroid(*model, centroid);
      for (std::size_t i = 0; i < model->size(); ++i) {
        Eigen::Map<Eigen::Vector3f> n((*model_normals)[i].normal);
        if (n.dot((*model)[i].getVector3fMap() - centroid.head<3>()) < 0) n = -n;
      }
    }
    ne.setInputCloud(scene);
    ne.compute(*scene_normals);
  }
  const Clock::time_point t_normals = Clock::now();

  // Keypoints.
  Cloud::Ptr model_keypoints(new Cloud);
  Cloud::Ptr scene_keypoints(new Cloud);
  {
    pcl::UniformSampling<pcl::PointXYZ> us;
    us.setInputCloud(model);
    us.setRadiusSearch(p.model_ss);
    us.filter(*model_keypoints);
    us.setInputCloud(scene);
    us.setRadiusSearch(p.scene_ss);
    us.filter(*scene_keypoints);
  }
  const Clock::time_point t_keypoints = Clock::now();
  if (model_keypoints->empty()) throw RuntimeError{"no model keypoints ('" + p.model_path + "')"};
  if (scene_keypoints->empty()) throw RuntimeError{"no scene keypoints ('" + p.scene_path + "')"};

  // SHOT descriptors at the keypoints, the full clouds as search surface.
  Descriptors::Ptr model_descriptors(new Descriptors);
  Descriptors::Ptr scene_descriptors(new Descriptors);
  {
    pcl::SHOTEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::SHOT352> shot;
    shot.setNumberOfThreads(threads);
    shot.setRadiusSearch(p.descr_rad);
    shot.setInputCloud(model_keypoints);
    shot.setInputNormals(model_normals);
    shot.setSearchSurface(model);
    shot.compute(*model_descriptors);
    shot.setInputCloud(scene_keypoints);
    shot.setInputNormals(scene_normals);
    shot.setSearchSurface(scene);
    shot.compute(*scene_descriptors);
  }
  const Clock::time_point t_descriptors = Clock::now();

  // Model-scene correspondences: nearest model descriptor of each finite
  // scene descriptor, kept below a squared distance of 0.25.
  pcl::CorrespondencesPtr correspondences(new pcl::Correspondences);
  {
    pcl::KdTreeFLANN<pcl::SHOT352> match_search;
    match_search.setInputCloud(model_descriptors);
    pcl::Indices neighbour(1);
    std::vector<float> sqr_distance(1);
    for (std::size_t i = 0; i < scene_descriptors->size(); ++i) {
      const pcl::SHOT352& d = (*scene_descriptors)[i];
      if (!std::isfinite(d.descriptor[0])) continue;
      const int found = match_search.nearestKSearch(d, 1, neighbour, sqr_distance);
      if (found == 1 && sqr_distance[0] < 0.25f)
        correspondences->emplace_back(neighbour[0], static_cast<int>(i), sqr_distance[0]);
    }
  }
  const Clock::time_point t_matching = Clock::now();

  // Geometric consistency grouping.
  std::vector<Eigen::Matrix4f, Eigen::aligned_allocator<Eigen::Matrix4f>> poses;
  std::vector<pcl::Correspondences> clustered;
  {
    pcl::GeometricConsistencyGrouping<pcl::PointXYZ, pcl::PointXYZ> gc;
    gc.setGCSize(p.cg_size);
    gc.setGCThreshold(p.cg_thresh);
    gc.setInputCloud(model_keypoints);
    gc.setSceneCloud(scene_keypoints);
    gc.setModelSceneCorrespondences(correspondences);
    gc.recognize(poses, clustered);
  }
  const Clock::time_point t_end = Clock::now();

  nlohmann::json detections = nlohmann::json::array();
  for (std::size_t k = 0; k < poses.size(); ++k) {
    nlohmann::json pose = nlohmann::json::array();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) pose.push_back(static_cast<double>(poses[k](r, c)));
    detections.push_back({{"pose", pose},
                          {"correspondences", k < clustered.size() ? clustered[k].size() : 0}});
  }
  const double total = Seconds(t_start, t_end);
  nlohmann::json doc = {
      {"tool", "pcl-correspondence-grouping"},
      {"pcl_version", PCL_VERSION_PRETTY},
      {"params",
       {{"model", p.model_path},
        {"scene", p.scene_path},
        {"model_ss", p.model_ss},
        {"scene_ss", p.scene_ss},
        {"rf_rad", p.rf_rad},
        {"model_normals_outward", p.model_normals_outward},
        {"descr_rad", p.descr_rad},
        {"cg_size", p.cg_size},
        {"cg_thresh", p.cg_thresh},
        {"threads", p.threads},
        {"normal_k", p.normal_k},
        {"match_max_sqr_distance", 0.25}}},
      {"model_points", model->size()},
      {"scene_points", scene->size()},
      {"model_keypoints", model_keypoints->size()},
      {"scene_keypoints", scene_keypoints->size()},
      {"correspondences", correspondences->size()},
      {"time_s",
       {{"normals", Seconds(t_start, t_normals)},
        {"keypoints", Seconds(t_normals, t_keypoints)},
        {"descriptors", Seconds(t_keypoints, t_descriptors)},
        {"matching", Seconds(t_descriptors, t_matching)},
        {"grouping", Seconds(t_matching, t_end)},
        {"total", total}}},
      {"detections", detections}};
  WriteJsonAtomically(p.out_path, doc);

  std::printf(
      "recognition3d_pcl_bench: model_keypoints=%zu scene_keypoints=%zu correspondences=%zu "
      "instances=%zu total_s=%.3f out=%s\n",
      model_keypoints->size(), scene_keypoints->size(), correspondences->size(), poses.size(),
      total, p.out_path.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const Params params = ParseArgs(argc, argv);
  try {
    return Run(params);
  } catch (const RuntimeError& e) {
    std::fprintf(stderr, "recognition3d_pcl_bench: %s\n", e.message.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "recognition3d_pcl_bench: %s\n", e.what());
  }
  return 1;
}
