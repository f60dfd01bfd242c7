// Absolute pose: P3P and EPnP against the synthetic ground truth and against
// OpenCV (a test oracle only), the pose refinement, and the RANSAC estimator
// with outliers, distortion and an unknown focal.
//
// Margins are stated beside each assertion. The camera is f = 1000 px,
// 1024x768; scenes are random but seeded.
#include "percept/geometry/absolute_pose.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

namespace percept::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kWidth = 1024.0;
constexpr double kHeight = 768.0;

Camera MakeCamera(CameraModelId model) {
  Camera camera;
  camera.model = model;
  camera.width = 1024;
  camera.height = 768;
  switch (model) {
    case CameraModelId::kSimplePinhole:
      camera.params = {1000.0, 512.0, 384.0};
      break;
    case CameraModelId::kPinhole:
      camera.params = {1000.0, 1010.0, 512.0, 384.0};
      break;
    case CameraModelId::kSimpleRadial:
      camera.params = {1000.0, 512.0, 384.0, -0.08};
      break;
    default:
      ADD_FAILURE() << "unsupported model in the test";
  }
  return camera;
}

// Rotation angle of a * b^-1 in radians; atan2 keeps small angles exact.
double RotationErrorRad(const Eigen::Quaterniond& a,
                        const Eigen::Quaterniond& b) {
  const Eigen::Quaterniond d = (a * b.conjugate()).normalized();
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}
double RotationErrorDeg(const Eigen::Quaterniond& a,
                        const Eigen::Quaterniond& b) {
  return RotationErrorRad(a, b) * 180.0 / kPi;
}

Eigen::Quaterniond RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized();
}

Rigid3 RandomPose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  return Rigid3(RandomRotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

// A camera-frame point that projects into the image at depth in [z0, z1].
Eigen::Vector3d RandomCameraPoint(std::mt19937_64& rng, const Camera& camera,
                                  double z0, double z1) {
  std::uniform_real_distribution<double> ux(0.0, kWidth), uy(0.0, kHeight),
      uz(z0, z1);
  const Eigen::Vector2d px(ux(rng), uy(rng));
  Eigen::Vector3d ray;
  Unproject(camera.model, camera.params.data(), px.data(), ray.data());
  return uz(rng) * ray;
}

Eigen::Vector2d ProjectPoint(const Camera& camera, const Rigid3& pose,
                             const Eigen::Vector3d& X) {
  const Eigen::Vector3d xc = pose * X;
  Eigen::Vector2d px;
  EXPECT_TRUE(
      Project(camera.model, camera.params.data(), xc.data(), px.data()));
  return px;
}

double TranslationRelError(const Rigid3& a, const Rigid3& b) {
  return (a.translation - b.translation).norm() /
         std::max(1.0, b.translation.norm());
}

// --- P3P --------------------------------------------------------------------

struct P3PCase {
  Rigid3 truth;
  std::array<Eigen::Vector3d, 3> bearings, points;
};

P3PCase RandomP3PCase(std::mt19937_64& rng) {
  const Camera camera = MakeCamera(CameraModelId::kSimplePinhole);
  P3PCase c;
  c.truth = RandomPose(rng);
  const Rigid3 world_from_cam = c.truth.Inverse();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d xc = RandomCameraPoint(rng, camera, 1.0, 10.0);
    c.bearings[i] = xc.normalized();
    c.points[i] = world_from_cam * xc;
  }
  return c;
}

double BestP3PRotationError(const std::vector<Rigid3>& solutions,
                            const Rigid3& truth, double* translation_error) {
  double best = std::numeric_limits<double>::infinity();
  *translation_error = std::numeric_limits<double>::infinity();
  for (const Rigid3& s : solutions) {
    const double r = RotationErrorRad(s.rotation, truth.rotation);
    if (r < best) {
      best = r;
      *translation_error = TranslationRelError(s, truth);
    }
  }
  return best;
}

