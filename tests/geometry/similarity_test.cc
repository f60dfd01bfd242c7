#include "percept/geometry/similarity.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

namespace percept::geometry {
namespace {

Eigen::Quaterniond RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  return q.normalized();
}

Sim3 RandomSim3(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> scale(0.3, 3.0);
  std::uniform_real_distribution<double> coord(-5.0, 5.0);
  Sim3 s;
  s.scale = scale(rng);
  s.rotation = RandomRotation(rng);
  s.translation = Eigen::Vector3d(coord(rng), coord(rng), coord(rng));
  return s;
}

std::vector<Eigen::Vector3d> RandomPoints(std::mt19937_64& rng, int n,
                                          double extent = 2.0) {
  std::uniform_real_distribution<double> coord(-extent, extent);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i)
    points.emplace_back(coord(rng), coord(rng), coord(rng));
  return points;
}

std::vector<Eigen::Vector3d> Apply(const Sim3& s,
                                   const std::vector<Eigen::Vector3d>& points) {
  std::vector<Eigen::Vector3d> out;
  for (const Eigen::Vector3d& p : points) out.push_back(s * p);
  return out;
}

void ExpectSim3Near(const Sim3& actual, const Sim3& expected, double tol) {
  EXPECT_NEAR(actual.scale, expected.scale, tol);
  const double rotation_diff = (actual.rotation.toRotationMatrix() -
                                expected.rotation.toRotationMatrix())
                                   .cwiseAbs()
                                   .maxCoeff();
  EXPECT_LT(rotation_diff, tol);
  EXPECT_LT((actual.translation - expected.translation).cwiseAbs().maxCoeff(),
            tol);
}

TEST(EstimateSim3Test, RecoversAKnownSim3Exactly) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 50; ++trial) {
    const Sim3 truth = RandomSim3(rng);
    const std::vector<Eigen::Vector3d> src = RandomPoints(rng, 3 + trial % 20);
    const StatusOr<Sim3> estimate = EstimateSim3(src, Apply(truth, src));
    ASSERT_TRUE(estimate.ok()) << estimate.status().message();
    ExpectSim3Near(*estimate, truth, 1e-9);
  }
}

TEST(EstimateSim3Test, CoplanarPointsNeedTheReflectionFix) {
  // Coplanar points make the third singular value zero: without Umeyama's
  // sign correction about half of these would come out as reflections.
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> coord(-2.0, 2.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Sim3 truth = RandomSim3(rng);
    std::vector<Eigen::Vector3d> src;
    for (int i = 0; i < 3 + trial % 5; ++i)
      src.emplace_back(coord(rng), coord(rng), 0.0);
    const StatusOr<Sim3> estimate = EstimateSim3(src, Apply(truth, src));
    ASSERT_TRUE(estimate.ok()) << estimate.status().message();
    ExpectSim3Near(*estimate, truth, 1e-9);
    EXPECT_NEAR(estimate->rotation.toRotationMatrix().determinant(), 1.0,
                1e-12);
  }
}

TEST(EstimateSim3Test, MirroredPointsStillGiveARotation) {
  std::mt19937_64 rng(3);
  const std::vector<Eigen::Vector3d> src = RandomPoints(rng, 10);
  std::vector<Eigen::Vector3d> dst;
  for (const Eigen::Vector3d& p : src) dst.emplace_back(-p.x(), p.y(), p.z());
  const StatusOr<Sim3> estimate = EstimateSim3(src, dst);
  ASSERT_TRUE(estimate.ok()) << estimate.status().message();
  EXPECT_NEAR(estimate->rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
  EXPECT_GT(estimate->scale, 0.0);
}

TEST(EstimateSim3Test, LeastSquaresWithNoise) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> noise(0.0, 1e-3);
  const Sim3 truth = RandomSim3(rng);
  const std::vector<Eigen::Vector3d> src = RandomPoints(rng, 500);
  std::vector<Eigen::Vector3d> dst = Apply(truth, src);
  for (Eigen::Vector3d& p : dst)
    p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  const StatusOr<Sim3> estimate = EstimateSim3(src, dst);
  ASSERT_TRUE(estimate.ok());
  ExpectSim3Near(*estimate, truth, 1e-3);
}

