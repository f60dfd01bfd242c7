// Triangulation: multi-view DLT, the nonlinear point refinement, the angle
// and reprojection helpers, and the RANSAC triangulation of a track.
//
// Cameras look at the origin from a ring of radius 5 (f = 1000 px, 1024x768)
// unless a test says otherwise; margins are stated beside each assertion.
#include "percept/geometry/triangulation.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace percept::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;

Camera MakeCamera(CameraModelId model = CameraModelId::kPinhole) {
  Camera camera;
  camera.model = model;
  camera.width = 1024;
  camera.height = 768;
  camera.params = model == CameraModelId::kSimpleRadial
                      ? std::vector<double>{1000.0, 512.0, 384.0, -0.05}
                      : std::vector<double>{1000.0, 1000.0, 512.0, 384.0};
  return camera;
}

// cam_from_world of a camera at `center` looking at `target` (y down).
Rigid3 LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - center).normalized();
  Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z);
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitX().cross(z);
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x;
  R.row(1) = y;
  R.row(2) = z;
  return Rigid3(Eigen::Quaterniond(R), -(R * center));
}

// Cameras on an arc of the given total angle (degrees) around the origin.
std::vector<Rigid3> Ring(int n, double arc_deg, double radius = 5.0) {
  std::vector<Rigid3> poses;
  for (int i = 0; i < n; ++i) {
    const double a =
        (n == 1 ? 0.0 : (arc_deg * i / (n - 1) - 0.5 * arc_deg)) * kPi / 180.0;
    const Eigen::Vector3d c(radius * std::sin(a), 0.3 * std::cos(3.0 * a),
                            -radius * std::cos(a));
    poses.push_back(LookAt(c, Eigen::Vector3d::Zero()));
  }
  return poses;
}

Eigen::Vector2d ProjectPixel(const Camera& camera, const Rigid3& pose,
                             const Eigen::Vector3d& X) {
  const Eigen::Vector3d xc = pose * X;
  Eigen::Vector2d px;
  EXPECT_TRUE(
      Project(camera.model, camera.params.data(), xc.data(), px.data()));
  return px;
}

Eigen::Vector2d Normalized(const Camera& camera, const Eigen::Vector2d& px) {
  Eigen::Vector3d ray;
  Unproject(camera.model, camera.params.data(), px.data(), ray.data());
  return ray.head<2>();
}

double SumSquaredErrors(const std::vector<const Camera*>& cameras,
                        const std::vector<Rigid3>& poses,
                        const std::vector<Eigen::Vector2d>& pixels,
                        const Eigen::Vector3d& X) {
  double sum = 0.0;
  for (size_t i = 0; i < poses.size(); ++i) {
    const double e = ReprojectionErrorPx(*cameras[i], poses[i], X, pixels[i]);
    sum += e * e;
  }
  return sum;
}

TEST(TriangulationAngleTest, KnownConfigurations) {
  const Eigen::Vector3d c1(-1, 0, 0), c2(1, 0, 0);
  EXPECT_NEAR(TriangulationAngleDeg(c1, c2, Eigen::Vector3d(0, 0, 1)), 90.0,
              1e-12);
  EXPECT_NEAR(
      TriangulationAngleDeg(c1, c2, Eigen::Vector3d(0, 0, std::sqrt(3.0))),
      60.0, 1e-12);
  EXPECT_NEAR(TriangulationAngleDeg(c1, c2, Eigen::Vector3d(0, 5, 0)),
              2.0 * std::atan(0.2) * 180.0 / kPi, 1e-12);
  // Symmetric in the two centres; 180 between them; 0 on the baseline beyond.
  EXPECT_NEAR(TriangulationAngleDeg(c2, c1, Eigen::Vector3d(0, 0, 1)), 90.0,
              1e-12);
  EXPECT_NEAR(TriangulationAngleDeg(c1, c2, Eigen::Vector3d::Zero()), 180.0,
              1e-12);
  EXPECT_NEAR(TriangulationAngleDeg(c1, c2, Eigen::Vector3d(3, 0, 0)), 0.0,
              1e-12);
  // Small angles stay accurate: baseline 2e-6 at distance 1 -> 2e-6 rad.
  EXPECT_NEAR(TriangulationAngleDeg(Eigen::Vector3d(-1e-6, 0, 0),
                                    Eigen::Vector3d(1e-6, 0, 0),
                                    Eigen::Vector3d(0, 0, 1)),
              2e-6 * 180.0 / kPi, 1e-15);
}

