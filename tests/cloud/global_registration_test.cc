// GlobalRegistration (FPFH + RANSAC) on synthetic surfaces with a known
// motion: recovery from a large rotation, reproducibility, different local
// origins, unrelated clouds, bad options and too-small inputs.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "percept/cloud/registration.h"
#include "percept/core/point_set.h"
#include "percept/core/status.h"

namespace percept::cloud {
namespace {

// A smooth, non-symmetric height field over [-0.5, 0.5]^2 m: a tilt plus
// random Gaussian bumps of several widths (fixed by `shape_seed`), sampled at
// `n` uniformly random (x, y) positions (drawn from `sample_seed`). With
// `normals`, the exact upward surface normals come along.
PointSet BumpySurface(size_t n, uint32_t shape_seed, uint32_t sample_seed, bool normals = false) {
  std::mt19937 shape(shape_seed);
  std::uniform_real_distribution<double> u(-1, 1);
  struct Bump {
    Eigen::Vector2d c;
    double a, s;
  };
  std::vector<Bump> bumps;
  for (int k = 0; k < 14; ++k) {
    bumps.push_back({Eigen::Vector2d(0.5 * u(shape), 0.5 * u(shape)), 0.08 * u(shape),
                     0.06 + 0.05 * (u(shape) + 1)});
  }
  const Eigen::Vector2d tilt(0.15 * u(shape), 0.15 * u(shape));
  std::mt19937 sample(sample_seed);
  PointSet points;
  points.positions.resize(3, static_cast<Eigen::Index>(n));
  if (normals) points.normals.resize(3, static_cast<Eigen::Index>(n));
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d xy(0.5 * u(sample), 0.5 * u(sample));
    double z = tilt.dot(xy);
    Eigen::Vector2d grad = tilt;
    for (const Bump& b : bumps) {
      const double e = b.a * std::exp(-(xy - b.c).squaredNorm() / (2 * b.s * b.s));
      z += e;
      grad -= e * (xy - b.c) / (b.s * b.s);
    }
    const auto c = static_cast<Eigen::Index>(i);
    points.positions.col(c) << xy, z;
    if (normals) points.normals.col(c) = Eigen::Vector3d(-grad.x(), -grad.y(), 1).normalized().cast<float>();
  }
  return points;
}

PointSet Transformed(const PointSet& points, const Eigen::Matrix4d& t) {
  PointSet out = points;
  out.positions = (t.topLeftCorner<3, 3>() * points.positions).colwise() +
                  t.topRightCorner<3, 1>();
  if (points.HasNormals()) out.normals = t.topLeftCorner<3, 3>().cast<float>() * points.normals;
  return out;
}

Eigen::Matrix4d Motion(double angle_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(angle_deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  m.topRightCorner<3, 1>() = t;
  return m;
}

// Errors of estimate a against truth b, computed here independently of the
// library: rotation angle of R_a R_b^T (degrees) and |t_a - t_b| (metres).
double RotErrDeg(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d d = a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose();
  return Eigen::AngleAxisd(d).angle() * 180 / M_PI;
}
double TransErr(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
}

GlobalOptions SurfaceOptions() {
  GlobalOptions options;
  options.voxel = 0.02;  // ~2500 points of the 1 m x 1 m surface
  options.seed = 3;
  return options;
}

// 90 degrees about a skew axis plus 0.6 m; source and target are independent
// samplings of the surface, so no point is exactly shared.
const Eigen::Matrix4d kTruth = Motion(90, Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0.3, -0.2, 0.5));

TEST(GlobalRegistrationTest, RecoversLargeRotation) {
  // With the clouds' own normals (which fix the side of the estimated ones)
  // and without (normals then face the world origin, which the motion moves:
  // the harder case).
  for (const bool normals : {true, false}) {
    SCOPED_TRACE(normals ? "with normals" : "without normals");
    const PointSet source = BumpySurface(40000, 11, 1, normals);
    const PointSet target = Transformed(BumpySurface(40000, 11, 2, normals), kTruth);
    const StatusOr<RegistrationResult> r = GlobalRegistration(source, target, SurfaceOptions());
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_TRUE(r->success) << r->failure;
    EXPECT_EQ(r->method, "fpfh_ransac");
    EXPECT_GT(r->iterations, 0);
    EXPECT_GT(r->fitness, 0.8);
    std::printf("%s normals: %.3f deg, %.2f mm, fitness %.3f, %d trials\n",
                normals ? "with" : "without", RotErrDeg(r->transformation, kTruth),
                1e3 * TransErr(r->transformation, kTruth), r->fitness, r->iterations);
    // Measured: 0.002 degrees and 0.02 mm both ways (the final point-to-plane
    // polish on a fully overlapping smooth surface); margins 1 degree and
    // 1 cm (half a voxel).
    EXPECT_LT(RotErrDeg(r->transformation, kTruth), 1.0);
    EXPECT_LT(TransErr(r->transformation, kTruth), 0.01);
  }
}

TEST(GlobalRegistrationTest, SameSeedSameResult) {
  const PointSet source = BumpySurface(20000, 12, 1);
  const PointSet target = Transformed(BumpySurface(20000, 12, 2), kTruth);
  GlobalOptions options = SurfaceOptions();
  options.seed = 42;
  const StatusOr<RegistrationResult> a = GlobalRegistration(source, target, options);
  const StatusOr<RegistrationResult> b = GlobalRegistration(source, target, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->transformation, b->transformation);  // bit for bit
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_EQ(a->fitness, b->fitness);
}

TEST(GlobalRegistrationTest, DifferentOriginsGiveWorldTransform) {
  // The geometry of RecoversLargeRotation placed 5 km from the world origin,
  // each cloud stored relative to its own local origin (as clouds with large
  // georeferenced coordinates are).
  const Eigen::Vector3d w(5000, -3000, 200);
  PointSet source = BumpySurface(40000, 11, 1, true);
  PointSet target = Transformed(BumpySurface(40000, 11, 2, true), kTruth);
  source.origin = w + Eigen::Vector3d(1, 2, 3);
  target.origin = w + Eigen::Vector3d(-10, -4, -1);
  source.positions.colwise() += w - source.origin;
  target.positions.colwise() += w - target.origin;
  // In world coordinates: p_t = R (p_s - w) + t + w.
  Eigen::Matrix4d world_truth = kTruth;
  world_truth.topRightCorner<3, 1>() += w - kTruth.topLeftCorner<3, 3>() * w;
  const StatusOr<RegistrationResult> r = GlobalRegistration(source, target, SurfaceOptions());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_LT(RotErrDeg(r->transformation, world_truth), 1.0);
  // Where the source points land in world coordinates (the translation part
  // alone mixes in R * w, a 6 km lever arm).
  double worst = 0;
  for (Eigen::Index i = 0; i < source.positions.cols(); i += 97) {
    const Eigen::Vector3d p = source.positions.col(i) + source.origin;
    const Eigen::Vector3d got = r->transformation.topLeftCorner<3, 3>() * p +
                                r->transformation.topRightCorner<3, 1>();
    const Eigen::Vector3d want = world_truth.topLeftCorner<3, 3>() * p +
                                 world_truth.topRightCorner<3, 1>();
    worst = std::max(worst, (got - want).norm());
  }
  EXPECT_LT(worst, 0.02);
}

// Clutter with no large smooth sheet: the surfaces of `count` spheres
// (radius 0.04-0.12 m) and `count` randomly rotated boxes (edges 0.05-0.25
// m) scattered in a 1 m cube, n points in all.
PointSet Clutter(size_t n, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  struct Shape {
    bool box;
    Eigen::Vector3d centre, size;  // sphere: size.x() is the radius
    Eigen::Matrix3d rotation;
  };
  std::vector<Shape> shapes;
  for (int k = 0; k < 2 * count; ++k) {
    Shape s;
    s.box = k % 2 == 1;
    s.centre = 0.5 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    s.size = s.box ? Eigen::Vector3d(0.15 + 0.1 * u(rng), 0.15 + 0.1 * u(rng), 0.15 + 0.1 * u(rng))
                   : Eigen::Vector3d::Constant(0.08 + 0.04 * u(rng));
    s.rotation = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
    shapes.push_back(s);
  }
  PointSet points;
  points.positions.resize(3, static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    const Shape& s = shapes[static_cast<size_t>(i) % shapes.size()];
    Eigen::Vector3d p;
    if (s.box) {
      // A point on a random face of the box [-size/2, size/2].
      p = 0.5 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      const int axis = static_cast<int>(rng() % 3);
      p(axis) = (rng() % 2 == 0) ? 0.5 : -0.5;
      p = p.cwiseProduct(s.size);
    } else {
      p = s.size.x() * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    }
    points.positions.col(i) = s.centre + s.rotation * p;
  }
  return points;
}

TEST(GlobalRegistrationTest, UnrelatedCloudsFail) {
  // The bumpy surface against clutter of spheres and boxes: hardly any
  // feature finds a mutual match, and no rigid motion overlays the two.
  const PointSet source = BumpySurface(20000, 13, 1, true);
  for (uint32_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const StatusOr<RegistrationResult> r =
        GlobalRegistration(source, Clutter(20000, 6, seed), SurfaceOptions());
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    std::printf("unrelated, seed %u: fitness %.3f: %s\n", seed, r->fitness, r->failure.c_str());
    EXPECT_FALSE(r->success);
    EXPECT_LT(r->fitness, 0.1);
    EXPECT_FALSE(r->failure.empty());
  }
  // Two different bumpy surfaces do look alike locally and overlay in part:
  // measured fitness 0.14-0.53 for shapes 21-25, above the default
  // min_fitness 0.1 (fitness alone cannot tell a partial overlay from a
  // poor true overlap). With min_fitness 0.9, which the true motion clears
  // (fitness 1.0 in RecoversLargeRotation), they fail and say why.
  GlobalOptions strict = SurfaceOptions();
  strict.min_fitness = 0.9;
  for (uint32_t shape : {21u, 22u, 23u}) {
    SCOPED_TRACE("shape " + std::to_string(shape));
    const PointSet other = Transformed(BumpySurface(20000, shape, 2, true), kTruth);
    const StatusOr<RegistrationResult> r = GlobalRegistration(source, other, strict);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_FALSE(r->success);
    EXPECT_LT(r->fitness, 0.9);
    EXPECT_NE(r->failure.find("min_fitness 0.9"), std::string::npos) << r->failure;
  }
}

TEST(GlobalRegistrationTest, TooFewCorrespondencesIsAFailureNotAnError) {
  // Source: the bumpy surface. Target: a sphere, whose FPFH histograms all
  // look alike, so hardly any source feature has a mutual match.
  const PointSet source = BumpySurface(20000, 13, 1);
  PointSet sphere;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 1);
  sphere.positions.resize(3, 20000);
  for (Eigen::Index i = 0; i < sphere.positions.cols(); ++i) {
    sphere.positions.col(i) = 0.3 * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  }
  const StatusOr<RegistrationResult> r = GlobalRegistration(source, sphere, SurfaceOptions());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->success);
  EXPECT_NE(r->failure.find("FPFH correspondences"), std::string::npos) << r->failure;
  EXPECT_NE(r->failure.find("at least 3"), std::string::npos) << r->failure;
}