TEST(EstimateSim3Test, RigidModeKeepsUnitScale) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    Sim3 truth = RandomSim3(rng);
    truth.scale = 1.0;
    const std::vector<Eigen::Vector3d> src = RandomPoints(rng, 8);
    const StatusOr<Sim3> rigid =
        EstimateSim3(src, Apply(truth, src), /*estimate_scale=*/false);
    ASSERT_TRUE(rigid.ok()) << rigid.status().message();
    EXPECT_EQ(rigid->scale, 1.0);
    ExpectSim3Near(*rigid, truth, 1e-9);
  }
  // A scaled target: the rigid fit keeps s = 1 and still finds the rotation.
  Sim3 scaled = RandomSim3(rng);
  scaled.scale = 2.5;
  const std::vector<Eigen::Vector3d> src = RandomPoints(rng, 8);
  const StatusOr<Sim3> rigid = EstimateSim3(src, Apply(scaled, src), false);
  ASSERT_TRUE(rigid.ok());
  EXPECT_EQ(rigid->scale, 1.0);
  EXPECT_LT(
      (rigid->rotation.toRotationMatrix() - scaled.rotation.toRotationMatrix())
          .cwiseAbs()
          .maxCoeff(),
      1e-9);
}

TEST(EstimateSim3Test, RejectsBadInput) {
  std::mt19937_64 rng(6);
  const std::vector<Eigen::Vector3d> five = RandomPoints(rng, 5);
  const std::vector<Eigen::Vector3d> four = RandomPoints(rng, 4);

  const StatusOr<Sim3> mismatch = EstimateSim3(five, four);
  ASSERT_FALSE(mismatch.ok());
  EXPECT_EQ(mismatch.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(mismatch.status().message().find("5"), std::string::npos);
  EXPECT_NE(mismatch.status().message().find("4"), std::string::npos);

  const std::vector<Eigen::Vector3d> two(five.begin(), five.begin() + 2);
  const StatusOr<Sim3> too_few = EstimateSim3(two, two);
  ASSERT_FALSE(too_few.ok());
  EXPECT_EQ(too_few.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_few.status().message().find("at least 3"), std::string::npos);

  std::vector<Eigen::Vector3d> with_nan = five;
  with_nan[2].y() = std::nan("");
  const StatusOr<Sim3> nan = EstimateSim3(with_nan, five);
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("non-finite"), std::string::npos);
}