TEST(P3PTest, RecoversTheTruthOnRandomConfigurations) {
  // 1000 seeded noise-free trials; the truth must be among the solutions to
  // 1e-6 rad and 1e-6 relative translation in >= 99.9% of them, and every
  // returned solution must reproduce the three bearings (angle < 1e-6 rad)
  // with positive depths.
  std::mt19937_64 rng(42);
  const int kTrials = 1000;
  int found = 0;
  int inconsistent = 0;
  size_t num_solutions = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const P3PCase c = RandomP3PCase(rng);
    const std::vector<Rigid3> solutions = P3P(c.bearings, c.points);
    EXPECT_LE(solutions.size(), 4u);
    num_solutions += solutions.size();
    double t_error = 0.0;
    const double r_error = BestP3PRotationError(solutions, c.truth, &t_error);
    if (r_error < 1e-6 && t_error < 1e-6) ++found;
    for (const Rigid3& s : solutions) {
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d xc = s * c.points[i];
        const double angle =
            std::atan2(xc.cross(c.bearings[i]).norm(), xc.dot(c.bearings[i]));
        if (!(xc.z() > 0.0) || !(angle < 1e-6)) {
          ++inconsistent;
          break;
        }
      }
    }
  }
  EXPECT_GE(found, 999) << "of " << kTrials;
  EXPECT_LE(inconsistent, 1) << "solutions that do not reproduce the bearings";
  EXPECT_GE(num_solutions, static_cast<size_t>(kTrials));
}

TEST(P3PTest, AgreesWithOpenCV) {
  // Pixels through K for cv::solveP3P. Every OpenCV solution that reprojects
  // the three points to < 1e-3 px must be one of ours (rotation < 1e-5 rad,
  // translation rel. < 1e-5: OpenCV's solver is the less accurate one), and
  // both must contain the truth.
  std::mt19937_64 rng(7);
  const double f = 1000.0, cx = 512.0, cy = 384.0;
  const cv::Matx33d K(f, 0, cx, 0, f, cy, 0, 0, 1);
  int compared = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const P3PCase c = RandomP3PCase(rng);
    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (int i = 0; i < 3; ++i) {
      object.emplace_back(c.points[i].x(), c.points[i].y(), c.points[i].z());
      const Eigen::Vector3d& b = c.bearings[i];
      image.emplace_back(f * b.x() / b.z() + cx, f * b.y() / b.z() + cy);
    }
    std::vector<cv::Mat> rvecs, tvecs;
    const int n = cv::solveP3P(object, image, K, cv::noArray(), rvecs, tvecs,
                               cv::SOLVEPNP_P3P);
    const std::vector<Rigid3> ours = P3P(c.bearings, c.points);
    double t_error = 0.0;
    EXPECT_LT(BestP3PRotationError(ours, c.truth, &t_error), 1e-6);
    bool cv_has_truth = false;
    for (int k = 0; k < n; ++k) {
      cv::Matx33d Rcv;
      cv::Rodrigues(rvecs[k], Rcv);
      Eigen::Matrix3d R;
      for (int r = 0; r < 3; ++r)
        for (int q = 0; q < 3; ++q) R(r, q) = Rcv(r, q);
      const Rigid3 cv_pose(
          Eigen::Quaterniond(R),
          Eigen::Vector3d(tvecs[k].at<double>(0), tvecs[k].at<double>(1),
                          tvecs[k].at<double>(2)));
      double reprojection = 0.0;
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d xc = cv_pose * c.points[i];
        const Eigen::Vector2d px(f * xc.x() / xc.z() + cx,
                                 f * xc.y() / xc.z() + cy);
        reprojection =
            std::max(reprojection,
                     (px - Eigen::Vector2d(image[i].x, image[i].y)).norm());
      }
      if (!(reprojection < 1e-3)) continue;
      ++compared;
      double best_t = 0.0;
      const double best_r = BestP3PRotationError(ours, cv_pose, &best_t);
      EXPECT_LT(best_r, 1e-5) << "trial " << trial << " OpenCV solution " << k;
      EXPECT_LT(best_t, 1e-5) << "trial " << trial << " OpenCV solution " << k;
      if (RotationErrorRad(cv_pose.rotation, c.truth.rotation) < 1e-5)
        cv_has_truth = true;
    }
    EXPECT_TRUE(cv_has_truth) << "trial " << trial;
  }
  EXPECT_GE(compared, 20);
}