TEST(GlobalRegistrationTest, BadOptionsAreInvalidArgument) {
  const PointSet cloud = BumpySurface(2000, 14, 1);
  struct Case {
    const char* field;
    void (*set)(GlobalOptions*);
  };
  const Case cases[] = {
      {"voxel", [](GlobalOptions* o) { o->voxel = 0; }},
      {"voxel", [](GlobalOptions* o) { o->voxel = std::nan(""); }},
      {"normal_radius", [](GlobalOptions* o) { o->normal_radius = -1; }},
      {"feature_radius", [](GlobalOptions* o) { o->feature_radius = INFINITY; }},
      {"max_correspondence_distance", [](GlobalOptions* o) { o->max_correspondence_distance = -0.1; }},
      {"max_iterations", [](GlobalOptions* o) { o->max_iterations = 0; }},
      {"confidence", [](GlobalOptions* o) { o->confidence = 1.5; }},
      {"edge_similarity", [](GlobalOptions* o) { o->edge_similarity = 1; }},
      {"min_fitness", [](GlobalOptions* o) { o->min_fitness = -0.5; }},
      {"threads", [](GlobalOptions* o) { o->threads = -2; }},
  };
  for (const Case& c : cases) {
    GlobalOptions options = SurfaceOptions();
    c.set(&options);
    const Status check = options.Check();
    EXPECT_EQ(check.code(), StatusCode::kInvalidArgument) << c.field;
    EXPECT_NE(check.message().find(std::string("GlobalOptions.") + c.field), std::string::npos)
        << check.message();
    EXPECT_NE(check.message().find("got"), std::string::npos) << check.message();
    const StatusOr<RegistrationResult> r = GlobalRegistration(cloud, cloud, options);
    ASSERT_FALSE(r.ok()) << c.field;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.field;
  }
  EXPECT_TRUE(SurfaceOptions().Check().ok());
  EXPECT_TRUE(GlobalOptions().Check().ok());
}

