#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <atomic>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "percept/cloud/registration.h"
#include "test_util.h"

namespace percept::cloud {
namespace {

// A smooth, non-symmetric height field over [-1, 1]^2 (metres).
double Height(double x, double y) {
  return 0.2 * std::sin(2 * x + 0.3) * std::cos(1.5 * y) + 0.1 * x * y + 0.05 * y * y;
}

Eigen::Vector3d HeightNormal(double x, double y) {
  const double hx = 0.4 * std::cos(2 * x + 0.3) * std::cos(1.5 * y) + 0.1 * y;
  const double hy = -0.3 * std::sin(2 * x + 0.3) * std::sin(1.5 * y) + 0.1 * x + 0.1 * y;
  return Eigen::Vector3d(-hx, -hy, 1).normalized();
}

// n random samples of the surface; `normals` adds the exact normals.
PointSet Surface(int n, uint64_t seed, bool normals = false) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  PointSet s;
  s.positions.resize(3, n);
  if (normals) s.normals.resize(3, n);
  for (int i = 0; i < n; ++i) {
    const double x = u(rng), y = u(rng);
    s.positions.col(i) = Eigen::Vector3d(x, y, Height(x, y));
    if (normals) s.normals.col(i) = HeightNormal(x, y).cast<float>();
  }
  return s;
}

Eigen::Matrix4d Rigid(const Eigen::Vector3d& axis, double angle_deg, const Eigen::Vector3d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(angle_deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  m.topRightCorner<3, 1>() = t;
  return m;
}

// A copy of `s` moved by m (positions and normals).
PointSet Moved(const PointSet& s, const Eigen::Matrix4d& m) {
  PointSet out = s;
  out.positions =
      (m.topLeftCorner<3, 3>() * s.positions).colwise() + Eigen::Vector3d(m.topRightCorner<3, 1>());
  if (s.HasNormals()) out.normals = (m.topLeftCorner<3, 3>().cast<float>() * s.normals);
  return out;
}

// The ground truth source -> target used by most tests, and a start 4 deg
// and 6 cm away from it.
const Eigen::Matrix4d kTruth =
    Rigid(Eigen::Vector3d(0.2, -0.5, 1), 6.0, Eigen::Vector3d(0.05, -0.03, 0.02));
const Eigen::Matrix4d kStart =
    Rigid(Eigen::Vector3d(1, 0.4, -0.3), 4.0, Eigen::Vector3d(0.03, 0.04, -0.02)) * kTruth;

IcpOptions ExactOptions(IcpMethod method) {
  IcpOptions o;
  o.method = method;
  o.max_correspondence_distance = 0.3;
  o.max_iterations = 100;
  o.relative_fitness = 1e-12;
  o.relative_rmse = 1e-12;
  return o;
}

TEST(IcpTest, PointToPointRecoversKnownMotion) {
  const PointSet target = Surface(6000, 1);
  const PointSet source = Moved(target, kTruth.inverse());
  const StatusOr<RegistrationResult> r =
      Icp(source, target, kStart, ExactOptions(IcpMethod::kPointToPoint));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_TRUE(r->converged);
  EXPECT_LT(RotationErrorDeg(r->transformation, kTruth), 1e-6 * 180 / M_PI);
  EXPECT_LT(TranslationError(r->transformation, kTruth), 1e-6);
  EXPECT_DOUBLE_EQ(r->fitness, 1.0);
  EXPECT_LT(r->inlier_rmse, 1e-6);
  EXPECT_LT(r->median_nn_distance, 1e-6);
  EXPECT_EQ(r->correspondences, 6000u);
  EXPECT_EQ(r->method, "point_to_point");
  EXPECT_GT(r->iterations, 1);
}

TEST(IcpTest, PointToPlaneRecoversKnownMotion) {
  const PointSet target = Surface(6000, 2);  // no normals: estimated
  const PointSet source = Moved(target, kTruth.inverse());
  const StatusOr<RegistrationResult> r =
      Icp(source, target, kStart, ExactOptions(IcpMethod::kPointToPlane));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_TRUE(r->converged);
  EXPECT_LT(RotationErrorDeg(r->transformation, kTruth), 1e-6 * 180 / M_PI);
  EXPECT_LT(TranslationError(r->transformation, kTruth), 1e-6);
  EXPECT_DOUBLE_EQ(r->fitness, 1.0);
  EXPECT_LT(r->inlier_rmse, 1e-6);
  EXPECT_EQ(r->method, "point_to_plane");
  // Exact target normals give the same answer.
  const PointSet with_normals = Surface(6000, 2, true);
  const StatusOr<RegistrationResult> n =
      Icp(source, with_normals, kStart, ExactOptions(IcpMethod::kPointToPlane));
  ASSERT_TRUE(n.ok());
  EXPECT_LT(RotationErrorDeg(n->transformation, kTruth), 1e-6 * 180 / M_PI);
  EXPECT_LT(TranslationError(n->transformation, kTruth), 1e-6);
}

TEST(IcpTest, DifferentSamplingConvergesCloseToTruth) {
  // Source and target sample the surface independently: no exact pairs, so
  // the answer is as good as the sampling allows (spacing ~2.5 cm).
  const PointSet target = Surface(6000, 3, true);
  const PointSet source = Moved(Surface(6000, 4), kTruth.inverse());
  for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpOptions o = ExactOptions(method);
    const StatusOr<RegistrationResult> r = Icp(source, target, kStart, o);
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r->success);
    // Point-to-point settles in a shallow minimum 0.76 deg away here (it
    // pairs points, not surfaces); point-to-plane gets much closer.
    const double tol_deg = method == IcpMethod::kPointToPlane ? 0.05 : 1.0;
    EXPECT_LT(RotationErrorDeg(r->transformation, kTruth), tol_deg) << IcpMethodName(method);
    EXPECT_LT(TranslationError(r->transformation, kTruth), tol_deg * 0.02) << IcpMethodName(method);
  }
}