TEST(ReprojectionErrorTest, PixelsAndBehindTheCamera) {
  const Camera camera = MakeCamera();
  const Rigid3 identity;
  // (0.1, -0.2, 2) projects to (1000 * 0.05 + 512, 1000 * -0.1 + 384).
  const Eigen::Vector3d X(0.1, -0.2, 2.0);
  EXPECT_NEAR(
      ReprojectionErrorPx(camera, identity, X, Eigen::Vector2d(562, 284)), 0.0,
      1e-12);
  EXPECT_NEAR(
      ReprojectionErrorPx(camera, identity, X, Eigen::Vector2d(565, 288)), 5.0,
      1e-12);
  EXPECT_EQ(
      ReprojectionErrorPx(camera, identity, Eigen::Vector3d(0.1, 0.2, -2.0),
                          Eigen::Vector2d(562, 284)),
      std::numeric_limits<double>::infinity());
  EXPECT_EQ(
      ReprojectionErrorPx(camera, identity, Eigen::Vector3d(0.1, 0.2, 0.0),
                          Eigen::Vector2d(562, 284)),
      std::numeric_limits<double>::infinity());
}

TEST(TriangulateMultiViewTest, ExactWithoutNoise) {
  // 2 to 8 views, random points near the origin and a point far away (50
  // units, 5 deg arc): error < 1e-9 relative to the distance to the cameras.
  const Camera camera = MakeCamera();
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 2; n <= 8; ++n) {
    const std::vector<Rigid3> poses = Ring(n, 40.0);
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::Vector3d X(u(rng), u(rng), u(rng));
      std::vector<Eigen::Vector2d> x;
      for (const Rigid3& p : poses)
        x.push_back(Normalized(camera, ProjectPixel(camera, p, X)));
      Eigen::Vector3d Y;
      ASSERT_TRUE(TriangulateMultiView(poses, x, &Y)) << n;
      EXPECT_LT((Y - X).norm(), 5e-9) << n;
    }
  }
  const std::vector<Rigid3> poses = Ring(3, 5.0);
  const Eigen::Vector3d far(0.0, 0.0, 50.0);
  std::vector<Eigen::Vector2d> x;
  for (const Rigid3& p : poses)
    x.push_back((p * far).head<2>() / (p * far).z());
  Eigen::Vector3d Y;
  ASSERT_TRUE(TriangulateMultiView(poses, x, &Y));
  EXPECT_LT((Y - far).norm(), 55.0 * 1e-9);
}

TEST(TriangulateMultiViewTest, DegenerateInput) {
  const std::vector<Rigid3> poses = Ring(3, 30.0);
  const Eigen::Vector3d X(0.2, 0.1, -0.3);
  std::vector<Eigen::Vector2d> x;
  for (const Rigid3& p : poses) x.push_back((p * X).head<2>() / (p * X).z());
  Eigen::Vector3d Y;
  EXPECT_FALSE(TriangulateMultiView({poses[0]}, {x[0]}, &Y));   // one view
  EXPECT_FALSE(TriangulateMultiView(poses, {x[0], x[1]}, &Y));  // sizes
  EXPECT_FALSE(TriangulateMultiView(poses, x, nullptr));
  // Same centre, different orientations: no baseline.
  const Rigid3 a = LookAt(Eigen::Vector3d(0, 0, -5), Eigen::Vector3d::Zero());
  const Rigid3 b =
      LookAt(Eigen::Vector3d(0, 0, -5), Eigen::Vector3d(0.5, 0, 0));
  EXPECT_FALSE(TriangulateMultiView(
      {a, b},
      {(a * X).head<2>() / (a * X).z(), (b * X).head<2>() / (b * X).z()}, &Y));
  // Parallel rays (a point at infinity).
  const Rigid3 c(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0));
  const Rigid3 d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-1, 0, 0));
  EXPECT_FALSE(TriangulateMultiView(
      {c, d}, {Eigen::Vector2d(0.1, 0.2), Eigen::Vector2d(0.1, 0.2)}, &Y));
  // Non-finite.
  x[1].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(TriangulateMultiView(poses, x, &Y));
}