TEST(P3PTest, DegenerateInputGivesNoSolution) {
  const std::array<Eigen::Vector3d, 3> bearings = {
      Eigen::Vector3d(0.1, 0.0, 1.0), Eigen::Vector3d(0.0, 0.1, 1.0),
      Eigen::Vector3d(-0.1, 0.0, 1.0)};
  // Collinear world points.
  EXPECT_TRUE(P3P(bearings, {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 0, 5),
                             Eigen::Vector3d(2, 0, 5)})
                  .empty());
  // Coincident world points.
  EXPECT_TRUE(P3P(bearings, {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, 0, 5),
                             Eigen::Vector3d(1, 0, 5)})
                  .empty());
  // Non-finite input and a zero bearing.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(P3P({Eigen::Vector3d(nan, 0, 1), bearings[1], bearings[2]},
                  {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 0, 5),
                   Eigen::Vector3d(0, 1, 5)})
                  .empty());
  EXPECT_TRUE(P3P({Eigen::Vector3d::Zero(), bearings[1], bearings[2]},
                  {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 0, 5),
                   Eigen::Vector3d(0, 1, 5)})
                  .empty());
}

// --- EPnP -------------------------------------------------------------------

struct PnPScene {
  Rigid3 truth;
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> pixels, normalized;
};

PnPScene RandomPnPScene(std::mt19937_64& rng, int n, double noise_px,
                        bool planar = false) {
  const Camera camera = MakeCamera(CameraModelId::kSimplePinhole);
  PnPScene s;
  s.truth = RandomPose(rng);
  const Rigid3 world_from_cam = s.truth.Inverse();
  std::normal_distribution<double> noise(0.0, noise_px);
  std::uniform_real_distribution<double> ux(0.0, kWidth), uy(0.0, kHeight);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d xc;
    if (planar) {
      // The plane z = 5 + 0.3 x in the camera frame.
      const Eigen::Vector2d px(ux(rng), uy(rng));
      Eigen::Vector3d ray;
      Unproject(camera.model, camera.params.data(), px.data(), ray.data());
      xc = ray * (5.0 / (1.0 - 0.3 * ray.x()));
    } else {
      xc = RandomCameraPoint(rng, camera, 4.0, 8.0);
    }
    s.points.push_back(world_from_cam * xc);
    Eigen::Vector2d px = ProjectPoint(camera, s.truth, s.points.back());
    px += Eigen::Vector2d(noise(rng), noise(rng));
    s.pixels.push_back(px);
    Eigen::Vector3d ray;
    Unproject(camera.model, camera.params.data(), px.data(), ray.data());
    s.normalized.push_back(ray.head<2>());
  }
  return s;
}

TEST(EPnPTest, ExactWithoutNoise) {
  // General scenes with 6, 10 and 100 points and a planar scene: rotation
  // < 1e-8 rad, translation rel. < 1e-8 (noise-free, double precision).
  std::mt19937_64 rng(3);
  for (int n : {6, 10, 100}) {
    for (int trial = 0; trial < 20; ++trial) {
      const PnPScene s = RandomPnPScene(rng, n, 0.0);
      Rigid3 pose;
      ASSERT_TRUE(EPnP(s.normalized, s.points, &pose)) << n;
      EXPECT_LT(RotationErrorRad(pose.rotation, s.truth.rotation), 1e-8) << n;
      EXPECT_LT(TranslationRelError(pose, s.truth), 1e-8) << n;
    }
  }
  for (int trial = 0; trial < 20; ++trial) {
    const PnPScene s = RandomPnPScene(rng, 20, 0.0, /*planar=*/true);
    Rigid3 pose;
    ASSERT_TRUE(EPnP(s.normalized, s.points, &pose));
    EXPECT_LT(RotationErrorRad(pose.rotation, s.truth.rotation), 1e-8);
    EXPECT_LT(TranslationRelError(pose, s.truth), 1e-8);
  }
}

