// Trajectory metrics on constructed trajectories with known answers.
#include "percept/maps/trajectory.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <string>
#include <vector>

namespace percept::maps {
namespace {

Eigen::Quaterniond Rot(double deg, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(
      Eigen::AngleAxisd(deg * M_PI / 180, axis.normalized()));
}

// A helix of 30 poses, each turning with the path.
std::vector<Rigid3> Helix(int n = 30) {
  std::vector<Rigid3> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 0.3 * i;
    poses.emplace_back(
        Rot(a * 180 / M_PI, Eigen::Vector3d::UnitZ()) *
            Rot(5 * std::sin(a), Eigen::Vector3d::UnitX()),
        Eigen::Vector3d(3 * std::cos(a), 3 * std::sin(a), 0.2 * i));
  }
  return poses;
}

// Poses every 0.5 m along x with identity rotation: 0, 0.5, ..., 10 m.
std::vector<Rigid3> Line(int n = 21) {
  std::vector<Rigid3> poses;
  for (int i = 0; i < n; ++i) {
    poses.emplace_back(Eigen::Quaterniond::Identity(),
                       Eigen::Vector3d(0.5 * i, 0, 0));
  }
  return poses;
}

TEST(Trajectory, AteOfRigidlyMovedTrajectoryIsZeroAfterAlignment) {
  const std::vector<Rigid3> truth = Helix();
  const Rigid3 moved(Rot(70, Eigen::Vector3d(1, -2, 0.5)),
                     Eigen::Vector3d(10, -4, 2));
  std::vector<Rigid3> estimate;
  for (const Rigid3& p : truth) estimate.push_back(moved * p);

  StatusOr<AteResult> ate = AbsoluteTrajectoryError(estimate, truth);
  ASSERT_TRUE(ate.ok()) << ate.status().ToString();
  EXPECT_EQ(ate->num_poses, truth.size());
  EXPECT_LT(ate->rmse_m, 1e-9);
  EXPECT_LT(ate->max_m, 1e-9);
  EXPECT_LT(ate->rotation_rmse_deg, 1e-7);
  EXPECT_DOUBLE_EQ(ate->alignment.scale, 1.0);
  // The alignment undoes the move.
  const Rigid3 inverse = moved.Inverse();
  EXPECT_LT(ate->alignment.rotation.angularDistance(inverse.rotation), 1e-9);
  EXPECT_LT((ate->alignment.translation - inverse.translation).norm(), 1e-9);

  // Without alignment the error is the displacement itself.
  AteOptions none;
  none.alignment = TrajectoryAlignment::kNone;
  ate = AbsoluteTrajectoryError(estimate, truth, none);
  ASSERT_TRUE(ate.ok());
  double sum = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    sum += (estimate[i].translation - truth[i].translation).squaredNorm();
  }
  EXPECT_NEAR(ate->rmse_m, std::sqrt(sum / truth.size()), 1e-12);
  EXPECT_NEAR(ate->rotation_rmse_deg, 70.0, 1e-9);
}

TEST(Trajectory, SimilarityAlignmentRemovesScale) {
  const std::vector<Rigid3> truth = Helix();
  std::vector<Rigid3> estimate;
  for (const Rigid3& p : truth) {
    estimate.emplace_back(p.rotation,
                          0.5 * p.translation + Eigen::Vector3d(1, 2, 3));
  }
  AteOptions sim;
  sim.alignment = TrajectoryAlignment::kSimilarity;
  StatusOr<AteResult> ate = AbsoluteTrajectoryError(estimate, truth, sim);
  ASSERT_TRUE(ate.ok()) << ate.status().ToString();
  EXPECT_LT(ate->rmse_m, 1e-9);
  EXPECT_NEAR(ate->alignment.scale, 2.0, 1e-9);
  // A rigid alignment cannot undo the scale.
  ate = AbsoluteTrajectoryError(estimate, truth);
  ASSERT_TRUE(ate.ok());
  EXPECT_GT(ate->rmse_m, 0.5);
}

TEST(Trajectory, AteStatisticsOnKnownErrors) {
  // Errors of 1, 2, 3 and 4 m along x (no alignment), and 10 degrees of
  // rotation about varying axes at every pose.
  const std::vector<Rigid3> truth = Line(4);
  std::vector<Rigid3> estimate;
  const Eigen::Vector3d axes[4] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  for (int i = 0; i < 4; ++i) {
    estimate.emplace_back(truth[i].rotation * Rot(10, axes[i]),
                          truth[i].translation + Eigen::Vector3d(i + 1, 0, 0));
  }
  AteOptions none;
  none.alignment = TrajectoryAlignment::kNone;
  StatusOr<AteResult> ate = AbsoluteTrajectoryError(estimate, truth, none);
  ASSERT_TRUE(ate.ok()) << ate.status().ToString();
  EXPECT_NEAR(ate->mean_m, 2.5, 1e-12);
  EXPECT_NEAR(ate->median_m, 2.5, 1e-12);
  EXPECT_NEAR(ate->max_m, 4.0, 1e-12);
  EXPECT_NEAR(ate->rmse_m, std::sqrt((1 + 4 + 9 + 16) / 4.0), 1e-12);
  EXPECT_NEAR(ate->rotation_rmse_deg, 10.0, 1e-9);
  EXPECT_NEAR(ate->rotation_max_deg, 10.0, 1e-9);
  // An odd count: the median is the middle value.
  estimate.pop_back();
  std::vector<Rigid3> truth3(truth.begin(), truth.begin() + 3);
  ate = AbsoluteTrajectoryError(estimate, truth3, none);
  ASSERT_TRUE(ate.ok());
  EXPECT_NEAR(ate->median_m, 2.0, 1e-12);
}