TEST(IcpTest, CoarseToFineLevels) {
  const PointSet target = Surface(8000, 5);
  const PointSet source = Moved(target, kTruth.inverse());
  for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpOptions o = ExactOptions(method);
    o.max_correspondence_distance = 0.2;
    o.voxel_levels = {0.1, 0.05, 0};
    const StatusOr<RegistrationResult> r = Icp(source, target, kStart, o);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_LT(RotationErrorDeg(r->transformation, kTruth), 1e-6 * 180 / M_PI);
    EXPECT_LT(TranslationError(r->transformation, kTruth), 1e-6);
    EXPECT_DOUBLE_EQ(r->fitness, 1.0);
    // A last level above 0: metrics still at full resolution.
    o.voxel_levels = {0.1, 0.04};
    const StatusOr<RegistrationResult> coarse = Icp(source, target, kStart, o);
    ASSERT_TRUE(coarse.ok());
    EXPECT_LT(RotationErrorDeg(coarse->transformation, kTruth), 0.5);
    EXPECT_EQ(coarse->correspondences, 8000u);
    EXPECT_GT(coarse->inlier_rmse, 0.0);
  }
}

// 30% of the source points are lifted off the surface (one-sided, 4-9 cm
// along the normal), which biases plain least squares.
PointSet WithOutliers(const PointSet& target, uint64_t seed) {
  PointSet s = target;
  s.normals.resize(3, 0);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> lift(0.04, 0.09);
  std::uniform_real_distribution<double> coin(0, 1);
  for (Eigen::Index i = 0; i < s.positions.cols(); ++i) {
    if (coin(rng) >= 0.3) continue;
    const Eigen::Vector3d p = s.positions.col(i);
    s.positions.col(i) = p + lift(rng) * HeightNormal(p.x(), p.y());
  }
  return Moved(s, kTruth.inverse());
}

TEST(IcpTest, RobustKernelsResistOutliers) {
  const PointSet target = Surface(6000, 6, true);
  const PointSet source = WithOutliers(target, 7);
  const Eigen::Matrix4d start =
      Rigid(Eigen::Vector3d(0.3, 1, 0.2), 1.0, Eigen::Vector3d(0.005, -0.005, 0.004)) * kTruth;
  for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpOptions o = ExactOptions(method);
    o.max_correspondence_distance = 0.1;
    o.max_iterations = 200;
    const StatusOr<RegistrationResult> plain = Icp(source, target, start, o);
    ASSERT_TRUE(plain.ok());
    const double plain_t = TranslationError(plain->transformation, kTruth);
    EXPECT_GT(plain_t, 0.005) << IcpMethodName(method);  // the bias is real
    // Tukey (scale 3.3 cm): outliers get weight 0, inliers are exact.
    o.kernel = RobustKernel::kTukey;
    const StatusOr<RegistrationResult> tukey = Icp(source, target, start, o);
    ASSERT_TRUE(tukey.ok());
    EXPECT_LT(RotationErrorDeg(tukey->transformation, kTruth), 1e-5) << IcpMethodName(method);
    EXPECT_LT(TranslationError(tukey->transformation, kTruth), 1e-6) << IcpMethodName(method);
    // Huber (scale 5 mm): outliers keep a small weight; the bias shrinks.
    o.kernel = RobustKernel::kHuber;
    o.kernel_scale = 0.005;
    const StatusOr<RegistrationResult> huber = Icp(source, target, start, o);
    ASSERT_TRUE(huber.ok());
    EXPECT_LT(TranslationError(huber->transformation, kTruth), 0.2 * plain_t)
        << IcpMethodName(method);
    EXPECT_LT(RotationErrorDeg(huber->transformation, kTruth),
              std::max(0.05, 0.2 * RotationErrorDeg(plain->transformation, kTruth)));
  }
}