TEST(EPnPTest, NoisyAndAgreesWithOpenCV) {
  // 1 px noise, 50 points at depth 4-8: each trial's rotation error < 0.5 deg
  // and the mean over 50 trials < 0.15 deg; our mean error is at most 1.25x
  // OpenCV's EPnP mean error (per trial both are at noise level, ~0.05 deg,
  // and either may win), and per trial the two poses differ by < 0.3 deg.
  std::mt19937_64 rng(11);
  const cv::Matx33d K(1000.0, 0, 512.0, 0, 1000.0, 384.0, 0, 0, 1);
  double sum = 0.0, cv_sum = 0.0;
  const int kTrials = 50;
  for (int trial = 0; trial < kTrials; ++trial) {
    const PnPScene s = RandomPnPScene(rng, 50, 1.0);
    Rigid3 pose;
    ASSERT_TRUE(EPnP(s.normalized, s.points, &pose));
    const double ours = RotationErrorDeg(pose.rotation, s.truth.rotation);
    EXPECT_LT(ours, 0.5);
    sum += ours;

    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (size_t i = 0; i < s.points.size(); ++i) {
      object.emplace_back(s.points[i].x(), s.points[i].y(), s.points[i].z());
      image.emplace_back(s.pixels[i].x(), s.pixels[i].y());
    }
    cv::Mat rvec, tvec;
    ASSERT_TRUE(cv::solvePnP(object, image, K, cv::noArray(), rvec, tvec, false,
                             cv::SOLVEPNP_EPNP));
    cv::Matx33d Rcv;
    cv::Rodrigues(rvec, Rcv);
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r)
      for (int q = 0; q < 3; ++q) R(r, q) = Rcv(r, q);
    const Eigen::Quaterniond cv_rotation(R);
    const double theirs = RotationErrorDeg(cv_rotation, s.truth.rotation);
    cv_sum += theirs;
    EXPECT_LT(RotationErrorDeg(pose.rotation, cv_rotation), 0.3)
        << "trial " << trial;
  }
  EXPECT_LT(sum / kTrials, 0.15);
  EXPECT_LE(sum, 1.25 * cv_sum);
}

TEST(EPnPTest, DegenerateInput) {
  std::mt19937_64 rng(5);
  const PnPScene s = RandomPnPScene(rng, 10, 0.0);
  Rigid3 pose;
  // Too few points, size mismatch.
  EXPECT_FALSE(EPnP({s.normalized.begin(), s.normalized.begin() + 3},
                    {s.points.begin(), s.points.begin() + 3}, &pose));
  EXPECT_FALSE(EPnP({s.normalized.begin(), s.normalized.begin() + 5},
                    {s.points.begin(), s.points.begin() + 6}, &pose));
  // Collinear world points.
  std::vector<Eigen::Vector3d> line;
  std::vector<Eigen::Vector2d> x;
  for (int i = 0; i < 8; ++i) {
    line.emplace_back(0.1 * i, 0.05 * i, 5.0 + 0.2 * i);
    x.emplace_back(line.back().x() / line.back().z(),
                   line.back().y() / line.back().z());
  }
  EXPECT_FALSE(EPnP(x, line, &pose));
  // Non-finite.
  std::vector<Eigen::Vector2d> bad = s.normalized;
  bad[2].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(EPnP(bad, s.points, &pose));
}

// --- RefineAbsolutePose
// -------------------------------------------------------

