// keypoints_3d: a cloud -> keypoints/ (surface.ply: the cloud as described,
// voxel-downsampled, with normals facing the viewpoint; keypoints.ply: the
// keypoints, each with its surface index as its label).
// descriptors_3d: keypoints/ -> descriptors.bin (one local descriptor per
// keypoint; layout in docs/architecture.md) and descriptors.json (counts).
// The two halves of recognize_3d's scene side, for users who want the
// keypoints or descriptors themselves.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "percept/cloud/filter.h"
#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/core/atomic_file.h"
#include "percept/core/binary_io.h"
#include "percept/recognition3d/descriptors.h"
#include "percept/recognition3d/keypoints.h"
#include "percept/recognition3d/recognizer.h"
#include "recognition3d_stages_internal.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

constexpr char kDescriptorMagic[8] = {'P', 'R', 'C', 'P', 'T', 'D', '3', 'D'};

Status RunKeypoints(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  cloud::ReadCloudOptions read;
  PERCEPT_ASSIGN_OR_RETURN(PointSet points, cloud::ReadCloud(ctx.InputPath("cloud"), read));
  if (points.empty()) return FailedPrecondition("keypoints_3d: the cloud has no finite point");
  const double diameter = recognition3d::CloudDiameter(points);
  const double voxel = p["voxel"].get<double>() > 0 ? p["voxel"].get<double>() : diameter / 100;
  PERCEPT_ASSIGN_OR_RETURN(PointSet surface, cloud::VoxelDownsample(points, voxel));
  if (!surface.HasNormals()) {
    cloud::NormalOptions no;
    no.k = static_cast<int>(p["normal_neighbors"]);
    no.viewpoint = pipeline::Vec3(p["viewpoint"]);
    no.threads = ctx.threads();
    PERCEPT_RETURN_IF_ERROR(cloud::EstimateNormals(&surface, no));
    surface = cloud::RemoveNonFinite(surface);
  }
  recognition3d::KeypointOptions ko;
  PERCEPT_ASSIGN_OR_RETURN(ko.method, recognition3d::KeypointMethodFromName(p["method"]));
  ko.radius = p["radius"].get<double>() > 0 ? p["radius"].get<double>() : diameter / 20;
  ko.threads = ctx.threads();
  PERCEPT_ASSIGN_OR_RETURN(const std::vector<int> keypoints,
                           recognition3d::DetectKeypoints(surface, ko));
  PointSet kp;
  kp.origin = surface.origin;
  kp.positions.resize(3, static_cast<Eigen::Index>(keypoints.size()));
  kp.normals.resize(3, kp.positions.cols());
  kp.labels.resize(kp.positions.cols());
  for (size_t k = 0; k < keypoints.size(); ++k) {
    const Eigen::Index i = static_cast<Eigen::Index>(k);
    kp.positions.col(i) = surface.positions.col(keypoints[k]);
    kp.normals.col(i) = surface.normals.col(keypoints[k]);
    kp.labels(i) = keypoints[k];
  }
  const std::string dir = ctx.output_dir() + "/keypoints";
  std::filesystem::create_directories(dir);
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(dir + "/surface.ply", surface));
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(dir + "/keypoints.ply", kp));
  ctx.AddOutput("keypoints", "keypoints");
  auto& m = ctx.metrics();
  m["method"] = recognition3d::KeypointMethodName(ko.method);
  m["radius"] = ko.radius;
  m["voxel"] = voxel;
  m["surface_points"] = surface.size();
  m["keypoints"] = keypoints.size();
  spdlog::info("keypoints_3d: {} {} keypoints on {} surface points", keypoints.size(),
               recognition3d::KeypointMethodName(ko.method), surface.size());
  return Status::Ok();
}

