// Recognition on the real scenes of ../shared/datasets/3d/recognition (read
// its README): PCL's milk carton in its Kinect scene (exact ground truth),
// and two real bunny scans standing on a plane (known poses).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "percept/cloud/filter.h"
#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"
#include "percept/recognition3d/recognizer.h"

namespace percept::recognition3d {
namespace {

const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/3d/recognition";
const std::string kBunny = std::string(PERCEPT_SHARED_DATASETS) + "/3d/bunny";

void Print(const RecognitionResult& r, const Eigen::Matrix4d& truth = Eigen::Matrix4d::Identity()) {
  std::printf("scene %zu points, %zu keypoints, %zu descriptors; %.3f s (scene %.3f, match %.3f, "
              "hypotheses %.3f, verify %.3f)\n",
              r.scene_points, r.scene_keypoints, r.scene_descriptors, r.time_s, r.time_scene_s,
              r.time_match_s, r.time_hypotheses_s, r.time_verify_s);
  for (size_t i = 0; i < r.correspondences.size(); ++i) {
    std::printf("  model %zu: %zu correspondences\n", i, r.correspondences[i]);
  }
  auto show = [&](const char* what, const Detection& d) {
    const Verification& v = d.verification;
    std::printf("  %s err %.1f deg %.3f m %s score %.3f corr %zu ransac %zu icp %.3f facing %zu sup %zu occ %zu "
                "viol %zu unseen %zu expl %zu clutter %zu nn %.5f\n",
                what, cloud::RotationErrorDeg(d.pose, truth), cloud::TranslationError(d.pose, truth), d.model.c_str(), d.score, d.correspondences, d.ransac_inliers, d.icp_fitness,
                v.facing, v.supported, v.occluded, v.violating, v.unseen, v.explained, v.clutter,
                v.mean_nn_distance);
  };
  for (const auto& d : r.detections) show("ACCEPT", d);
  for (const auto& d : r.rejected) show("reject", d);
}

// PCL's milk carton, its Kinect scene and the ground-truth pose; false
// (the failure reported) when a file cannot be read.
struct Milk {
  PointSet model, scene;
  Eigen::Matrix4d truth = Eigen::Matrix4d::Identity();
};
bool LoadMilk(const std::string& dir, Milk* milk) {
  auto model = cloud::ReadCloud(dir + "/milk.pcd");
  auto scene = cloud::ReadCloud(dir + "/milk_cartoon_all_small_clorox.pcd");
  auto truth = cloud::ReadTransform(dir + "/gt_milk_to_scene.txt");
  for (const Status& s : {model.status(), scene.status(), truth.status()}) {
    EXPECT_TRUE(s.ok()) << s.ToString();
    if (!s.ok()) return false;
  }
  milk->model = std::move(model).value();
  milk->scene = std::move(scene).value();
  milk->truth = *truth;
  return true;
}

TEST(RecognitionData, MilkCartonInItsKinectScene) {
  const std::string dir = kData + "/pcl-correspondence-grouping";
  if (!std::filesystem::exists(dir + "/milk.pcd")) {
    GTEST_SKIP() << "shared dataset not found: " << dir;
  }
  Milk milk;
  ASSERT_TRUE(LoadMilk(dir, &milk));
  ModelOptions mopt;
  auto model = BuildModel("milk", milk.model, mopt);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  std::printf("model: %zu points, %zu keypoints, %zu valid descriptors, diameter %.4f m\n",
              model->surface.size(), model->keypoints.size(), model->descriptors.NumValid(),
              model->diameter);
  RecognitionOptions ropt;
  auto result = Recognize(milk.scene, {*model}, ropt);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  Print(*result, milk.truth);
  // One carton, and nothing else (the carton's flat faces would match the
  // walls and the table: keypoints on flat patches are dropped).
  ASSERT_GE(result->detections.size(), 1u);
  EXPECT_EQ(result->detections.size(), 1u);
  const Detection& d = result->detections[0];
  const double rot = cloud::RotationErrorDeg(d.pose, milk.truth);
  const double trans = CentreError(d.pose, milk.truth, model->centroid);
  std::printf("milk: rotation error %.4f deg, error at the centroid %.5f m\n", rot, trans);
  // The goal: within 2 degrees and 5 mm.
  EXPECT_LT(rot, 2.0);
  EXPECT_LT(trans, 0.005);
}

// The same scene by the global strategy: the TableTop clusters of the
// Kinect scene, VFH against 42 rendered views of the carton.
TEST(RecognitionData, MilkCartonByTheGlobalStrategy) {
  const std::string dir = kData + "/pcl-correspondence-grouping";
  if (!std::filesystem::exists(dir + "/milk.pcd")) {
    GTEST_SKIP() << "shared dataset not found: " << dir;
  }
  Milk milk;
  ASSERT_TRUE(LoadMilk(dir, &milk));
  auto model = BuildModel("milk", milk.model, ModelOptions());
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  ASSERT_TRUE(BuildModelViews(&*model, ViewOptions(), GlobalDescriptorType::kVfh).ok());
  RecognitionOptions ropt;
  ropt.strategy = RecognitionOptions::Strategy::kGlobal;
  auto result = Recognize(milk.scene, {*model}, ropt);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  std::printf("global: %zu clusters described\n", result->scene_clusters);
  Print(*result, milk.truth);
  ASSERT_GE(result->detections.size(), 1u);
  const Detection& d = result->detections[0];
  const double rot = cloud::RotationErrorDeg(d.pose, milk.truth);
  const double trans = CentreError(d.pose, milk.truth, model->centroid);
  std::printf("milk (global): rotation error %.4f deg, error at the centroid %.5f m\n", rot, trans);
  EXPECT_LT(rot, 2.0);
  EXPECT_LT(trans, 0.005);
}

}  // namespace
}  // namespace percept::recognition3d