TEST(IcpTest, NonOverlappingPairFails) {
  const PointSet target = Surface(3000, 8, true);
  const PointSet source =
      Moved(Surface(3000, 9), Rigid(Eigen::Vector3d::UnitZ(), 0, Eigen::Vector3d(10, 0, 0)));
  for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpOptions o = ExactOptions(method);
    o.max_correspondence_distance = 0.1;
    const StatusOr<RegistrationResult> r = Icp(source, target, Eigen::Matrix4d::Identity(), o);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_FALSE(r->success);
    EXPECT_EQ(r->fitness, 0.0);
    EXPECT_EQ(r->correspondences, 0u);
    EXPECT_NE(r->failure.find("min_fitness"), std::string::npos) << r->failure;
    EXPECT_TRUE(r->transformation.isIdentity());
  }
  // A small overlap, below min_fitness.
  PointSet part = Surface(3000, 10);
  PointSet shifted = part;
  shifted.positions.row(0).array() += 1.9;  // overlaps only x in [0.9, 1]
  IcpOptions o = ExactOptions(IcpMethod::kPointToPoint);
  o.max_correspondence_distance = 0.05;
  o.min_fitness = 0.2;
  const StatusOr<RegistrationResult> r = Icp(shifted, part, Eigen::Matrix4d::Identity(), o);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->success);
  EXPECT_GT(r->fitness, 0.0);
  EXPECT_LT(r->fitness, 0.2);
}

// World points of a surface placed far from the world origin.
TEST(IcpTest, DifferentOriginsGiveTheWorldTransform) {
  const Eigen::Vector3d target_origin(1e7, -2e7, 5e6);
  const PointSet local = Surface(5000, 11, true);
  PointSet target = local;
  target.origin = target_origin;
  // Truth in world coordinates: a rotation about the cloud (at the target
  // origin) plus a shift.
  const Eigen::Matrix4d about =
      Rigid(Eigen::Vector3d(0.3, 0.2, 1), 5.0, Eigen::Vector3d(0.04, 0.02, -0.03));
  Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();
  shift.topRightCorner<3, 1>() = target_origin;
  const Eigen::Matrix4d truth = shift * about * shift.inverse();
  for (const Eigen::Vector3d& source_origin :
       {Eigen::Vector3d(target_origin + Eigen::Vector3d(5, -3, 2)), Eigen::Vector3d(0, 0, 0),
        Eigen::Vector3d(-1e7, 3e7, 0)}) {
    // Source world points: about^-1 applied around the target origin, then
    // stored relative to source_origin.
    PointSet source;
    source.origin = source_origin;
    source.positions =
        (about.inverse().topLeftCorner<3, 3>() * local.positions).colwise() +
        Eigen::Vector3d(about.inverse().topRightCorner<3, 1>() + (target_origin - source_origin));
    const Eigen::Matrix4d start = shift *
                                  Rigid(Eigen::Vector3d(1, 0, 0), 2, Eigen::Vector3d(0.02, 0, 0)) *
                                  about * shift.inverse();
    for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
      const StatusOr<RegistrationResult> r = Icp(source, target, start, ExactOptions(method));
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      EXPECT_TRUE(r->success);
      EXPECT_LT(RotationErrorDeg(r->transformation, truth), 1e-6 * 180 / M_PI);
      // Compare where both transforms put a source world point (1e7 m
      // coordinates: TranslationError would measure at the world origin).
      const Eigen::Vector4d w(source_origin.x() + source.positions(0, 0),
                              source_origin.y() + source.positions(1, 0),
                              source_origin.z() + source.positions(2, 0), 1);
      EXPECT_LT((r->transformation * w - truth * w).norm(), 1e-6)
          << IcpMethodName(method) << " source origin " << source_origin.transpose();
      EXPECT_LT(r->inlier_rmse, 1e-5);
      // EvaluateRegistration agrees.
      const RegistrationResult e = EvaluateRegistration(source, target, r->transformation, 0.01);
      EXPECT_DOUBLE_EQ(e.fitness, 1.0);
      EXPECT_LT(e.inlier_rmse, 1e-5);
      EXPECT_TRUE(e.success);
    }
  }
}

