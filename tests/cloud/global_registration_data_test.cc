// Global registration (FPFH + RANSAC) followed by point-to-plane ICP on the
// shared 3D data: Stanford bunny scan pairs about 45 degrees apart (from the
// identity) and the 3DMatch redkitchen fragment pair (from random poses).
// Skipped, saying so, when ../shared/datasets/3d is absent.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "bunny_data.h"
#include "percept/cloud/io.h"
#include "percept/cloud/registration.h"
#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {
namespace {

const std::string kData = std::string(PERCEPT_SHARED_DATASETS) + "/3d";

bool Exists(const std::string& path) { return std::ifstream(path).good(); }

// Errors of estimate a against truth b, computed here independently of the
// library: rotation angle of R_a R_b^T (degrees) and |t_a - t_b| (metres).
double RotErrDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d d = a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose();
  return Eigen::AngleAxisd(d).angle() * 180 / M_PI;
}
double TransErr(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
}

// The scan's M from scan_to_common_4x4.txt (name with its ".ply").
Eigen::Matrix4d ScanToCommon(const std::string& name) {
  static const std::map<std::string, Eigen::Matrix4d> poses =
      test::ReadBunnyScanToCommon(kData + "/bunny/scan_to_common_4x4.txt");
  const auto it = poses.find(name.substr(0, name.find('.')));
  if (it != poses.end()) return it->second;
  ADD_FAILURE() << "no matrix for " << name << " in scan_to_common_4x4.txt";
  return Eigen::Matrix4d::Identity();
}

// A plain 4x4 row-major text matrix.
Eigen::Matrix4d ReadMatrix(const std::string& path) {
  std::ifstream in(path);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) in >> m(r, c);
  EXPECT_TRUE(in.good() || in.eof()) << path;
  return m;
}

PointSet Load(const std::string& path) {
  StatusOr<PointSet> cloud = ReadCloud(path);
  EXPECT_TRUE(cloud.ok()) << cloud.status().ToString();
  return cloud.ok() ? std::move(cloud).value() : PointSet();
}

PointSet Transformed(const PointSet& points, const Eigen::Matrix4d& t) {
  PointSet out = points;
  out.positions = (t.topLeftCorner<3, 3>() * points.positions).colwise() +
                  t.topRightCorner<3, 1>();
  return out;
}

struct Outcome {
  RegistrationResult global, refined;
};

// Global registration, then point-to-plane ICP from its pose (full
// resolution, correspondences up to `icp_distance`).
Outcome Register(const PointSet& source, const PointSet& target, const GlobalOptions& global,
                 double icp_distance) {
  Outcome out;
  StatusOr<RegistrationResult> g = GlobalRegistration(source, target, global);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  if (!g.ok()) return out;
  out.global = *g;
  IcpOptions icp;
  icp.method = IcpMethod::kPointToPlane;
  icp.max_correspondence_distance = icp_distance;
  icp.max_iterations = 50;
  StatusOr<RegistrationResult> r = Icp(source, target, g->transformation, icp);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  if (r.ok()) out.refined = *r;
  return out;
}

TEST(GlobalRegistrationDataTest, BunnyPairsFromIdentity) {
  if (!Exists(kData + "/bunny/bun000.ply")) {
    GTEST_SKIP() << "shared dataset absent: " << kData << "/bunny (see ../shared/datasets)";
  }
  // target <- source; ground truth T = M_target^-1 * M_source.
  const std::pair<const char*, const char*> pairs[] = {
      {"bun000", "bun045"}, {"bun000", "bun315"}, {"bun045", "bun090"}};
  for (const auto& [target_name, source_name] : pairs) {
    SCOPED_TRACE(std::string(source_name) + " -> " + target_name);
    const PointSet target = Load(kData + "/bunny/" + target_name + ".ply");
    const PointSet source = Load(kData + "/bunny/" + source_name + ".ply");
    ASSERT_FALSE(source.empty() || target.empty());
    const Eigen::Matrix4d truth = ScanToCommon(std::string(target_name) + ".ply").inverse() *
                                  ScanToCommon(std::string(source_name) + ".ply");
    GlobalOptions options;
    options.voxel = 0.004;  // the bunny is 0.15 m across, scans sampled at 0.5 mm
    options.seed = 1;
    const Outcome o = Register(source, target, options, 0.004);
    EXPECT_TRUE(o.global.success) << o.global.failure;
    EXPECT_TRUE(o.refined.success) << o.refined.failure;
    const double rot_global = RotErrDeg(o.global.transformation, truth);
    const double trans_global = TransErr(o.global.transformation, truth);
    const double rot = RotErrDeg(o.refined.transformation, truth);
    const double trans = TransErr(o.refined.transformation, truth);
    std::printf("%s -> %s: global %.3f deg %.2f mm (%d trials, %.2f s, fitness %.3f), ICP %.3f deg "
                "%.2f mm (fitness %.3f)\n",
                source_name, target_name, rot_global, 1e3 * trans_global, o.global.iterations,
                o.global.time_s, o.global.fitness, rot, 1e3 * trans, o.refined.fitness);
    // Global registration alone (its final polish included), measured
    // 0.11-0.27 degrees and 0.1-0.8 mm: margins 2 degrees and 5 mm.
    EXPECT_LT(rot_global, 2.0);
    EXPECT_LT(trans_global, 0.005);
    // After ICP, measured 0.055-0.099 degrees and 0.05-0.27 mm: margins
    // 1 degree and 2 mm.
    EXPECT_LT(rot, 1.0);
    EXPECT_LT(trans, 0.002);
  }
}