namespace percept::recognition3d {
namespace {

TEST(RecognitionData, TwoBunniesOnAPlane) {
  const std::string dir = kData + "/composed-bunny-scene";
  if (!std::filesystem::exists(dir + "/scene_bunny_x2.pcd") ||
      !std::filesystem::exists(kBunny + "/bun_zipper.ply")) {
    GTEST_SKIP() << "shared dataset not found: " << dir << " or " << kBunny;
  }
  auto mesh = cloud::ReadMesh(kBunny + "/bun_zipper.ply");
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  const PointSet model_points = cloud::SampleMesh(*mesh, 60000, 1);
  auto scene = cloud::ReadCloud(dir + "/scene_bunny_x2.pcd");
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  std::ifstream in(dir + "/ground_truth.json");
  const nlohmann::json gt = nlohmann::json::parse(in);
  std::vector<Eigen::Matrix4d> truths;
  for (const auto& o : gt["objects"]) {
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) m(r, c) = o["M_model_to_scene"][r][c].get<double>();
    }
    truths.push_back(m);
  }
  ASSERT_EQ(truths.size(), 2u);
  ModelOptions mopt;
  auto model = BuildModel("bunny", model_points, mopt);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  std::printf("model: %zu points, %zu keypoints, %zu valid descriptors, diameter %.4f m\n",
              model->surface.size(), model->keypoints.size(), model->descriptors.NumValid(),
              model->diameter);
  RecognitionOptions options;
  options.viewpoint.reset();  // a composed scene: no single sensor
  auto result = Recognize(*scene, {*model}, options);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  for (const auto& t : truths) Print(*result, t);
  size_t found = 0;
  for (const auto& t : truths) {
    for (const Detection& d : result->detections) {
      if (IsCorrectPose(d.pose, t, model->diameter, model->centroid)) {
        ++found;
        std::printf("bunny found: %.3f deg, %.5f m\n", cloud::RotationErrorDeg(d.pose, t),
                    CentreError(d.pose, t, model->centroid));
        break;
      }
    }
  }
  // Both instances, and nothing else.
  EXPECT_EQ(found, 2u);
  EXPECT_EQ(result->detections.size(), 2u);
}

}  // namespace
}  // namespace percept::recognition3d

namespace percept::recognition3d {
namespace {

// Keypoint repeatability on the milk pair (exact pose): model keypoints
// posed into the scene that have a scene keypoint within half a keypoint
// cell, among those the scene sees. Uniform sampling and ISS, each with the
// model's lengths on both sides (the scene downsampled to the model voxel,
// as Recognize does).
TEST(RecognitionData, KeypointRepeatabilityOnTheMilkPair) {
  const std::string dir = kData + "/pcl-correspondence-grouping";
  if (!std::filesystem::exists(dir + "/milk.pcd")) {
    GTEST_SKIP() << "shared dataset not found: " << dir;
  }
  Milk milk;
  ASSERT_TRUE(LoadMilk(dir, &milk));
  auto model = BuildModel("milk", milk.model, ModelOptions{});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  auto surface = cloud::VoxelDownsample(milk.scene, model->options.voxel);
  ASSERT_TRUE(surface.ok());
  // Normals facing the Kinect (LSP's curvatures need them).
  cloud::NormalOptions no;
  no.k = 10;
  ASSERT_TRUE(cloud::EstimateNormals(&*surface, no).ok());
  *surface = cloud::RemoveNonFinite(*surface);
  const Eigen::Matrix4d* truth = &milk.truth;
  for (KeypointMethod method : {KeypointMethod::kUniform, KeypointMethod::kIss, KeypointMethod::kLsp,
                                KeypointMethod::kHarris}) {
    KeypointOptions ko;
    ko.method = method;
    ko.radius = model->options.keypoint_radius;
    auto mk = DetectKeypoints(model->surface, ko);
    auto sk = DetectKeypoints(*surface, ko);
    ASSERT_TRUE(mk.ok() && sk.ok());
    const Repeatability r =
        KeypointRepeatability(model->surface, *mk, *surface, *sk, *truth, ko.radius / 2);
    std::printf("%s: %zu model keypoints, %zu visible, %zu repeated: repeatability %.3f\n",
                KeypointMethodName(method), r.model_keypoints, r.visible, r.repeated, r.rate);
    // The model is a part of the scene: every model keypoint is visible.
    EXPECT_EQ(r.visible, r.model_keypoints);
    // Measured 2026-12-14: uniform 0.856, ISS 0.643; 2026-12-23: LSP 0.590,
    // Harris 3D 0.548 (31 keypoints).
    const bool curvature_based = method == KeypointMethod::kLsp || method == KeypointMethod::kHarris;
    EXPECT_GE(r.rate, curvature_based ? 0.45 : 0.5) << KeypointMethodName(method);
  }
}

}  // namespace
}  // namespace percept::recognition3d