TEST(RefineAbsolutePoseTest, ConvergesFromAPerturbedPose) {
  // Noise-free SIMPLE_RADIAL scene; start 2 deg and 0.2 units off: the
  // refinement reaches the truth (rotation < 1e-7 rad, translation rel.
  // < 1e-7). Masked-out correspondences are garbage and must be ignored.
  std::mt19937_64 rng(21);
  const Camera camera = MakeCamera(CameraModelId::kSimpleRadial);
  const Rigid3 truth = RandomPose(rng);
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<bool> mask;
  for (int i = 0; i < 60; ++i) {
    points.push_back(truth.Inverse() *
                     RandomCameraPoint(rng, camera, 4.0, 8.0));
    pixels.push_back(ProjectPoint(camera, truth, points.back()));
    mask.push_back(i < 50);
    if (i >= 50) pixels.back() += Eigen::Vector2d(80.0, -60.0);
  }
  Rigid3 pose = truth;
  pose.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(
          2.0 * kPi / 180.0, Eigen::Vector3d(1, 2, 3).normalized())) *
      truth.rotation;
  pose.translation += Eigen::Vector3d(0.1, -0.1, 0.15);
  for (double huber : {0.0, 1.0}) {
    Rigid3 refined = pose;
    Camera cam = camera;
    PoseRefineOptions options;
    options.huber_px = huber;
    ASSERT_TRUE(
        RefineAbsolutePose(pixels, points, mask, options, &cam, &refined));
    EXPECT_LT(RotationErrorRad(refined.rotation, truth.rotation), 1e-7)
        << huber;
    EXPECT_LT(TranslationRelError(refined, truth), 1e-7) << huber;
    EXPECT_EQ(cam.params, camera.params);  // focal not refined
  }
  // With the focal: start 5% off, recovered to 1e-6 relative.
  Camera cam = camera;
  cam.params[0] *= 1.05;
  Rigid3 refined = pose;
  PoseRefineOptions options;
  options.refine_focal_length = true;
  ASSERT_TRUE(
      RefineAbsolutePose(pixels, points, mask, options, &cam, &refined));
  EXPECT_NEAR(cam.params[0] / camera.params[0], 1.0, 1e-6);
  EXPECT_LT(RotationErrorRad(refined.rotation, truth.rotation), 1e-6);
  // Principal point and distortion untouched.
  EXPECT_EQ(cam.params[1], camera.params[1]);
  EXPECT_EQ(cam.params[3], camera.params[3]);
}

TEST(RefineAbsolutePoseTest, IllPosedReturnsFalse) {
  std::mt19937_64 rng(22);
  const Camera camera = MakeCamera(CameraModelId::kPinhole);
  const Rigid3 truth = RandomPose(rng);
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> pixels;
  for (int i = 0; i < 10; ++i) {
    points.push_back(truth.Inverse() *
                     RandomCameraPoint(rng, camera, 4.0, 8.0));
    pixels.push_back(ProjectPoint(camera, truth, points.back()));
  }
  Camera cam = camera;
  Rigid3 pose = truth;
  // Two masked correspondences cannot fix 6 unknowns.
  std::vector<bool> mask(10, false);
  mask[0] = mask[1] = true;
  EXPECT_FALSE(RefineAbsolutePose(pixels, points, mask, {}, &cam, &pose));
  // Size mismatch.
  EXPECT_FALSE(RefineAbsolutePose(pixels, points, std::vector<bool>(9, true),
                                  {}, &cam, &pose));
  // Points behind the camera are not usable.
  Rigid3 flipped = truth;
  flipped.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY())) *
      truth.rotation;
  flipped.translation =
      Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY()) * truth.translation;
  EXPECT_FALSE(RefineAbsolutePose(pixels, points, std::vector<bool>(10, true),
                                  {}, &cam, &flipped));
  EXPECT_EQ(cam.params, camera.params);
}

// --- EstimateAbsolutePose
// -----------------------------------------------------

struct RobustScene {
  Rigid3 truth;
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<bool> inlier;
};

RobustScene MakeRobustScene(std::mt19937_64& rng, const Camera& camera, int n,
                            double outlier_ratio, double noise_px) {
  RobustScene s;
  s.truth = RandomPose(rng);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::uniform_real_distribution<double> ux(0.0, kWidth), uy(0.0, kHeight),
      u01(0.0, 1.0);
  const int num_outliers = static_cast<int>(std::round(outlier_ratio * n));
  for (int i = 0; i < n; ++i) {
    s.points.push_back(s.truth.Inverse() *
                       RandomCameraPoint(rng, camera, 4.0, 8.0));
    const bool inlier = i >= num_outliers;
    s.inlier.push_back(inlier);
    if (inlier) {
      s.pixels.push_back(ProjectPoint(camera, s.truth, s.points.back()) +
                         Eigen::Vector2d(noise(rng), noise(rng)));
    } else {
      s.pixels.emplace_back(ux(rng), uy(rng));
    }
  }
  // Shuffle so the outliers are not in a block.
  std::vector<size_t> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  RobustScene shuffled = s;
  for (int i = 0; i < n; ++i) {
    shuffled.points[i] = s.points[order[i]];
    shuffled.pixels[i] = s.pixels[order[i]];
    shuffled.inlier[i] = s.inlier[order[i]];
  }
  return shuffled;
}