TEST(Trajectory, AteBadInput) {
  const std::vector<Rigid3> truth = Helix();
  std::vector<Rigid3> shorter(truth.begin(), truth.end() - 1);
  StatusOr<AteResult> ate = AbsoluteTrajectoryError(shorter, truth);
  EXPECT_EQ(ate.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(ate.status().message().find("29"), std::string::npos);
  const std::vector<Rigid3> two(truth.begin(), truth.begin() + 2);
  EXPECT_EQ(AbsoluteTrajectoryError(two, two).status().code(),
            StatusCode::kInvalidArgument);
  // Collinear positions do not fix a rotation about the line.
  const std::vector<Rigid3> line = Line();
  ate = AbsoluteTrajectoryError(line, line);
  EXPECT_EQ(ate.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(ate.status().message().find("collinear"), std::string::npos)
      << ate.status().ToString();
  std::vector<Rigid3> nan = truth;
  nan[3].translation.y() = std::nan("");
  ate = AbsoluteTrajectoryError(nan, truth);
  EXPECT_EQ(ate.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(ate.status().message().find("pose 3"), std::string::npos);
}

TEST(Trajectory, RpeOfScaleErrorIsTwoPercent) {
  // The estimate stretches every distance by 2%: each pair's translation
  // error is 2% of its length, whatever the length; no rotation error.
  const std::vector<Rigid3> truth = Line();
  std::vector<Rigid3> estimate;
  for (const Rigid3& p : truth)
    estimate.emplace_back(p.rotation, 1.02 * p.translation);
  RpeOptions o;
  o.delta_m = 1.0;
  StatusOr<RpeResult> rpe = RelativePoseError(estimate, truth, o);
  ASSERT_TRUE(rpe.ok()) << rpe.status().ToString();
  // Poses 0.5 m apart over 10 m: pairs (i, i+2) for i = 0..18.
  EXPECT_EQ(rpe->num_pairs, 19u);
  EXPECT_NEAR(rpe->mean_distance_m, 1.0, 1e-12);
  EXPECT_NEAR(rpe->translation_mean_percent, 2.0, 1e-9);
  EXPECT_NEAR(rpe->translation_rmse_percent, 2.0, 1e-9);
  EXPECT_NEAR(rpe->rotation_mean_deg_per_m, 0.0, 1e-9);
  // Stride 2: starts 0, 2, ..., 18.
  o.stride = 2;
  rpe = RelativePoseError(estimate, truth, o);
  ASSERT_TRUE(rpe.ok());
  EXPECT_EQ(rpe->num_pairs, 10u);
  // Segments of 2.2 m need 5 steps (2.5 m): error still 2% of the distance.
  o.stride = 1;
  o.delta_m = 2.2;
  rpe = RelativePoseError(estimate, truth, o);
  ASSERT_TRUE(rpe.ok());
  EXPECT_EQ(rpe->num_pairs, 16u);
  EXPECT_NEAR(rpe->mean_distance_m, 2.5, 1e-12);
  EXPECT_NEAR(rpe->translation_mean_percent, 2.0, 1e-9);
}

TEST(Trajectory, RpeOfHeadingDriftIsOneDegreePerMetre) {
  // The estimate turns 0.5 degrees about z per 0.5 m step while the truth
  // goes straight, positions equal: over 1 m the relative rotation is off by
  // 1 degree; the relative translation, seen from pose i, is the unit step
  // rotated by -0.5 i degrees: error 2 sin(0.25 i deg) per metre.
  const std::vector<Rigid3> truth = Line();
  std::vector<Rigid3> estimate;
  for (size_t i = 0; i < truth.size(); ++i) {
    estimate.emplace_back(Rot(0.5 * i, Eigen::Vector3d::UnitZ()),
                          truth[i].translation);
  }
  StatusOr<RpeResult> rpe = RelativePoseError(estimate, truth);
  ASSERT_TRUE(rpe.ok()) << rpe.status().ToString();
  ASSERT_EQ(rpe->num_pairs, 19u);
  EXPECT_NEAR(rpe->rotation_mean_deg_per_m, 1.0, 1e-9);
  EXPECT_NEAR(rpe->rotation_rmse_deg_per_m, 1.0, 1e-9);
  double sum = 0;
  for (int i = 0; i < 19; ++i) sum += 100 * 2 * std::sin(0.25 * i * M_PI / 180);
  EXPECT_NEAR(rpe->translation_mean_percent, sum / 19, 1e-9);
}

TEST(Trajectory, RpeBadInput) {
  const std::vector<Rigid3> truth = Line();  // 10 m long
  RpeOptions o;
  o.delta_m = 20;
  StatusOr<RpeResult> rpe = RelativePoseError(truth, truth, o);
  EXPECT_EQ(rpe.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(rpe.status().message().find("travels 10 m"), std::string::npos)
      << rpe.status().ToString();
  o.delta_m = 0;
  EXPECT_EQ(RelativePoseError(truth, truth, o).status().code(),
            StatusCode::kInvalidArgument);
  o.delta_m = 1;
  o.stride = 0;
  EXPECT_EQ(RelativePoseError(truth, truth, o).status().code(),
            StatusCode::kInvalidArgument);
  std::vector<Rigid3> shorter(truth.begin(), truth.end() - 1);
  EXPECT_EQ(RelativePoseError(shorter, truth).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace percept::maps
