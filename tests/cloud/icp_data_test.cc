// ICP on real scans (../shared/datasets/3d): Stanford bunny pairs with the
// bun.conf poses as ground truth, and the 3DMatch redkitchen fragment pair.
// Skipped, saying so, when the shared datasets are absent.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "bunny_data.h"
#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"

namespace percept::cloud {
namespace {

const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/3d";
const std::string kBunny = kData + "/bunny";

#define SKIP_WITHOUT(path)                                                    \
  if (!std::filesystem::exists(path)) {                                       \
    GTEST_SKIP() << "shared dataset not found: " << (path)                    \
                 << " (../shared/datasets is not available on this machine)"; \
  }

PointSet Load(const std::string& path) {
  StatusOr<PointSet> points = ReadCloud(path);
  EXPECT_TRUE(points.ok()) << points.status().ToString();
  return points.ok() ? std::move(points).value() : PointSet{};
}

struct Pair {
  PointSet source, target;
  Eigen::Matrix4d truth;  // source -> target
  Eigen::Vector3d centre;
};

Pair LoadBunnyPair(const std::string& source, const std::string& target) {
  const std::map<std::string, Eigen::Matrix4d> poses =
      test::ReadBunnyScanToCommon(kBunny + "/scan_to_common_4x4.txt");
  Pair p;
  p.source = Load(kBunny + "/" + source + ".ply");
  p.target = Load(kBunny + "/" + target + ".ply");
  EXPECT_TRUE(poses.count(source) && poses.count(target));
  // T = M_target^-1 M_source.
  p.truth = poses.at(target).inverse() * poses.at(source);
  p.centre = p.target.positions.rowwise().mean();
  NormalOptions normals;  // 30 neighbours, towards the scanner at the origin
  EXPECT_TRUE(EstimateNormals(&p.target, normals).ok());
  return p;
}

// The goal: from ground truth perturbed by 10 degrees and 10 mm,
// point-to-plane ICP on bun045 -> bun000 ends within 0.1 degrees and 0.5 mm
// of ground truth.
TEST(IcpDataTest, Bun045ToBun000PointToPlaneFromPerturbedStarts) {
  SKIP_WITHOUT(kBunny + "/bun045.ply");
  const Pair pair = LoadBunnyPair("bun045", "bun000");
  ASSERT_EQ(pair.source.size(), 40097u);
  ASSERT_EQ(pair.target.size(), 40256u);
  // The starts really are 10 degrees / 10 mm off.
  const Eigen::Matrix4d first = test::PerturbedPose(pair.truth, pair.centre, 10, 0.01, 1);
  EXPECT_NEAR(RotationErrorDeg(first, pair.truth), 10.0, 1e-6);
  for (double distance : {0.005, 0.01}) {
    for (uint32_t seed = 1; seed <= 5; ++seed) {
      const Eigen::Matrix4d start = test::PerturbedPose(pair.truth, pair.centre, 10, 0.01, seed);
      IcpOptions options;
      options.method = IcpMethod::kPointToPlane;
      options.max_correspondence_distance = distance;
      options.max_iterations = 30;
      const StatusOr<RegistrationResult> r = Icp(pair.source, pair.target, start, options);
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      SCOPED_TRACE("distance " + std::to_string(distance) + " seed " + std::to_string(seed));
      EXPECT_TRUE(r->success) << r->failure;
      EXPECT_LT(RotationErrorDeg(r->transformation, pair.truth), 0.1);
      EXPECT_LT(TranslationError(r->transformation, pair.truth), 0.0005);
      EXPECT_GT(r->fitness, 0.9);
      // Sample spacing 0.5 mm; the README measures a 0.32 mm median NN
      // distance at the ground truth.
      EXPECT_LT(r->median_nn_distance, 0.0006);
    }
  }
}

// The other pairs of the benchmark, with a tighter correspondence distance
// (their overlap is smaller: 87 % and 69 % within 3 mm).
TEST(IcpDataTest, OtherBunnyPairsPointToPlane) {
  SKIP_WITHOUT(kBunny + "/bun090.ply");
  for (const auto& [source, target] : std::vector<std::pair<std::string, std::string>>{
           {"bun315", "bun000"}, {"bun090", "bun045"}}) {
    const Pair pair = LoadBunnyPair(source, target);
    for (uint32_t seed = 1; seed <= 3; ++seed) {
      IcpOptions options;
      options.max_correspondence_distance = 0.003;
      const StatusOr<RegistrationResult> r = Icp(
          pair.source, pair.target, test::PerturbedPose(pair.truth, pair.centre, 10, 0.01, seed), options);
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      SCOPED_TRACE(source + " -> " + target + " seed " + std::to_string(seed));
      EXPECT_TRUE(r->success);
      EXPECT_LT(RotationErrorDeg(r->transformation, pair.truth), 0.15);
      EXPECT_LT(TranslationError(r->transformation, pair.truth), 0.0005);
    }
    // 30 iterations without stopping (most searches skipped once settled):
    // the metrics are those of a fresh search.
    IcpOptions fixed;
    fixed.max_correspondence_distance = 0.01;
    fixed.relative_fitness = fixed.relative_rmse = 0;
    const StatusOr<RegistrationResult> r =
        Icp(pair.source, pair.target, test::PerturbedPose(pair.truth, pair.centre, 10, 0.01, 9), fixed);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->iterations, 30);
    const RegistrationResult e =
        EvaluateRegistration(pair.source, pair.target, r->transformation, 0.01);
    EXPECT_EQ(r->correspondences, e.correspondences);
    EXPECT_NEAR(r->inlier_rmse, e.inlier_rmse, 1e-12 * e.inlier_rmse);
  }
}

TEST(IcpDataTest, CoarseToFineAndPointToPoint) {
  SKIP_WITHOUT(kBunny + "/bun045.ply");
  Pair pair = LoadBunnyPair("bun045", "bun000");
  const Eigen::Matrix4d start = test::PerturbedPose(pair.truth, pair.centre, 10, 0.01, 7);
  IcpOptions options;
  options.max_correspondence_distance = 0.005;
  options.voxel_levels = {0.004, 0.002, 0};
  StatusOr<RegistrationResult> r = Icp(pair.source, pair.target, start, options);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_LT(RotationErrorDeg(r->transformation, pair.truth), 0.1);
  EXPECT_LT(TranslationError(r->transformation, pair.truth), 0.0005);
  // Point-to-point converges more slowly and less far (it pairs samples, not
  // surfaces): coarse to fine, more iterations, looser margins.
  options.method = IcpMethod::kPointToPoint;
  options.max_iterations = 100;
  r = Icp(pair.source, pair.target, start, options);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success);
  EXPECT_LT(RotationErrorDeg(r->transformation, pair.truth), 0.5);
  EXPECT_LT(TranslationError(r->transformation, pair.truth), 0.002);
  // Target normals estimated inside Icp give the point-to-plane answer too.
  pair.target.normals.resize(3, 0);
  options = IcpOptions{};
  options.max_correspondence_distance = 0.005;
  r = Icp(pair.source, pair.target, start, options);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_LT(RotationErrorDeg(r->transformation, pair.truth), 0.1);
  EXPECT_LT(TranslationError(r->transformation, pair.truth), 0.0005);
}

