#include "percept/cloud/primitives.h"

#include <cmath>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace percept::cloud {
namespace {

TEST(PrimitivesTest, BiquadraticRecoversItsCoefficients) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 1e-4);
  const double a[6] = {0.3, -0.2, 0.5, 1.1, -0.7, 0.25};
  Eigen::Matrix3Xd p(3, 2000);
  for (int i = 0; i < 2000; ++i) {
    // Off-centre and large offsets, to exercise the conditioning.
    const double x = 100 + u(rng), y = -50 + u(rng);
    p.col(i) << x, y, a[0] + a[1] * x + a[2] * y + a[3] * x * x + a[4] * x * y + a[5] * y * y + noise(rng);
  }
  StatusOr<Biquadratic> q = FitBiquadratic(p);
  ASSERT_TRUE(q.ok()) << q.status().message();
  // Quadratic terms exactly; the surface itself within the noise.
  EXPECT_NEAR(q->a(3), a[3], 1e-4);
  EXPECT_NEAR(q->a(4), a[4], 1e-4);
  EXPECT_NEAR(q->a(5), a[5], 1e-4);
  EXPECT_NEAR(q->rms, 1e-4, 2e-5);
  for (int i = 0; i < 20; ++i) {
    const double x = 100 + u(rng), y = -50 + u(rng);
    const double truth = a[0] + a[1] * x + a[2] * y + a[3] * x * x + a[4] * x * y + a[5] * y * y;
    EXPECT_NEAR(q->Evaluate(x, y), truth, 1e-4);
  }
  EXPECT_EQ(FitBiquadratic(p.leftCols(5)).status().code(), StatusCode::kFailedPrecondition);
}

TEST(PrimitivesTest, SphereUnderNoiseAndOutliers) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d c(0.4, -0.1, 1.2);
  const double r = 0.15;
  PointSet p;
  p.positions.resize(3, 3000);
  for (int i = 0; i < 3000; ++i) {
    if (i < 2000) {
      Eigen::Vector3d d(g(rng), g(rng), std::abs(g(rng)));  // a hemisphere, as a scan sees it
      p.positions.col(i) = c + (r + 0.0005 * g(rng)) * d.normalized();
    } else {
      p.positions.col(i) = c + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.5;  // outliers
    }
  }
  PrimitiveRansacOptions o;
  o.distance = 0.002;
  auto fit = RansacSphere(p, o);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_LT((fit->shape.center - c).norm(), 0.0005);
  EXPECT_NEAR(fit->shape.radius, r, 0.0005);
  EXPECT_GT(fit->inliers.size(), 1950u);
  EXPECT_LT(fit->inliers.size(), 2060u);
  EXPECT_NEAR(fit->rms, 0.0005, 0.0002);
}

TEST(PrimitivesTest, CylinderFromPointsWithNormals) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.2, 0.3, 1).normalized();
  const Eigen::Vector3d base(0.1, 0.2, 0.5);
  const double r = 0.04;
  const Eigen::Vector3d e1 = axis.unitOrthogonal(), e2 = axis.cross(e1);
  PointSet p;
  p.positions.resize(3, 2500);
  p.normals.resize(3, 2500);
  for (int i = 0; i < 2500; ++i) {
    if (i < 2000) {
      const double th = u(rng) * M_PI * 1.2;  // part of the circumference
      const Eigen::Vector3d n = std::cos(th) * e1 + std::sin(th) * e2;
      p.positions.col(i) = base + axis * (u(rng) * 0.2) + (r + 0.0003 * g(rng)) * n;
      p.normals.col(i) = (n + 0.02 * Eigen::Vector3d(g(rng), g(rng), g(rng))).normalized().cast<float>();
    } else {
      p.positions.col(i) = base + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.3;
      p.normals.col(i) = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized().cast<float>();
    }
  }
  PrimitiveRansacOptions o;
  o.distance = 0.0015;
  auto fit = RansacCylinder(p, o);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_GT(std::abs(fit->shape.axis.dot(axis)), std::cos(0.5 * M_PI / 180));
  EXPECT_NEAR(fit->shape.radius, r, 0.0005);
  // The axis passes through `base`.
  const Eigen::Vector3d q = base - fit->shape.point;
  EXPECT_LT((q - fit->shape.axis * fit->shape.axis.dot(q)).norm(), 0.0005);
  EXPECT_GT(fit->inliers.size(), 1950u);
  PointSet no_normals;
  no_normals.positions = p.positions;
  EXPECT_EQ(RansacCylinder(no_normals, o).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace percept::cloud