// RMS over `points` of |a p - b p|: how far two transforms put the points
// apart (unlike the translation parts, independent of the frame's origin).
double RmsDisplacement(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b,
                       const Eigen::Matrix3Xd& points) {
  const Eigen::Matrix3Xd d = ((a - b).topLeftCorner<3, 3>() * points).colwise() +
                             (a - b).topRightCorner<3, 1>();
  return std::sqrt(d.colwise().squaredNorm().mean());
}

// The issue asked for Open3D's cloud_bin_0/1 (aligned, so the identity is the
// answer) registered from a random pose within 1 degree and 1 cm. Those files
// could not be obtained (../shared/datasets/3d/open3d-icp/README.md); this is
// the substitute the dataset README names: the 3DMatch redkitchen pair with
// its ground truth p_ref = T p_src. The source is moved by a seeded random
// rigid pose P; global registration + ICP then gives R (moved -> ref), so the
// recovered src -> ref transform is R * P.
//
// 3DMatch's T is not an ICP optimum of these downsampled fragments: ICP
// started AT T (the options below) moves to a pose 1.48 degrees and 6.5 cm
// RMS (over the source points) away from it, with higher fitness (0.476 vs
// 0.448 at 5 cm) and lower RMSE (20.2 vs 22.7 mm). So the 1 degree / 1 cm is
// asserted against that optimum (ICP from T): recovering the pose from a
// random start means landing on the same answer as starting from the truth.
// Against T itself the margins cover T's own disagreement with the data.
TEST(GlobalRegistrationDataTest, RedkitchenFromRandomPose) {
  const std::string dir = kData + "/3dmatch-redkitchen-pair";
  if (!Exists(dir + "/src.pcd")) {
    GTEST_SKIP() << "shared dataset absent: " << dir << " (see ../shared/datasets)";
  }
  const PointSet src = Load(dir + "/src.pcd");
  const PointSet ref = Load(dir + "/ref.pcd");
  ASSERT_FALSE(src.empty() || ref.empty());
  const Eigen::Matrix4d gt = ReadMatrix(dir + "/gt_src_to_ref.txt");
  IcpOptions icp;
  icp.method = IcpMethod::kPointToPlane;
  icp.max_correspondence_distance = 0.05;
  icp.voxel_levels = {0.05, 0.025, 0};  // correspondences up to 10, 5, 5 cm
  icp.max_iterations = 50;
  const StatusOr<RegistrationResult> optimum = Icp(src, ref, gt, icp);
  ASSERT_TRUE(optimum.ok()) << optimum.status().ToString();
  std::printf("ICP from the ground truth: %.3f deg, %.1f mm RMS from it (fitness %.3f)\n",
              RotErrDeg(optimum->transformation, gt),
              1e3 * RmsDisplacement(optimum->transformation, gt, src.positions),
              optimum->fitness);

  for (uint32_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0, 1);
    std::uniform_real_distribution<double> u(-1, 1);
    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
    pose.topLeftCorner<3, 3>() =
        Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
    pose.topRightCorner<3, 1>() = Eigen::Vector3d(u(rng), u(rng), u(rng));  // up to 1 m per axis
    const PointSet moved = Transformed(src, pose);
    GlobalOptions options;
    options.voxel = 0.05;  // as Open3D's global-registration tutorial on this kind of data
    options.seed = seed;
    const StatusOr<RegistrationResult> global = GlobalRegistration(moved, ref, options);
    ASSERT_TRUE(global.ok()) << global.status().ToString();
    EXPECT_TRUE(global->success) << global->failure;
    const StatusOr<RegistrationResult> refined = Icp(moved, ref, global->transformation, icp);
    ASSERT_TRUE(refined.ok()) << refined.status().ToString();
    EXPECT_TRUE(refined->success) << refined->failure;
    const Eigen::Matrix4d global_src = global->transformation * pose;
    const Eigen::Matrix4d recovered = refined->transformation * pose;
    std::printf("seed %u (pose %.0f deg, %.2f m): global %.2f deg %.1f mm RMS from T (%d trials, "
                "%.2f s); after ICP %.4f deg %.2f mm from ICP-from-T, %.2f deg %.1f mm RMS from "
                "T\n",
                seed, RotErrDeg(pose, Eigen::Matrix4d::Identity()),
                pose.topRightCorner<3, 1>().norm(), RotErrDeg(global_src, gt),
                1e3 * RmsDisplacement(global_src, gt, src.positions), global->iterations,
                global->time_s, RotErrDeg(recovered, optimum->transformation),
                1e3 * TransErr(recovered, optimum->transformation), RotErrDeg(recovered, gt),
                1e3 * RmsDisplacement(recovered, gt, src.positions));
    // Global registration alone, measured 1.18-1.50 degrees and 52-65 mm RMS
    // from T over 12 seeds (at the ICP optimum already): margins 3 degrees,
    // 15 cm.
    EXPECT_LT(RotErrDeg(global_src, gt), 3.0);
    EXPECT_LT(RmsDisplacement(global_src, gt, src.positions), 0.15);
    // The margins, 1 degree and 1 cm, against ICP from the truth.
    // Measured 0.005-0.007 degrees and 0.23-0.29 mm (12 seeds tried: all
    // within 0.07 degrees and 1.8 mm).
    EXPECT_LT(RotErrDeg(recovered, optimum->transformation), 1.0);
    EXPECT_LT(TransErr(recovered, optimum->transformation), 0.01);
    // Against 3DMatch's T, measured 1.47 degrees and 65 mm RMS (T and the ICP
    // optimum differ by that much, see above): margins 2 degrees, 10 cm RMS.
    EXPECT_LT(RotErrDeg(recovered, gt), 2.0);
    EXPECT_LT(RmsDisplacement(recovered, gt, src.positions), 0.1);
  }
}

}  // namespace
}  // namespace percept::cloud