TEST(TriangulateMultiViewTest, ReturnsAPointBehindTheCameras) {
  // Documented: cheirality is the caller's check. Two cameras looking along
  // +z observe (the normalized coordinates of) a point at z = -4: the rays'
  // lines meet there, behind both cameras, and that point is returned.
  Eigen::Vector3d Y;
  const Rigid3 c1(Eigen::Quaterniond::Identity(),
                  Eigen::Vector3d(1, 0, 0));  // centre (-1,0,0)
  const Rigid3 c2(Eigen::Quaterniond::Identity(),
                  Eigen::Vector3d(-1, 0, 0));  // centre (1,0,0)
  const Eigen::Vector3d behind(0, 0, -4);
  const std::vector<Eigen::Vector2d> xb = {
      (c1 * behind).head<2>() / (c1 * behind).z(),
      (c2 * behind).head<2>() / (c2 * behind).z()};
  ASSERT_TRUE(TriangulateMultiView({c1, c2}, xb, &Y));
  EXPECT_LT((Y - behind).norm(), 1e-9);
  EXPECT_LT((c1 * Y).z(), 0.0);
}

TEST(RefinePointTest, ReducesTheReprojectionErrorOfTheDLT) {
  // 1 px noise, 4 views (SIMPLE_RADIAL), 200 seeded points: per point the
  // refined sum of squared pixel errors is <= the DLT's (it is what is
  // minimised); on average the refined point is no farther from the truth
  // than the DLT's (+5% margin), and the mean squared error drops.
  const Camera camera = MakeCamera(CameraModelId::kSimpleRadial);
  const std::vector<Rigid3> poses = Ring(4, 30.0);
  const std::vector<const Camera*> cameras(4, &camera);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 1.0);
  double dlt_error = 0.0, refined_error = 0.0, dlt_cost = 0.0,
         refined_cost = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d X(u(rng), u(rng), u(rng));
    std::vector<Eigen::Vector2d> pixels, x;
    for (const Rigid3& p : poses) {
      pixels.push_back(ProjectPixel(camera, p, X) +
                       Eigen::Vector2d(noise(rng), noise(rng)));
      x.push_back(Normalized(camera, pixels.back()));
    }
    Eigen::Vector3d dlt;
    ASSERT_TRUE(TriangulateMultiView(poses, x, &dlt));
    Eigen::Vector3d refined = dlt;
    ASSERT_TRUE(RefinePoint(cameras, poses, pixels, &refined));
    const double c0 = SumSquaredErrors(cameras, poses, pixels, dlt);
    const double c1 = SumSquaredErrors(cameras, poses, pixels, refined);
    EXPECT_LE(c1, c0 + 1e-12) << trial;
    dlt_cost += c0;
    refined_cost += c1;
    dlt_error += (dlt - X).norm();
    refined_error += (refined - X).norm();
  }
  EXPECT_LT(refined_cost, dlt_cost);
  EXPECT_LE(refined_error, 1.05 * dlt_error);
}