void ExpectMaskMatches(const std::vector<bool>& mask,
                       const std::vector<bool>& truth, double min_precision,
                       double min_recall) {
  ASSERT_EQ(mask.size(), truth.size());
  size_t tp = 0, fp = 0, fn = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    tp += mask[i] && truth[i];
    fp += mask[i] && !truth[i];
    fn += !mask[i] && truth[i];
  }
  EXPECT_GT(static_cast<double>(tp) / std::max<size_t>(1, tp + fp),
            min_precision);
  EXPECT_GT(static_cast<double>(tp) / std::max<size_t>(1, tp + fn), min_recall);
}

TEST(EstimateAbsolutePoseTest, OutliersAndNoiseWithKnownIntrinsics) {
  // 200 points, 40% outliers (uniform pixels), 1 px noise, PINHOLE and
  // SIMPLE_RADIAL; 5 seeded scenes each: rotation < 0.1 deg, centre error
  // < 0.02 units (points at depth 4-8), inlier mask precision and recall
  // > 0.95, reported counts consistent.
  for (CameraModelId model :
       {CameraModelId::kPinhole, CameraModelId::kSimpleRadial}) {
    const Camera camera = MakeCamera(model);
    std::mt19937_64 rng(100 + static_cast<int>(model));
    for (int trial = 0; trial < 5; ++trial) {
      const RobustScene s = MakeRobustScene(rng, camera, 200, 0.4, 1.0);
      AbsolutePoseOptions options;
      options.ransac.seed = trial;
      const AbsolutePoseResult r =
          EstimateAbsolutePose(camera, s.pixels, s.points, options);
      ASSERT_TRUE(r.success) << camera.ModelName() << ": " << r.failure;
      EXPECT_TRUE(r.failure.empty());
      EXPECT_LT(RotationErrorDeg(r.cam_from_world.rotation, s.truth.rotation),
                0.1)
          << camera.ModelName();
      EXPECT_LT((r.cam_from_world.Center() - s.truth.Center()).norm(), 0.02)
          << camera.ModelName();
      ExpectMaskMatches(r.inlier_mask, s.inlier, 0.95, 0.95);
      EXPECT_EQ(r.num_inliers,
                static_cast<size_t>(std::count(r.inlier_mask.begin(),
                                               r.inlier_mask.end(), true)));
      EXPECT_TRUE(r.ransac.success);
      EXPECT_EQ(r.camera.params, camera.params);
    }
  }
}

TEST(EstimateAbsolutePoseTest, RecoversAFocalTenPercentOff) {
  // The true focal is 1000 px; the camera handed in says 1100 (SIMPLE_RADIAL)
  // or 900 (PINHOLE, both entries). 30% outliers, 1 px noise. The focal is
  // recovered within 1%, the rotation within 0.2 deg, and fx/fy keep their
  // ratio.
  for (CameraModelId model :
       {CameraModelId::kSimpleRadial, CameraModelId::kPinhole}) {
    const Camera truth_camera = MakeCamera(model);
    std::mt19937_64 rng(200 + static_cast<int>(model));
    for (int trial = 0; trial < 3; ++trial) {
      const RobustScene s = MakeRobustScene(rng, truth_camera, 200, 0.3, 1.0);
      Camera guess = truth_camera;
      const double factor = model == CameraModelId::kPinhole ? 0.9 : 1.1;
      guess.params[0] *= factor;
      if (model == CameraModelId::kPinhole) guess.params[1] *= factor;
      AbsolutePoseOptions options;
      options.refine_focal_length = true;
      options.ransac.seed = trial;
      const AbsolutePoseResult r =
          EstimateAbsolutePose(guess, s.pixels, s.points, options);
      ASSERT_TRUE(r.success) << r.failure;
      EXPECT_NEAR(r.camera.params[0] / truth_camera.params[0], 1.0, 0.01)
          << truth_camera.ModelName();
      if (model == CameraModelId::kPinhole) {
        EXPECT_NEAR(r.camera.params[1] / r.camera.params[0],
                    truth_camera.params[1] / truth_camera.params[0], 1e-12);
      }
      EXPECT_LT(RotationErrorDeg(r.cam_from_world.rotation, s.truth.rotation),
                0.2);
      ExpectMaskMatches(r.inlier_mask, s.inlier, 0.95, 0.95);
    }
  }
}

