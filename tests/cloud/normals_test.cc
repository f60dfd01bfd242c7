#include "percept/cloud/normals.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

namespace percept::cloud {
namespace {

// n points of the sphere of radius r about `centre` (Fibonacci lattice:
// nearly uniform, so every neighbourhood looks alike).
PointSet Sphere(int n, double r, const Eigen::Vector3d& centre = Eigen::Vector3d::Zero()) {
  PointSet s;
  s.positions.resize(3, n);
  const double golden = M_PI * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n;
    const double rho = std::sqrt(1 - z * z);
    const double phi = golden * i;
    s.positions.col(i) = centre + r * Eigen::Vector3d(rho * std::cos(phi), rho * std::sin(phi), z);
  }
  return s;
}

// A cylinder of radius r about the z axis, on a regular grid.
PointSet Cylinder(double r, double height, int around, int along) {
  PointSet s;
  s.positions.resize(3, around * along);
  for (int a = 0; a < along; ++a) {
    for (int k = 0; k < around; ++k) {
      const double phi = 2 * M_PI * (k + 0.5 * (a % 2)) / around;
      s.positions.col(a * around + k) =
          Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), height * (a / (along - 1.0) - 0.5));
    }
  }
  return s;
}

TEST(NormalsTest, PlaneNormalsFaceTheViewpoint) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  // A tilted plane through (0, 0, 5) with unit normal m.
  const Eigen::Vector3d m = Eigen::Vector3d(0.3, -0.2, 1).normalized();
  const Eigen::Vector3d a = m.unitOrthogonal(), b = m.cross(a);
  PointSet s;
  s.positions.resize(3, 3000);
  for (int i = 0; i < 3000; ++i)
    s.positions.col(i) = Eigen::Vector3d(0, 0, 5) + u(rng) * a + u(rng) * b;
  Eigen::VectorXf variation;
  NormalOptions options;
  ASSERT_TRUE(EstimateNormals(&s, options, &variation).ok());
  ASSERT_EQ(s.normals.cols(), 3000);
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d n = s.normals.col(i).cast<double>();
    EXPECT_NEAR(n.norm(), 1.0, 1e-6);
    // Towards the world origin (the default viewpoint) = along -m here.
    EXPECT_GT(n.dot(-m), 1 - 1e-6) << i;
    EXPECT_LT(variation(i), 1e-10f);
  }
  // Another viewpoint, above the plane: normals flip.
  options.viewpoint = Eigen::Vector3d(0, 0, 0) + 10 * m + Eigen::Vector3d(0, 0, 5);
  options.radius = 0.2;
  options.threads = 1;
  ASSERT_TRUE(EstimateNormals(&s, options).ok());
  for (int i = 0; i < 3000; ++i) EXPECT_GT(s.normals.col(i).cast<double>().dot(m), 1 - 1e-6);
}

TEST(NormalsTest, OriginIsHonoured) {
  // A plane z = 0 in world, stored relative to a far origin; the viewpoint
  // (world) below it.
  PointSet s;
  s.origin = Eigen::Vector3d(5e6, -3e6, 100);
  s.positions.resize(3, 400);
  for (int i = 0; i < 400; ++i) {
    s.positions.col(i) = Eigen::Vector3d(i % 20, i / 20, 0) * 0.1 - Eigen::Vector3d(0, 0, 100);
  }
  NormalOptions options;
  options.k = 10;
  options.viewpoint = Eigen::Vector3d(5e6, -3e6, -10);  // world z = -10: below
  ASSERT_TRUE(EstimateNormals(&s, options).ok());
  for (int i = 0; i < 400; ++i) EXPECT_LT(s.normals(2, i), -0.999f);
}

TEST(NormalsTest, SphereNormalsAreRadial) {
  const double r = 2.0;
  const Eigen::Vector3d centre(1, -2, 0.5);
  PointSet s = Sphere(20000, r, centre);
  Eigen::VectorXf variation;
  NormalOptions options;
  options.viewpoint = centre;  // normals point inwards
  ASSERT_TRUE(EstimateNormals(&s, options, &variation).ok());
  double worst = 0, sum = 0;
  for (int i = 0; i < s.positions.cols(); ++i) {
    const Eigen::Vector3d radial = (s.positions.col(i) - centre).normalized();
    const Eigen::Vector3d n = s.normals.col(i).cast<double>();
    const double angle = std::acos(std::min(1.0, -n.dot(radial)));
    worst = std::max(worst, angle);
    sum += angle;
    // A small cap of the sphere: little but non-zero variation.
    EXPECT_GT(variation(i), 0.0f);
    EXPECT_LT(variation(i), 0.01f);
  }
  // PCA tilts a little where the neighbourhood is lopsided (degrees).
  EXPECT_LT(worst * 180 / M_PI, 0.6);
  // (the plane fits the neighbourhood centroid, which sits off the point).
  EXPECT_LT(sum / s.positions.cols() * 180 / M_PI, 0.25);
}