TEST(RefinePointTest, ConvergesFromAFarStartAndRejectsBadInput) {
  const Camera camera = MakeCamera();
  const std::vector<Rigid3> poses = Ring(3, 40.0);
  const std::vector<const Camera*> cameras(3, &camera);
  const Eigen::Vector3d X(0.3, -0.2, 0.4);
  std::vector<Eigen::Vector2d> pixels;
  for (const Rigid3& p : poses) pixels.push_back(ProjectPixel(camera, p, X));
  Eigen::Vector3d Y = X + Eigen::Vector3d(0.3, 0.2, -0.4);
  ASSERT_TRUE(RefinePoint(cameras, poses, pixels, &Y));
  EXPECT_LT((Y - X).norm(), 1e-8);
  // Null camera, size mismatch, a point behind all cameras but one.
  Eigen::Vector3d Z = X;
  EXPECT_FALSE(RefinePoint({&camera, nullptr, &camera}, poses, pixels, &Z));
  EXPECT_FALSE(RefinePoint(cameras, poses, {pixels[0], pixels[1]}, &Z));
  Z = Eigen::Vector3d(0, 0, -20);  // behind every camera of the ring
  int in_front = 0;
  for (const Rigid3& p : poses) in_front += (p * Z).z() > 0.0;
  ASSERT_EQ(in_front, 0);
  EXPECT_FALSE(RefinePoint(cameras, poses, pixels, &Z));
  EXPECT_EQ(Z, Eigen::Vector3d(0, 0, -20));
}

// --- TriangulateTrack
// ---------------------------------------------------------

struct Track {
  std::vector<Rigid3> poses;
  std::vector<const Camera*> cameras;
  std::vector<Eigen::Vector2d> pixels;
};

Track MakeTrack(const Camera& camera, const std::vector<Rigid3>& poses,
                const Eigen::Vector3d& X, double noise_px,
                std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, noise_px);
  Track t;
  t.poses = poses;
  t.cameras.assign(poses.size(), &camera);
  for (const Rigid3& p : poses)
    t.pixels.push_back(ProjectPixel(camera, p, X) +
                       Eigen::Vector2d(noise(rng), noise(rng)));
  return t;
}

TEST(TriangulateTrackTest, RejectsAnOutlierView) {
  // 6 views over 40 deg, 0.5 px noise; view 2 is displaced by 40 px. Over 50
  // seeded points: the mask is exactly the 5 good views, the point is within
  // 3 cm (RMS over the points < 1 cm; 0.5 px at 5 units is 2.5 mm across the
  // ray), max_angle_deg is the largest angle over inlier pairs.
  const Camera camera = MakeCamera();
  const std::vector<Rigid3> poses = Ring(6, 40.0);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double sum_sq = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d X(u(rng), u(rng), u(rng));
    Track t = MakeTrack(camera, poses, X, 0.5, rng);
    t.pixels[2] += Eigen::Vector2d(40.0, -10.0);
    TriangulationOptions options;
    options.seed = trial;
    const TriangulationResult r =
        TriangulateTrack(t.cameras, t.poses, t.pixels, options);
    ASSERT_TRUE(r.success) << trial;
    const std::vector<bool> expected = {true, true, false, true, true, true};
    EXPECT_EQ(r.inlier_mask, expected) << trial;
    EXPECT_LT((r.point - X).norm(), 0.03) << trial;
    sum_sq += (r.point - X).squaredNorm();
    double max_angle = 0.0;
    for (size_t i = 0; i < poses.size(); ++i)
      for (size_t j = i + 1; j < poses.size(); ++j)
        if (expected[i] && expected[j])
          max_angle = std::max(
              max_angle, TriangulationAngleDeg(poses[i].Center(),
                                               poses[j].Center(), r.point));
    EXPECT_NEAR(r.max_angle_deg, max_angle, 1e-9);
    EXPECT_GT(r.max_angle_deg, 30.0);
  }
  EXPECT_LT(std::sqrt(sum_sq / 50.0), 0.01);
}

TEST(TriangulateTrackTest, RejectsATooSmallAngle) {
  // Three views over a 1 deg arc: the point is seen under <= 1 deg < 1.5 deg.
  // With min_tri_angle_deg 0.5 the same track is accepted.
  const Camera camera = MakeCamera();
  const std::vector<Rigid3> poses = Ring(3, 1.0);
  std::mt19937_64 rng(4);
  const Track t =
      MakeTrack(camera, poses, Eigen::Vector3d(0.1, 0.1, 0.0), 0.0, rng);
  TriangulationOptions options;
  TriangulationResult r =
      TriangulateTrack(t.cameras, t.poses, t.pixels, options);
  EXPECT_FALSE(r.success);
  options.min_tri_angle_deg = 0.5;
  r = TriangulateTrack(t.cameras, t.poses, t.pixels, options);
  EXPECT_TRUE(r.success);
  EXPECT_LT((r.point - Eigen::Vector3d(0.1, 0.1, 0.0)).norm(), 1e-6);
  EXPECT_NEAR(r.max_angle_deg, 1.0, 0.05);
}