Status RunDescriptors(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  const std::string dir = ctx.InputPath("keypoints");
  cloud::ReadCloudOptions read;
  read.drop_non_finite = false;
  PERCEPT_ASSIGN_OR_RETURN(const PointSet surface, cloud::ReadCloud(dir + "/surface.ply", read));
  PERCEPT_ASSIGN_OR_RETURN(const PointSet kp, cloud::ReadCloud(dir + "/keypoints.ply", read));
  if (!kp.HasLabels() || !surface.HasNormals()) {
    return FailedPrecondition("descriptors_3d: " + dir +
                              " is not a keypoints_3d output (keypoints need their surface index "
                              "labels, the surface its normals)");
  }
  std::vector<int> keypoints(static_cast<size_t>(kp.labels.size()));
  for (Eigen::Index i = 0; i < kp.labels.size(); ++i) {
    keypoints[static_cast<size_t>(i)] = kp.labels(i);
    if (kp.labels(i) < 0 || kp.labels(i) >= static_cast<int>(surface.size())) {
      return FailedPrecondition("descriptors_3d: keypoint " + std::to_string(i) + " of " + dir +
                                "/keypoints.ply names surface point " +
                                std::to_string(kp.labels(i)) + ", outside the surface");
    }
  }
  recognition3d::DescriptorOptions dop;
  PERCEPT_ASSIGN_OR_RETURN(dop.type, recognition3d::DescriptorTypeFromName(p["descriptor"]));
  dop.radius = p["radius"].get<double>() > 0 ? p["radius"].get<double>()
                                              : recognition3d::CloudDiameter(surface) / 5;
  dop.threads = ctx.threads();
  PERCEPT_ASSIGN_OR_RETURN(const recognition3d::Descriptors d,
                           recognition3d::ComputeDescriptors(surface, keypoints, dop));
  BinaryWriter w;
  w.PutBytes(kDescriptorMagic, sizeof(kDescriptorMagic));
  w.Put<uint32_t>(1);  // version
  w.Put<uint32_t>(static_cast<uint32_t>(dop.type));
  w.Put<uint32_t>(static_cast<uint32_t>(d.values.rows()));
  w.Put<uint64_t>(d.size());
  for (size_t k = 0; k < d.size(); ++k) {
    const Eigen::Vector3d x = surface.World(static_cast<size_t>(keypoints[k]));
    for (int a = 0; a < 3; ++a) w.Put<double>(x(a));
    w.Put<uint8_t>(d.valid[k] ? 1 : 0);
    for (Eigen::Index b = 0; b < d.values.rows(); ++b) w.Put<float>(d.values(b, static_cast<Eigen::Index>(k)));
  }
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir() + "/descriptors.bin", w.data()));
  json summary = {{"descriptor", recognition3d::DescriptorTypeName(dop.type)},
                  {"bins", d.values.rows()},
                  {"radius", dop.radius},
                  {"keypoints", d.size()},
                  {"valid", d.NumValid()}};
  PERCEPT_RETURN_IF_ERROR(
      WriteFileAtomic(ctx.output_dir() + "/descriptors.json", summary.dump(2) + "\n"));
  ctx.AddOutput("descriptors", "descriptors.bin");
  ctx.metrics() = summary;
  spdlog::info("descriptors_3d: {} {} descriptors ({} valid)", d.size(),
               recognition3d::DescriptorTypeName(dop.type), d.NumValid());
  return Status::Ok();
}

}  // namespace

pipeline::StageDef Keypoints3dStage() {
  pipeline::StageDef def;
  def.type = "keypoints_3d";
  def.module = "recognition3d";
  def.version = 1;
  def.summary = "3D keypoints of a cloud: uniform, ISS, LSP or Harris 3D, on its surface with normals";
  def.params = {
      ParamSpec::Enum("method", "uniform", {"uniform", "iss", "lsp", "harris"}).Doc(
          "uniform sampling, intrinsic shape signatures, local surface patches or Harris 3D"),
      ParamSpec::Double("radius", 0).Range(0, 1e3).Doc(
          "cell (uniform) or salient radius in metres; 0: the cloud's diameter / 20"),
      ParamSpec::Double("voxel", 0).Range(0, 1e3).Doc(
          "the surface described: the cloud downsampled to this (metres); 0: diameter / 100"),
      ParamSpec::Int("normal_neighbors", 10).Range(3, 1000).Doc(
          "kNN normals when the cloud has none"),
      ParamSpec::DoubleList("viewpoint")
          .Items(3, 3)
          .Default(json::array({0.0, 0.0, 0.0}))
          .Doc("normals face this point (the sensor, scene coordinates; default the origin)"),
  };
  def.inputs = {{"cloud", true, "the cloud (load_cloud / filter)"}};
  def.outputs = {{"keypoints", "keypoints/: surface.ply and keypoints.ply (label = surface index)"}};
  def.run = RunKeypoints;
  return def;
}

pipeline::StageDef Descriptors3dStage() {
  pipeline::StageDef def;
  def.type = "descriptors_3d";
  def.module = "recognition3d";
  def.version = 2;  // 2: our SHOT (PCL's within 1e-6)
  def.summary = "Local 3D descriptors at keypoints: SHOT, FPFH, spin images, PFH or 3D shape context";
  def.params = {
      ParamSpec::Enum("descriptor", "shot", {"shot", "fpfh", "spin", "pfh", "3dsc"}).Doc(
          "SHOT (352), FPFH (33), spin images (153), PFH (125) or 3D shape context (1960)"),
      ParamSpec::Double("radius", 0).Range(0, 1e3).Doc(
          "support radius in metres; 0: the surface's diameter / 5"),
  };
  def.inputs = {{"keypoints", true, "keypoints_3d's output"}};
  def.outputs = {{"descriptors", "descriptors.bin (docs/architecture.md) and descriptors.json"}};
  def.run = RunDescriptors;
  return def;
}

}  // namespace percept::stages