// The wrong pairing (a scan against a scan it barely overlaps after a
// half-turn) must not report success.
TEST(IcpDataTest, WrongStartIsReportedAsFailure) {
  SKIP_WITHOUT(kBunny + "/bun045.ply");
  const Pair pair = LoadBunnyPair("bun045", "bun000");
  const Eigen::Matrix4d far = test::PerturbedPose(pair.truth, pair.centre, 180, 0.2, 3);
  IcpOptions options;
  options.max_correspondence_distance = 0.002;
  options.min_fitness = 0.3;
  const StatusOr<RegistrationResult> r = Icp(pair.source, pair.target, far, options);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->success);
  EXPECT_FALSE(r->failure.empty());
}

// 3DMatch redkitchen fragments (12 mm grid, 40 % overlap). ICP's optimum
// on this pair is not the 3DMatch pose: point-to-plane, point-to-point and
// PCL's GICP all slide about 1.5 degrees (6 cm mean point displacement) away
// from it, to a pose with more inliers and a lower RMSE. So the test checks
// that perturbed starts (3 degrees, 3 cm) reach the pose ICP reaches from the
// ground truth, which fits at least as well as the ground truth.
TEST(IcpDataTest, RedkitchenPairIsConsistent) {
  const std::string dir = kData + "/3dmatch-redkitchen-pair";
  SKIP_WITHOUT(dir + "/src.pcd");
  const PointSet source = Load(dir + "/src.pcd");
  const PointSet target = Load(dir + "/ref.pcd");
  ASSERT_EQ(source.size(), 15953u);
  ASSERT_EQ(target.size(), 18977u);
  const StatusOr<Eigen::Matrix4d> truth = ReadTransform(dir + "/gt_src_to_ref.txt");
  ASSERT_TRUE(truth.ok()) << truth.status().ToString();
  // README: 40.1 % of the source within 3.75 cm at the ground truth.
  EXPECT_NEAR(EvaluateRegistration(source, target, *truth, 0.0375).fitness, 0.401, 0.01);
  IcpOptions options;
  options.max_correspondence_distance = 0.05;
  options.max_iterations = 50;
  const RegistrationResult at_truth =
      EvaluateRegistration(source, target, *truth, options.max_correspondence_distance);
  const StatusOr<RegistrationResult> reference = Icp(source, target, *truth, options);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  EXPECT_GE(reference->fitness, at_truth.fitness);
  EXPECT_LE(reference->inlier_rmse, at_truth.inlier_rmse);
  EXPECT_LT(RotationErrorDeg(reference->transformation, *truth), 2.0);
  // Mean displacement of the source points between two transforms.
  auto displacement = [&source](const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
    const Eigen::Matrix3Xd d = ((a - b).topLeftCorner<3, 3>() * source.positions).colwise() +
                               Eigen::Vector3d((a - b).topRightCorner<3, 1>());
    return d.colwise().norm().mean();
  };
  EXPECT_LT(displacement(reference->transformation, *truth), 0.08);
  const Eigen::Vector3d centre = target.positions.rowwise().mean();
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const StatusOr<RegistrationResult> r =
        Icp(source, target, test::PerturbedPose(*truth, centre, 3, 0.03, seed), options);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    SCOPED_TRACE("seed " + std::to_string(seed));
    EXPECT_TRUE(r->success);
    EXPECT_LT(RotationErrorDeg(r->transformation, reference->transformation), 0.05);
    EXPECT_LT(displacement(r->transformation, reference->transformation), 0.002);
  }
}

}  // namespace
}  // namespace percept::cloud