TEST(TriangulateTrackTest, PointsBehindTheCamerasAreRejected) {
  // Two cameras side by side looking along +z; the observations are those of
  // a point at z = -4 (behind both): the exact intersection is behind, so no
  // pair gives a model.
  const Camera camera = MakeCamera();
  const Rigid3 c1(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 0, 0));
  const Rigid3 c2(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-1, 0, 0));
  const Eigen::Vector3d behind(0.1, 0.2, -4.0);
  std::vector<Eigen::Vector2d> pixels;
  for (const Rigid3& p : {c1, c2}) {
    const Eigen::Vector3d xc = p * behind;
    pixels.emplace_back(1000.0 * xc.x() / xc.z() + 512.0,
                        1000.0 * xc.y() / xc.z() + 384.0);
  }
  TriangulationResult r =
      TriangulateTrack({&camera, &camera}, {c1, c2}, pixels, {});
  EXPECT_FALSE(r.success);
  // Three views of a point in front of views 0 and 2; view 1 is turned
  // around so that the point is behind it: view 1 is an outlier.
  const std::vector<Rigid3> ring = Ring(3, 40.0);
  std::mt19937_64 rng(5);
  const Eigen::Vector3d X(0.2, -0.1, 0.3);
  Track t = MakeTrack(camera, ring, X, 0.0, rng);
  // Turn view 1 by 180 deg about its y axis and feed the pixel of the point
  // mirrored through its centre: its ray meets X only behind the camera.
  const Eigen::Quaterniond flip(
      Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY()));
  t.poses[1] = Rigid3(flip * ring[1].rotation, flip * ring[1].translation);
  const Eigen::Vector3d mirrored = 2.0 * t.poses[1].Center() - X;
  t.pixels[1] = ProjectPixel(camera, t.poses[1], mirrored);
  EXPECT_EQ(ReprojectionErrorPx(camera, t.poses[1], X, t.pixels[1]),
            std::numeric_limits<double>::infinity());
  r = TriangulateTrack(t.cameras, t.poses, t.pixels, {});
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.inlier_mask, (std::vector<bool>{true, false, true}));
  EXPECT_LT((r.point - X).norm(), 1e-8);
}

TEST(TriangulateTrackTest, InvalidInputAndDeterminism) {
  const Camera camera = MakeCamera();
  const std::vector<Rigid3> poses = Ring(5, 30.0);
  std::mt19937_64 rng(6);
  Track t = MakeTrack(camera, poses, Eigen::Vector3d(0.1, 0.2, 0.3), 1.0, rng);
  t.pixels[1] += Eigen::Vector2d(30, 30);
  t.pixels[3] += Eigen::Vector2d(-30, 25);
  TriangulationOptions options;
  options.seed = 17;
  const TriangulationResult a =
      TriangulateTrack(t.cameras, t.poses, t.pixels, options);
  const TriangulationResult b =
      TriangulateTrack(t.cameras, t.poses, t.pixels, options);
  ASSERT_TRUE(a.success);
  EXPECT_EQ(a.point, b.point);
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.inlier_mask, (std::vector<bool>{true, false, true, false, true}));

  EXPECT_FALSE(
      TriangulateTrack({&camera}, {poses[0]}, {t.pixels[0]}, options).success);
  EXPECT_FALSE(
      TriangulateTrack(t.cameras, t.poses, {t.pixels[0], t.pixels[1]}, options)
          .success);
  std::vector<const Camera*> with_null = t.cameras;
  with_null[2] = nullptr;
  EXPECT_FALSE(TriangulateTrack(with_null, t.poses, t.pixels, options).success);
  TriangulationOptions bad = options;
  bad.max_error_px = 0.0;
  EXPECT_FALSE(TriangulateTrack(t.cameras, t.poses, t.pixels, bad).success);
}

}  // namespace
}  // namespace percept::geometry