TEST(IcpTest, ThreadCountDoesNotChangeTheResult) {
  const PointSet target = Surface(5000, 12);
  const PointSet source = Moved(Surface(5000, 13), kTruth.inverse());
  IcpOptions o = ExactOptions(IcpMethod::kPointToPlane);
  o.max_iterations = 10;
  o.threads = 1;
  const StatusOr<RegistrationResult> one = Icp(source, target, kStart, o);
  o.threads = 2;
  const StatusOr<RegistrationResult> two = Icp(source, target, kStart, o);
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(one->transformation, two->transformation);
  EXPECT_EQ(one->inlier_rmse, two->inlier_rmse);
}

// Once the pose settles, passes skip most searches (proven margins): the
// final correspondences must still be exactly those of a fresh search.
TEST(IcpTest, SkippedSearchesChangeNothing) {
  // The target covers x < 0.3 only: a third of the source has no match.
  const PointSet full = Surface(6000, 19, true);
  std::vector<bool> keep(full.size());
  for (size_t i = 0; i < full.size(); ++i)
    keep[i] = full.positions(0, static_cast<Eigen::Index>(i)) < 0.3;
  const PointSet target = full.Select(keep);
  const PointSet source = Moved(Surface(6000, 20), kTruth.inverse());
  for (IcpMethod method : {IcpMethod::kPointToPlane, IcpMethod::kPointToPoint}) {
    IcpOptions o = ExactOptions(method);
    o.max_correspondence_distance = 0.08;
    o.max_iterations = 60;
    o.relative_fitness = o.relative_rmse = 0;  // all 60 iterations
    const StatusOr<RegistrationResult> r = Icp(source, target, kStart, o);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->iterations, 60);
    const RegistrationResult e = EvaluateRegistration(source, target, r->transformation, 0.08);
    EXPECT_EQ(r->correspondences, e.correspondences) << IcpMethodName(method);
    EXPECT_NEAR(r->inlier_rmse, e.inlier_rmse, 1e-12 * e.inlier_rmse);
    EXPECT_NEAR(r->median_nn_distance, e.median_nn_distance, 1e-12);
    EXPECT_GT(r->fitness, 0.55);
    EXPECT_LT(r->fitness, 0.8);
  }
}

TEST(IcpTest, Gicp) {
  const PointSet target = Surface(4000, 14);
  const PointSet source = Moved(Surface(4000, 15), kTruth.inverse());
  IcpOptions o = ExactOptions(IcpMethod::kGicp);
  o.max_correspondence_distance = 0.2;
  const StatusOr<RegistrationResult> r = Icp(source, target, kStart, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success);
  EXPECT_EQ(r->method, "gicp");
  EXPECT_LT(RotationErrorDeg(r->transformation, kTruth), 0.3);
  EXPECT_LT(TranslationError(r->transformation, kTruth), 0.006);
}

TEST(IcpTest, EvaluateRegistration) {
  const PointSet target = Surface(3000, 16);
  const PointSet source = Moved(target, kTruth.inverse());
  const RegistrationResult good = EvaluateRegistration(source, target, kTruth, 0.01);
  EXPECT_TRUE(good.success);
  EXPECT_DOUBLE_EQ(good.fitness, 1.0);
  EXPECT_LT(good.inlier_rmse, 1e-12);
  EXPECT_EQ(good.correspondences, 3000u);
  EXPECT_EQ(good.transformation, kTruth);
  const RegistrationResult bad =
      EvaluateRegistration(source, target, Eigen::Matrix4d::Identity(), 0.001, 0.5);
  EXPECT_FALSE(bad.success);
  EXPECT_LT(bad.fitness, 0.5);
  EXPECT_FALSE(bad.failure.empty());
  const RegistrationResult empty = EvaluateRegistration(PointSet{}, target, kTruth, 0.01);
  EXPECT_FALSE(empty.success);
  EXPECT_NE(empty.failure.find("empty"), std::string::npos);
}