TEST(GlobalRegistrationTest, EmptyAndTooSmallClouds) {
  const PointSet cloud = BumpySurface(20000, 15, 1);
  const PointSet empty;
  StatusOr<RegistrationResult> r = GlobalRegistration(empty, cloud, SurfaceOptions());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("source cloud is empty"), std::string::npos)
      << r.status().message();
  r = GlobalRegistration(cloud, empty, SurfaceOptions());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("target cloud is empty"), std::string::npos)
      << r.status().message();

  // Five points: too few for features after downsampling.
  const PointSet tiny = BumpySurface(5, 15, 2);
  r = GlobalRegistration(tiny, cloud, SurfaceOptions());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("source"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("smaller voxel"), std::string::npos)
      << r.status().message();

  // Enough points but too sparse for normals within normal_radius.
  GlobalOptions options = SurfaceOptions();
  options.normal_radius = 0.001;
  r = GlobalRegistration(cloud, cloud, options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("normal_radius"), std::string::npos)
      << r.status().message();
}

TEST(GlobalRegistrationTest, Cancelled) {
  const PointSet source = BumpySurface(20000, 16, 1);
  const PointSet target = Transformed(BumpySurface(20000, 16, 2), kTruth);
  GlobalOptions options = SurfaceOptions();
  options.cancelled = [] { return true; };
  const StatusOr<RegistrationResult> r = GlobalRegistration(source, target, options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
}

}  // namespace
}  // namespace percept::cloud