TEST(EstimateAbsolutePoseTest, FailuresCarryAReason) {
  const Camera camera = MakeCamera(CameraModelId::kPinhole);
  std::mt19937_64 rng(300);
  AbsolutePoseOptions options;
  {
    // Too few correspondences for min_inliers = 30.
    const RobustScene s = MakeRobustScene(rng, camera, 20, 0.0, 0.5);
    const AbsolutePoseResult r =
        EstimateAbsolutePose(camera, s.pixels, s.points, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure.find("min_inliers 30"), std::string::npos) << r.failure;
    EXPECT_EQ(r.inlier_mask.size(), 20u);
    EXPECT_EQ(r.num_inliers, 0u);
  }
  {
    // All outliers: random pixels for the points.
    const RobustScene s = MakeRobustScene(rng, camera, 200, 1.0, 0.0);
    const AbsolutePoseResult r =
        EstimateAbsolutePose(camera, s.pixels, s.points, options);
    EXPECT_FALSE(r.success);
    EXPECT_FALSE(r.failure.empty());
    EXPECT_EQ(std::count(r.inlier_mask.begin(), r.inlier_mask.end(), true), 0);
  }
  {
    // Size mismatch, invalid options, invalid camera: no throw, a reason.
    const RobustScene s = MakeRobustScene(rng, camera, 50, 0.0, 0.5);
    std::vector<Eigen::Vector2d> fewer(s.pixels.begin(), s.pixels.end() - 1);
    AbsolutePoseResult r =
        EstimateAbsolutePose(camera, fewer, s.points, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure.find("49 pixels"), std::string::npos) << r.failure;

    AbsolutePoseOptions bad = options;
    bad.max_error_px = -1.0;
    r = EstimateAbsolutePose(camera, s.pixels, s.points, bad);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure.find("max_error_px"), std::string::npos) << r.failure;
    EXPECT_FALSE(bad.Check().ok());

    bad = options;
    bad.ransac.max_iterations = 0;
    EXPECT_FALSE(bad.Check().ok());
    bad = options;
    bad.min_inliers = 2;
    EXPECT_FALSE(bad.Check().ok());
    EXPECT_TRUE(options.Check().ok());

    Camera broken = camera;
    broken.params.pop_back();
    r = EstimateAbsolutePose(broken, s.pixels, s.points, options);
    EXPECT_FALSE(r.success);
    EXPECT_NE(r.failure.find("camera"), std::string::npos) << r.failure;

    // The same scene succeeds with valid input (the failures above are
    // caused by what was changed).
    r = EstimateAbsolutePose(camera, s.pixels, s.points, options);
    EXPECT_TRUE(r.success) << r.failure;
  }
}

TEST(EstimateAbsolutePoseTest, DeterministicAndNonFiniteInputIsAnOutlier) {
  const Camera camera = MakeCamera(CameraModelId::kPinhole);
  std::mt19937_64 rng(400);
  RobustScene s = MakeRobustScene(rng, camera, 100, 0.2, 1.0);
  s.pixels[3] = Eigen::Vector2d(std::numeric_limits<double>::quiet_NaN(), 1.0);
  s.points[7] =
      Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  AbsolutePoseOptions options;
  options.ransac.seed = 9;
  const AbsolutePoseResult a =
      EstimateAbsolutePose(camera, s.pixels, s.points, options);
  const AbsolutePoseResult b =
      EstimateAbsolutePose(camera, s.pixels, s.points, options);
  ASSERT_TRUE(a.success) << a.failure;
  EXPECT_FALSE(a.inlier_mask[3]);
  EXPECT_FALSE(a.inlier_mask[7]);
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.cam_from_world.rotation.coeffs(),
            b.cam_from_world.rotation.coeffs());
  EXPECT_EQ(a.cam_from_world.translation, b.cam_from_world.translation);
  EXPECT_EQ(a.ransac.num_trials, b.ransac.num_trials);
}

}  // namespace
}  // namespace percept::geometry