TEST(IcpTest, BadInput) {
  const PointSet target = Surface(100, 17);
  const IcpOptions o = ExactOptions(IcpMethod::kPointToPlane);
  // Empty clouds.
  StatusOr<RegistrationResult> r = Icp(PointSet{}, target, Eigen::Matrix4d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("source cloud is empty"), std::string::npos)
      << r.status().message();
  r = Icp(target, PointSet{}, Eigen::Matrix4d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("target cloud is empty"), std::string::npos);
  // One point.
  PointSet one;
  one.positions = Eigen::Vector3d(1, 2, 3);
  r = Icp(one, target, Eigen::Matrix4d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("1 finite point"), std::string::npos) << r.status().message();
  r = Icp(target, one, Eigen::Matrix4d::Identity(), ExactOptions(IcpMethod::kPointToPoint));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("target"), std::string::npos);
  // A collinear target without normals: they cannot be estimated.
  PointSet line;
  line.positions.resize(3, 50);
  for (int i = 0; i < 50; ++i) line.positions.col(i) = Eigen::Vector3d(0.01 * i, 0, 0);
  r = Icp(line, line, Eigen::Matrix4d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("normal"), std::string::npos) << r.status().message();
  // ... while point-to-point runs.
  EXPECT_TRUE(
      Icp(line, line, Eigen::Matrix4d::Identity(), ExactOptions(IcpMethod::kPointToPoint)).ok());
  // Bad initial transforms.
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity() * 2;
  scaled(3, 3) = 1;
  r = Icp(target, target, scaled, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("rigid"), std::string::npos);
  Eigen::Matrix4d nan = Eigen::Matrix4d::Identity();
  nan(0, 3) = NAN;
  EXPECT_FALSE(Icp(target, target, nan, o).ok());
  // Bad options.
  IcpOptions bad = o;
  bad.max_correspondence_distance = 0;
  r = Icp(target, target, Eigen::Matrix4d::Identity(), bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("max_correspondence_distance"), std::string::npos);
}

TEST(IcpTest, Cancellation) {
  const PointSet target = Surface(2000, 18);
  const PointSet source = Moved(target, kTruth.inverse());
  IcpOptions o = ExactOptions(IcpMethod::kPointToPlane);
  std::atomic<int> calls{0};
  o.cancelled = [&calls]() { return ++calls > 3; };
  const StatusOr<RegistrationResult> r = Icp(source, target, kStart, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
}

TEST(IcpOptionsTest, Check) {
  IcpOptions o;
  EXPECT_TRUE(o.Check().ok());
  auto expect_bad = [](const IcpOptions& x, const std::string& field) {
    const Status s = x.Check();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << field;
    EXPECT_NE(s.message().find(field), std::string::npos) << s.message();
  };
  IcpOptions x = o;
  x.max_correspondence_distance = -1;
  expect_bad(x, "max_correspondence_distance");
  x = o;
  x.max_correspondence_distance = INFINITY;
  expect_bad(x, "max_correspondence_distance");
  x = o;
  x.max_iterations = 0;
  expect_bad(x, "max_iterations");
  x = o;
  x.relative_rmse = -1;
  expect_bad(x, "relative_rmse");
  x = o;
  x.kernel_scale = -0.1;
  expect_bad(x, "kernel_scale");
  x = o;
  x.voxel_levels = {0.01, 0.02};
  expect_bad(x, "strictly decreasing");
  x = o;
  x.voxel_levels = {0.01, 0, 0};
  expect_bad(x, "strictly decreasing");
  x = o;
  x.voxel_levels = {-0.01};
  expect_bad(x, "voxel_levels[0]");
  x = o;
  x.normal_neighbors = 2;
  expect_bad(x, "normal_neighbors");
  x = o;
  x.min_fitness = 1.5;
  expect_bad(x, "min_fitness");
  x = o;
  x.threads = -1;
  expect_bad(x, "threads");
}

TEST(RegistrationNamesTest, RoundTrip) {
  for (IcpMethod m : {IcpMethod::kPointToPoint, IcpMethod::kPointToPlane, IcpMethod::kGicp}) {
    const StatusOr<IcpMethod> back = IcpMethodFromName(IcpMethodName(m));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, m);
  }
  for (RobustKernel k : {RobustKernel::kNone, RobustKernel::kHuber, RobustKernel::kTukey}) {
    const StatusOr<RobustKernel> back = RobustKernelFromName(RobustKernelName(k));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, k);
  }
  const StatusOr<IcpMethod> typo = IcpMethodFromName("point_to_plain");
  ASSERT_FALSE(typo.ok());
  EXPECT_NE(typo.status().message().find("did you mean point_to_plane"), std::string::npos)
      << typo.status().message();
  const StatusOr<RobustKernel> bad = RobustKernelFromName("cauchy");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("none, huber, tukey"), std::string::npos);
}

