// GICP (PCL's GeneralizedIterativeClosestPoint behind internal::GicpPcl),
// reached through cloud::Icp with method kGicp: recovery of a known small
// motion between independent samplings of a smooth surface, different local
// origins, and cancellation.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "percept/cloud/registration.h"
#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {
namespace {

// A smooth, non-symmetric surface over [-0.5, 0.5]^2 m (z = a tilt plus
// three Gaussian bumps), sampled at n random positions from `seed`.
PointSet Surface(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  PointSet points;
  points.positions.resize(3, static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    const double x = u(rng), y = u(rng);
    const double z = 0.1 * x - 0.05 * y + 0.12 * std::exp(-((x - 0.2) * (x - 0.2) + y * y) / 0.02) -
                     0.08 * std::exp(-((x + 0.25) * (x + 0.25) + (y - 0.2) * (y - 0.2)) / 0.01) +
                     0.05 * std::exp(-(x * x + (y + 0.3) * (y + 0.3)) / 0.005);
    points.positions.col(i) << x, y, z;
  }
  return points;
}

PointSet Transformed(const PointSet& points, const Eigen::Matrix4d& t) {
  PointSet out = points;
  out.positions = (t.topLeftCorner<3, 3>() * points.positions).colwise() +
                  t.topRightCorner<3, 1>();
  return out;
}

double RotErrDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d d = a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose();
  return Eigen::AngleAxisd(d).angle() * 180 / M_PI;
}
double TransErr(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
}

// 4 degrees about a skew axis and 3 cm: well inside GICP's basin.
Eigen::Matrix4d SmallMotion() {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(4 * M_PI / 180, Eigen::Vector3d(0.3, -1, 0.5).normalized())
          .toRotationMatrix();
  m.topRightCorner<3, 1>() = Eigen::Vector3d(0.02, -0.015, 0.015);
  return m;
}

IcpOptions GicpOptions() {
  IcpOptions o;
  o.method = IcpMethod::kGicp;
  o.max_correspondence_distance = 0.1;
  o.max_iterations = 50;
  return o;
}

TEST(GicpTest, RecoversSmallMotion) {
  const Eigen::Matrix4d truth = SmallMotion();
  // Independent samplings (about 6 mm apart on average): no shared points.
  const PointSet source = Surface(8000, 1);
  const PointSet target = Transformed(Surface(8000, 2), truth);
  const StatusOr<RegistrationResult> r = Icp(source, target, Eigen::Matrix4d::Identity(), GicpOptions());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_EQ(r->method, "gicp");
  EXPECT_GT(r->iterations, 0);
  EXPECT_TRUE(r->converged);
  EXPECT_GT(r->fitness, 0.95);
  std::printf("GICP: %.4f deg, %.3f mm, %d iterations\n", RotErrDeg(r->transformation, truth),
              1e3 * TransErr(r->transformation, truth), r->iterations);
  // Measured 0.04 degrees and 0.07 mm (20000 points); margins 0.2 degrees
  // and 2 mm.
  EXPECT_LT(RotErrDeg(r->transformation, truth), 0.2);
  EXPECT_LT(TransErr(r->transformation, truth), 0.002);
}

TEST(GicpTest, DifferentOrigins) {
  // The same motion, both clouds stored relative to far-away local origins
  // (5 km): GicpPcl works in float, so the shift to one local frame matters.
  const Eigen::Matrix4d truth = SmallMotion();
  const Eigen::Vector3d w(5000, -3000, 200);
  PointSet source = Surface(8000, 1);
  PointSet target = Transformed(Surface(8000, 2), truth);
  source.origin = w + Eigen::Vector3d(3, -1, 0);
  target.origin = w + Eigen::Vector3d(-2, 4, 1);
  source.positions.colwise() += w - source.origin;
  target.positions.colwise() += w - target.origin;
  Eigen::Matrix4d world_truth = truth;  // p_t = R (p_s - w) + t + w
  world_truth.topRightCorner<3, 1>() += w - truth.topLeftCorner<3, 3>() * w;
  Eigen::Matrix4d init = Eigen::Matrix4d::Identity();
  const StatusOr<RegistrationResult> r = Icp(source, target, init, GicpOptions());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_LT(RotErrDeg(r->transformation, world_truth), 0.2);
  // Where a source point lands, in world coordinates (the translation part
  // alone carries R * w).
  const Eigen::Vector3d p = source.positions.col(0) + source.origin;
  const Eigen::Vector3d got =
      r->transformation.topLeftCorner<3, 3>() * p + r->transformation.topRightCorner<3, 1>();
  const Eigen::Vector3d want =
      world_truth.topLeftCorner<3, 3>() * p + world_truth.topRightCorner<3, 1>();
  EXPECT_LT((got - want).norm(), 0.002);
}

TEST(GicpTest, Cancelled) {
  const PointSet source = Surface(5000, 1);
  const PointSet target = Transformed(Surface(5000, 2), SmallMotion());
  IcpOptions o = GicpOptions();
  int calls = 0;
  // Lets ICP's own checks pass, then cancels from inside GICP's iterations.
  o.cancelled = [&calls] { return ++calls > 3; };
  const StatusOr<RegistrationResult> r = Icp(source, target, Eigen::Matrix4d::Identity(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
}

}  // namespace
}  // namespace percept::cloud