TEST(EstimateSim3Test, RejectsDegenerateInput) {
  std::vector<Eigen::Vector3d> collinear;
  for (int i = 0; i < 6; ++i)
    collinear.emplace_back(1.0 + i, 2.0 + 2.0 * i, -3.0 * i);
  std::mt19937_64 rng(7);
  const std::vector<Eigen::Vector3d> general = RandomPoints(rng, 6);

  const StatusOr<Sim3> src_collinear = EstimateSim3(collinear, general);
  ASSERT_FALSE(src_collinear.ok());
  EXPECT_EQ(src_collinear.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(src_collinear.status().message().find("collinear"),
            std::string::npos);
  EXPECT_NE(src_collinear.status().message().find("src"), std::string::npos);

  const StatusOr<Sim3> dst_collinear = EstimateSim3(general, collinear);
  ASSERT_FALSE(dst_collinear.ok());
  EXPECT_NE(dst_collinear.status().message().find("dst"), std::string::npos);

  const std::vector<Eigen::Vector3d> same(6, Eigen::Vector3d(1e3, -2e3, 5.0));
  const StatusOr<Sim3> coincident = EstimateSim3(same, general);
  ASSERT_FALSE(coincident.ok());
  EXPECT_NE(coincident.status().message().find("coincide"), std::string::npos);

  // Three points, two of them equal: collinear too.
  const std::vector<Eigen::Vector3d> repeated = {general[0], general[0],
                                                 general[1]};
  EXPECT_FALSE(EstimateSim3(repeated, Apply(RandomSim3(rng), repeated)).ok());
}

struct OutlierData {
  std::vector<Eigen::Vector3d> src, dst;
  std::vector<bool> is_inlier;
};

// n pairs related by `truth` (plus noise), of which a fraction are moved by
// 1 to 5 units in a random direction.
OutlierData MakeOutlierData(const Sim3& truth, int n, double outlier_fraction,
                            double noise_sigma, std::mt19937_64& rng) {
  OutlierData data;
  data.src = RandomPoints(rng, n, 3.0);
  data.dst = Apply(truth, data.src);
  std::normal_distribution<double> noise(0.0, noise_sigma);
  std::uniform_real_distribution<double> magnitude(1.0, 5.0);
  std::vector<size_t> order(static_cast<size_t>(n));
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  const size_t num_outliers =
      static_cast<size_t>(std::lround(outlier_fraction * n));
  data.is_inlier.assign(static_cast<size_t>(n), true);
  for (size_t k = 0; k < num_outliers; ++k) data.is_inlier[order[k]] = false;
  for (int i = 0; i < n; ++i) {
    if (data.is_inlier[i]) {
      data.dst[i] += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    } else {
      data.dst[i] +=
          magnitude(rng) * RandomRotation(rng).toRotationMatrix().col(0);
    }
  }
  return data;
}

TEST(EstimateSim3RobustTest, RecoversSim3AndInliersWithThirtyPercentOutliers) {
  std::mt19937_64 rng(8);
  for (int trial = 0; trial < 5; ++trial) {
    const Sim3 truth = RandomSim3(rng);
    const OutlierData data = MakeOutlierData(truth, 100, 0.3, 1e-4, rng);
    RobustSim3Options options;
    options.max_error = 0.01;
    const StatusOr<RobustSim3Result> result =
        EstimateSim3Robust(data.src, data.dst, options);
    ASSERT_TRUE(result.ok()) << result.status().message();
    EXPECT_TRUE(result->report.success);
    EXPECT_EQ(result->inliers, data.is_inlier);
    EXPECT_EQ(result->num_inliers, 70u);
    EXPECT_LT(result->report.num_trials, 200u);
    ExpectSim3Near(result->sim3, truth, 1e-4);
  }
}

TEST(EstimateSim3RobustTest, ExactDataIsRecoveredExactly) {
  std::mt19937_64 rng(9);
  const Sim3 truth = RandomSim3(rng);
  const OutlierData data = MakeOutlierData(truth, 40, 0.3, 0.0, rng);
  RobustSim3Options options;
  options.max_error = 1e-3;
  const StatusOr<RobustSim3Result> result =
      EstimateSim3Robust(data.src, data.dst, options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->inliers, data.is_inlier);
  ExpectSim3Near(result->sim3, truth, 1e-9);
}

TEST(EstimateSim3RobustTest, RigidMode) {
  std::mt19937_64 rng(10);
  Sim3 truth = RandomSim3(rng);
  truth.scale = 1.0;
  const OutlierData data = MakeOutlierData(truth, 60, 0.3, 1e-4, rng);
  RobustSim3Options options;
  options.max_error = 0.01;
  options.estimate_scale = false;
  const StatusOr<RobustSim3Result> result =
      EstimateSim3Robust(data.src, data.dst, options);
  ASSERT_TRUE(result.ok()) << result.status().message();
  EXPECT_EQ(result->sim3.scale, 1.0);
  EXPECT_EQ(result->inliers, data.is_inlier);
  ExpectSim3Near(result->sim3, truth, 1e-4);
}

TEST(EstimateSim3RobustTest, SameSeedSameResult) {
  std::mt19937_64 rng(11);
  const OutlierData data = MakeOutlierData(RandomSim3(rng), 80, 0.4, 1e-3, rng);
  RobustSim3Options options;
  options.max_error = 0.01;
  options.ransac.seed = 77;
  const StatusOr<RobustSim3Result> a =
      EstimateSim3Robust(data.src, data.dst, options);
  const StatusOr<RobustSim3Result> b =
      EstimateSim3Robust(data.src, data.dst, options);
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(a->report.num_trials, b->report.num_trials);
  EXPECT_EQ(a->inliers, b->inliers);
  EXPECT_EQ(a->sim3.scale, b->sim3.scale);
  EXPECT_EQ(a->sim3.rotation.coeffs(), b->sim3.rotation.coeffs());
  EXPECT_EQ(a->sim3.translation, b->sim3.translation);
}

TEST(EstimateSim3RobustTest, OptionsAndInputErrors) {
  std::mt19937_64 rng(12);
  const std::vector<Eigen::Vector3d> points = RandomPoints(rng, 10);

  RobustSim3Options options;  // max_error = 0
  const StatusOr<RobustSim3Result> no_threshold =
      EstimateSim3Robust(points, points, options);
  ASSERT_FALSE(no_threshold.ok());
  EXPECT_EQ(no_threshold.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(no_threshold.status().message().find("max_error"),
            std::string::npos);

  options.max_error = 0.1;
  EXPECT_TRUE(options.Check().ok());  // ransac.max_error is not used
  options.ransac.confidence = 2.0;
  const Status bad_confidence = options.Check();
  ASSERT_FALSE(bad_confidence.ok());
  EXPECT_NE(bad_confidence.message().find("confidence"), std::string::npos);
  options.ransac.confidence = 0.99;

  const std::vector<Eigen::Vector3d> fewer(points.begin(), points.begin() + 9);
  EXPECT_EQ(EstimateSim3Robust(points, fewer, options).status().code(),
            StatusCode::kInvalidArgument);

  std::vector<Eigen::Vector3d> collinear;
  for (int i = 0; i < 10; ++i) collinear.emplace_back(i, 2.0 * i, 0.5 * i);
  const StatusOr<RobustSim3Result> degenerate =
      EstimateSim3Robust(collinear, collinear, options);
  ASSERT_FALSE(degenerate.ok());
  EXPECT_EQ(degenerate.status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace percept::geometry