TEST(TransformErrorTest, RotationAndTranslation) {
  const Eigen::Matrix4d a = Rigid(Eigen::Vector3d(1, 2, 3), 30, Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR(RotationErrorDeg(a, a), 0.0, 1e-12);
  EXPECT_NEAR(TranslationError(a, a), 0.0, 1e-12);
  const Eigen::Matrix4d d = Rigid(Eigen::Vector3d(0, 1, 1), 1e-5, Eigen::Vector3d(0.3, 0, -0.4));
  EXPECT_NEAR(RotationErrorDeg(d * a, a), 1e-5, 1e-12);  // small angles stay accurate
  EXPECT_NEAR(TranslationError(d * a, a), 0.5, 1e-12);
  EXPECT_NEAR(RotationErrorDeg(Rigid(Eigen::Vector3d(1, 0, 0), 179.5, Eigen::Vector3d::Zero()),
                               Eigen::Matrix4d::Identity()),
              179.5, 1e-9);
}

TEST(TransformFileTest, RoundTripAndErrors) {
  test::TempDir dir;
  const Eigen::Matrix4d t =
      Rigid(Eigen::Vector3d(0.1, 0.7, -0.2), 33.3, Eigen::Vector3d(1.0 / 3, -2e6, 0.1));
  const std::string path = dir.Sub("sub/t.txt");
  ASSERT_TRUE(WriteTransform(path, t, "bun045 -> bun000\nsecond line").ok());
  const std::string text = test::Slurp(path);
  EXPECT_EQ(text.rfind("# bun045 -> bun000\n# second line\n", 0), 0u) << text;
  const StatusOr<Eigen::Matrix4d> back = ReadTransform(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(*back, t);  // bit exact

  auto error_of = [&](const std::string& content) {
    test::Spit(dir.Sub("bad.txt"), content);
    const StatusOr<Eigen::Matrix4d> r = ReadTransform(dir.Sub("bad.txt"));
    EXPECT_FALSE(r.ok()) << content;
    return r.ok() ? std::string() : r.status().message();
  };
  const std::string bad = dir.Sub("bad.txt");
  // Comments, blank lines, commas and CRLF are fine.
  test::Spit(bad, "# header\n\n1, 0, 0, 5\r\n0 1 0 6 # row 2\n 0 0 1 7\n0 0 0 1\n\n");
  const StatusOr<Eigen::Matrix4d> ok = ReadTransform(bad);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ((*ok)(2, 3), 7);
  EXPECT_EQ(error_of("1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n"),
            bad + ":2:5: expected a number, found 'x'");
  EXPECT_EQ(error_of("1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n"),
            bad + ":2:6: expected 4 numbers in row 2 of the 4x4 matrix, found 3");
  EXPECT_EQ(error_of("1 0 0 0 9\n"),
            bad + ":1:9: expected 4 numbers in row 1 of the 4x4 matrix, found 5");
  EXPECT_EQ(error_of("1 0 0 0\n0 1 0 0\n"),
            bad + ":3: expected 4 rows of 4 numbers (a 4x4 row-major matrix), found 2 rows");
  EXPECT_EQ(error_of("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n1 1 1 1\n"),
            bad + ":5:1: expected the end of the 4x4 matrix, found a fifth row");
  EXPECT_EQ(error_of("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n"),
            bad + ":4:1: expected the last row of a rigid transform to be 0 0 0 1");
  EXPECT_NE(
      error_of("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").find(":1:7: expected a finite number"),
      std::string::npos);
  EXPECT_NE(error_of("").find("found 0 rows"), std::string::npos);
  const StatusOr<Eigen::Matrix4d> missing = ReadTransform(dir.Sub("missing.txt"));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("missing.txt"), std::string::npos);
  EXPECT_FALSE(WriteTransform(dir.Sub("nan.txt"), Eigen::Matrix4d::Constant(NAN)).ok());
}

}  // namespace
}  // namespace percept::cloud