TEST(NormalsTest, SphereCurvatures) {
  const double r = 0.5;
  PointSet s = Sphere(20000, r);
  // Outward normals: a sphere bends away from them, so k1 = k2 = +1/r.
  NormalOptions options;
  options.viewpoint = Eigen::Vector3d(0, 0, 0);
  ASSERT_TRUE(EstimateNormals(&s, options).ok());
  s.normals = -s.normals;
  const StatusOr<Curvatures> c = PrincipalCurvatures(s, options);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->k1.size(), 20000);
  for (int i = 0; i < 20000; ++i) {
    EXPECT_NEAR(c->k1(i), 1 / r, 0.03 / r) << i;
    EXPECT_NEAR(c->k2(i), 1 / r, 0.03 / r) << i;
    EXPECT_GE(c->k1(i), c->k2(i));
    EXPECT_NEAR(c->gaussian(i), 1 / (r * r), 0.05 / (r * r)) << i;
    EXPECT_NEAR(c->mean(i), 1 / r, 0.03 / r) << i;
    // The direction is tangent.
    const Eigen::Vector3d d = c->direction1.col(i).cast<double>();
    EXPECT_NEAR(d.norm(), 1.0, 1e-5);
    EXPECT_NEAR(d.dot(s.positions.col(i).normalized()), 0.0, 0.02);
  }
  // Inward normals flip the signs.
  s.normals = -s.normals;
  const StatusOr<Curvatures> inward = PrincipalCurvatures(s, options);
  ASSERT_TRUE(inward.ok());
  for (int i = 0; i < 20000; i += 97) {
    EXPECT_NEAR(inward->k1(i), -1 / r, 0.03 / r);
    EXPECT_NEAR(inward->mean(i), -1 / r, 0.03 / r);
    EXPECT_NEAR(inward->gaussian(i), 1 / (r * r), 0.05 / (r * r));
  }
}

TEST(NormalsTest, CylinderCurvatures) {
  const double r = 0.3;
  PointSet s = Cylinder(r, 1.0, 200, 200);  // spacing ~9.4 mm around, 5 mm along
  NormalOptions options;
  options.k = 40;
  ASSERT_TRUE(EstimateNormals(&s, options).ok());  // inwards (viewpoint on the axis)
  s.normals = -s.normals;                          // outwards
  const StatusOr<Curvatures> c = PrincipalCurvatures(s, options);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  int checked = 0;
  for (int i = 0; i < s.positions.cols(); ++i) {
    const Eigen::Vector3d p = s.positions.col(i);
    if (std::abs(p.z()) > 0.4) continue;  // away from the rims
    ++checked;
    EXPECT_NEAR(c->k1(i), 1 / r, 0.03 / r) << i;
    EXPECT_NEAR(c->k2(i), 0.0, 0.03 / r) << i;
    EXPECT_NEAR(c->gaussian(i), 0.0, 0.05 / (r * r)) << i;
    EXPECT_NEAR(c->mean(i), 0.5 / r, 0.03 / r) << i;
    // k1 runs around the axis: perpendicular to z and to the radius.
    const Eigen::Vector3d d = c->direction1.col(i).cast<double>();
    EXPECT_LT(std::abs(d.z()), 0.02) << i;
    EXPECT_LT(std::abs(d.dot(Eigen::Vector3d(p.x(), p.y(), 0).normalized())), 0.02) << i;
  }
  EXPECT_GT(checked, 30000);
}

TEST(NormalsTest, HybridRadiusSearch) {
  PointSet s = Sphere(5000, 1.0);
  NormalOptions options;
  options.radius = 0.1;  // ~12 neighbours within, capped at k = 30
  options.viewpoint = Eigen::Vector3d(0, 0, 0);
  ASSERT_TRUE(EstimateNormals(&s, options).ok());
  for (int i = 0; i < 5000; ++i) {
    EXPECT_GT(-s.normals.col(i).cast<double>().dot(s.positions.col(i)), 0.999);
  }
  // A radius too small for 3 neighbours: NaN normals.
  options.radius = 1e-4;
  Eigen::VectorXf variation;
  ASSERT_TRUE(EstimateNormals(&s, options, &variation).ok());
  EXPECT_TRUE(std::isnan(s.normals(0, 10)));
  EXPECT_TRUE(std::isnan(variation(10)));
}

TEST(NormalsTest, DegenerateNeighbourhoods) {
  PointSet s;
  s.positions.resize(3, 5);
  for (int i = 0; i < 5; ++i) s.positions.col(i) = Eigen::Vector3d(i, 0, 0);  // collinear
  NormalOptions options;
  options.k = 3;
  ASSERT_TRUE(EstimateNormals(&s, options).ok());
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(std::isnan(s.normals(0, i)));
  // Two points: fewer than 3 neighbours.
  PointSet two;
  two.positions = Eigen::Matrix3Xd::Random(3, 2);
  ASSERT_TRUE(EstimateNormals(&two, options).ok());
  EXPECT_TRUE(std::isnan(two.normals(0, 0)));
  // Empty clouds are fine.
  PointSet empty;
  ASSERT_TRUE(EstimateNormals(&empty, options).ok());
  EXPECT_EQ(empty.normals.cols(), 0);
}

TEST(NormalsTest, OptionChecks) {
  NormalOptions options;
  EXPECT_TRUE(options.Check().ok());
  options.k = 2;
  EXPECT_EQ(options.Check().code(), StatusCode::kInvalidArgument);
  options = {};
  options.radius = -1;
  EXPECT_EQ(options.Check().code(), StatusCode::kInvalidArgument);
  options = {};
  options.viewpoint = Eigen::Vector3d(NAN, 0, 0);
  EXPECT_EQ(options.Check().code(), StatusCode::kInvalidArgument);
  options = {};
  options.threads = -2;
  EXPECT_EQ(options.Check().code(), StatusCode::kInvalidArgument);
  PointSet s = Sphere(100, 1);
  options = {};
  options.k = 1;
  EXPECT_FALSE(EstimateNormals(&s, options).ok());
  // Curvatures need normals.
  const StatusOr<Curvatures> c = PrincipalCurvatures(s, NormalOptions{});
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(c.status().message().find("normals"), std::string::npos);
}

}  // namespace
}  // namespace percept::cloud
