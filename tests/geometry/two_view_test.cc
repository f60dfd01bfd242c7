// Two-view geometry: minimal and linear solvers against the synthetic ground
// truth and against OpenCV (a test oracle only), the RANSAC estimators, pose
// recovery and per-pair model selection.
//
// Margins are stated beside each assertion. Noise is 0.5 px Gaussian per
// coordinate unless a test says otherwise; the camera is f = 1000 px,
// 1024x768.
#include "percept/geometry/two_view.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <regex>
#include <set>
#include <string>
#include <vector>

namespace percept::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFocal = 1000.0;
constexpr double kCx = 512.0;
constexpr double kCy = 384.0;
constexpr double kWidth = 1024.0;
constexpr double kHeight = 768.0;

Eigen::Matrix3d Intrinsics() {
  Eigen::Matrix3d K;
  K << kFocal, 0.0, kCx, 0.0, kFocal, kCy, 0.0, 0.0, 1.0;
  return K;
}

Camera PinholeCamera() {
  Camera camera;
  camera.model = CameraModelId::kPinhole;
  camera.width = 1024;
  camera.height = 768;
  camera.params = {kFocal, kFocal, kCx, kCy};
  return camera;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

// Angle of a b^T; atan2 of sine and cosine keeps small angles exact.
double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Matrix3d d = a * b.transpose();
  const double sine =
      0.5 *
      Eigen::Vector3d(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1))
          .norm();
  const double cosine = 0.5 * (d.trace() - 1.0);
  return std::atan2(sine, cosine) * 180.0 / kPi;
}

double AngleBetweenDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / kPi;
}

// Distance of two matrices up to scale and sign: |A/|A| -+ B/|B||_F.
double ProjectiveDistance(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Matrix3d an = a / a.norm();
  const Eigen::Matrix3d bn = b / b.norm();
  return std::min((an - bn).norm(), (an + bn).norm());
}

double MinProjectiveDistance(const std::vector<Eigen::Matrix3d>& candidates,
                             const Eigen::Matrix3d& truth) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Matrix3d& c : candidates)
    best = std::min(best, ProjectiveDistance(c, truth));
  return best;
}

Eigen::Vector2d ToPixel(const Eigen::Vector3d& X) {
  return Eigen::Vector2d(kFocal * X.x() / X.z() + kCx,
                         kFocal * X.y() / X.z() + kCy);
}

Eigen::Vector2d ToNormalized(const Eigen::Vector2d& px) {
  return Eigen::Vector2d((px.x() - kCx) / kFocal, (px.y() - kCy) / kFocal);
}

bool InImage(const Eigen::Vector2d& px) {
  return px.x() >= 0.0 && px.x() <= kWidth && px.y() >= 0.0 &&
         px.y() <= kHeight;
}

struct SceneOptions {
  int num_inliers = 1000;
  int num_outliers = 1000;
  double noise_px = 0.5;
  double min_rotation_deg = 5.0;
  double max_rotation_deg = 30.0;
  double baseline = 1.0;   // 0: pure rotation
  bool planar = false;     // points on a tilted plane through (0, 0, 5)
  double min_depth = 2.0;  // in baselines
  double max_depth = 10.0;
  bool shuffle = true;
};

// cam2_from_cam1 = (R, t); points in cam1 coordinates; pixels with noise.
struct Scene {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d plane_normal =
      Eigen::Vector3d::UnitZ();  // n . X = plane_distance
  double plane_distance = 5.0;
  std::vector<Eigen::Vector3d> points;  // per match; zero for outliers
  Points2D x1, x2;                      // pixels
  Points2D x1n, x2n;                    // K^-1 of the pixels
  std::vector<bool> inlier;

  Eigen::Matrix3d E() const { return Skew(t) * R; }
  Eigen::Matrix3d F() const {
    const Eigen::Matrix3d Kinv = Intrinsics().inverse();
    return Kinv.transpose() * E() * Kinv;
  }
  // Homography of the plane (planar scenes): X2 = (R + t n^T / d) X1.
  Eigen::Matrix3d H() const {
    const Eigen::Matrix3d K = Intrinsics();
    return K * (R + t * plane_normal.transpose() / plane_distance) *
           K.inverse();
  }
  size_t NumInliers() const {
    return static_cast<size_t>(std::count(inlier.begin(), inlier.end(), true));
  }
  Rigid3 Pose() const { return Rigid3(Eigen::Quaterniond(R), t); }
};

Scene MakeScene(uint64_t seed, const SceneOptions& o) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Scene scene;
  const Eigen::Vector3d axis =
      Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  const double angle_deg =
      o.min_rotation_deg +
      (o.max_rotation_deg - o.min_rotation_deg) * uniform(rng);
  scene.R = Eigen::AngleAxisd(angle_deg * kPi / 180.0, axis).toRotationMatrix();
  const Eigen::Vector3d center2 =
      o.baseline *
      Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  scene.t = -scene.R * center2;
  if (o.planar) {
    scene.plane_normal = Eigen::Vector3d(0.3, -0.2, 1.0).normalized();
    scene.plane_distance =
        scene.plane_normal.dot(Eigen::Vector3d(0.0, 0.0, 5.0));
  }

  struct Match {
    Eigen::Vector3d X = Eigen::Vector3d::Zero();
    Eigen::Vector2d a, b;
    bool inlier = false;
  };
  std::vector<Match> matches;
  int attempts = 0;
  while (static_cast<int>(matches.size()) < o.num_inliers &&
         attempts < 1000 * o.num_inliers + 1000) {
    ++attempts;
    const Eigen::Vector3d ray((kWidth * uniform(rng) - kCx) / kFocal,
                              (kHeight * uniform(rng) - kCy) / kFocal, 1.0);
    Eigen::Vector3d X;
    if (o.planar) {
      X = ray * (scene.plane_distance / scene.plane_normal.dot(ray));
    } else {
      X = ray * (o.min_depth + (o.max_depth - o.min_depth) * uniform(rng));
    }
    const Eigen::Vector3d X2 = scene.R * X + scene.t;
    if (!(X.z() > 0.5 && X2.z() > 0.5)) continue;
    if (!InImage(ToPixel(X2))) continue;
    Match m;
    m.X = X;
    m.a = ToPixel(X) + o.noise_px * Eigen::Vector2d(normal(rng), normal(rng));
    m.b = ToPixel(X2) + o.noise_px * Eigen::Vector2d(normal(rng), normal(rng));
    m.inlier = true;
    matches.push_back(m);
  }
  for (int i = 0; i < o.num_outliers; ++i) {
    Match m;
    m.a = Eigen::Vector2d(kWidth * uniform(rng), kHeight * uniform(rng));
    m.b = Eigen::Vector2d(kWidth * uniform(rng), kHeight * uniform(rng));
    matches.push_back(m);
  }
  if (o.shuffle) std::shuffle(matches.begin(), matches.end(), rng);
  for (const Match& m : matches) {
    scene.points.push_back(m.X);
    scene.x1.push_back(m.a);
    scene.x2.push_back(m.b);
    scene.x1n.push_back(ToNormalized(m.a));
    scene.x2n.push_back(ToNormalized(m.b));
    scene.inlier.push_back(m.inlier);
  }
  return scene;
}

// Sampson distance (pixels) RMS over the true inliers.
double SampsonRmsPx(const Eigen::Matrix3d& F, const Scene& scene) {
  double sum = 0.0;
  size_t n = 0;
  for (size_t i = 0; i < scene.x1.size(); ++i) {
    if (!scene.inlier[i]) continue;
    sum += SampsonErrorSquared(F, scene.x1[i], scene.x2[i]);
    ++n;
  }
  return std::sqrt(sum / static_cast<double>(n));
}

Eigen::Matrix3d FundamentalFromEssential(const Eigen::Matrix3d& E) {
  const Eigen::Matrix3d Kinv = Intrinsics().inverse();
  return Kinv.transpose() * E * Kinv;
}

// Fraction of true inliers marked in the mask, and of marked that are true.
void MaskQuality(const std::vector<bool>& mask, const Scene& scene,
                 double* recall, double* precision) {
  size_t tp = 0, marked = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    if (!mask[i]) continue;
    ++marked;
    if (scene.inlier[i]) ++tp;
  }
  *recall = static_cast<double>(tp) / static_cast<double>(scene.NumInliers());
  *precision =
      marked == 0 ? 0.0 : static_cast<double>(tp) / static_cast<double>(marked);
}

std::vector<bool> IndicesToMask(const std::vector<uint32_t>& indices,
                                size_t n) {
  std::vector<bool> mask(n, false);
  for (uint32_t i : indices) mask[i] = true;
  return mask;
}

Points2D Select(const Points2D& points, const std::vector<bool>& mask) {
  Points2D out;
  for (size_t i = 0; i < points.size(); ++i)
    if (mask[i]) out.push_back(points[i]);
  return out;
}

// Median triangulation angle (deg) of the true points under the true pose.
double TrueMedianAngleDeg(const Scene& scene) {
  std::vector<double> angles;
  const Eigen::Vector3d c2 = -scene.R.transpose() * scene.t;
  for (size_t i = 0; i < scene.points.size(); ++i)
    if (scene.inlier[i])
      angles.push_back(AngleBetweenDeg(scene.points[i], scene.points[i] - c2));
  std::nth_element(angles.begin(), angles.begin() + angles.size() / 2,
                   angles.end());
  return angles[angles.size() / 2];
}

// --- OpenCV conversions (the oracle gets float-rounded points, as it rounds
// them itself; our solvers get the same rounded values) ----------------------

void RoundToFloat(Points2D* points) {
  for (Eigen::Vector2d& p : *points)
    p = Eigen::Vector2d(static_cast<float>(p.x()), static_cast<float>(p.y()));
}

std::vector<cv::Point2d> ToCv(const Points2D& points) {
  std::vector<cv::Point2d> out;
  for (const Eigen::Vector2d& p : points) out.emplace_back(p.x(), p.y());
  return out;
}

Eigen::Matrix3d FromCv(const cv::Mat& m, int row_offset = 0) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m.at<double>(row_offset + r, c);
  return out;
}

cv::Mat CvIntrinsics() {
  return (cv::Mat_<double>(3, 3) << kFocal, 0.0, kCx, 0.0, kFocal, kCy, 0.0,
          0.0, 1.0);
}

SceneOptions NoiseFree(int num_points) {
  SceneOptions o;
  o.num_inliers = num_points;
  o.num_outliers = 0;
  o.noise_px = 0.0;
  return o;
}

// --- 5-point
// ------------------------------------------------------------------

TEST(EssentialFivePointTest, OneSolutionIsTheTrueEssentialNoiseFree) {
  // Margin: |E/|E| -+ E_true/|E_true||_F < 1e-6; >= 98 of 100 random trials
  // (a near-degenerate random sample may lose accuracy; none is expected).
  int successes = 0;
  size_t max_solutions = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const Scene scene = MakeScene(1000 + trial, NoiseFree(5));
    ASSERT_EQ(scene.x1n.size(), 5u);
    const std::vector<Eigen::Matrix3d> solutions =
        EssentialFivePoint(scene.x1n, scene.x2n);
    max_solutions = std::max(max_solutions, solutions.size());
    const double d = MinProjectiveDistance(solutions, scene.E());
    if (d < 1e-6) ++successes;
  }
  EXPECT_GE(successes, 98);
  EXPECT_LE(max_solutions, 10u);
}

TEST(EssentialFivePointTest, SolutionsAreEssentialAndFitTheSample) {
  for (int trial = 0; trial < 30; ++trial) {
    const Scene scene = MakeScene(2000 + trial, NoiseFree(5));
    const std::vector<Eigen::Matrix3d> solutions =
        EssentialFivePoint(scene.x1n, scene.x2n);
    ASSERT_FALSE(solutions.empty());
    for (const Eigen::Matrix3d& E : solutions) {
      EXPECT_NEAR(E.norm(), 1.0, 1e-12);
      EXPECT_LT(std::abs(E.determinant()), 1e-9);
      const Eigen::Matrix3d trace_constraint =
          2.0 * E * E.transpose() * E - (E * E.transpose()).trace() * E;
      EXPECT_LT(trace_constraint.norm(), 1e-9);
      for (size_t i = 0; i < 5; ++i) {
        const double r =
            Eigen::Vector3d(scene.x2n[i].x(), scene.x2n[i].y(), 1.0)
                .dot(E *
                     Eigen::Vector3d(scene.x1n[i].x(), scene.x1n[i].y(), 1.0));
        EXPECT_LT(std::abs(r), 1e-9);
      }
    }
  }
}

TEST(EssentialFivePointTest, RejectsBadInput) {
  const Scene scene = MakeScene(3, NoiseFree(5));
  EXPECT_TRUE(EssentialFivePoint({}, {}).empty());
  Points2D four(scene.x1n.begin(), scene.x1n.begin() + 4);
  EXPECT_TRUE(EssentialFivePoint(four, four).empty());
  EXPECT_TRUE(EssentialFivePoint(scene.x1n, four).empty());
  Points2D with_nan = scene.x1n;
  with_nan[2].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(EssentialFivePoint(with_nan, scene.x2n).empty());
  // All five points identical: the constraints are dependent.
  const Points2D same(5, Eigen::Vector2d(0.1, 0.2));
  EXPECT_TRUE(EssentialFivePoint(same, same).empty());
}

// --- 7-point
// ------------------------------------------------------------------

TEST(FundamentalSevenPointTest, OneSolutionIsTheTrueFundamentalNoiseFree) {
  // Margin: projective distance < 1e-6 in >= 98 of 100 trials; 1 to 3
  // solutions each.
  int successes = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const Scene scene = MakeScene(4000 + trial, NoiseFree(7));
    const std::vector<Eigen::Matrix3d> solutions =
        FundamentalSevenPoint(scene.x1, scene.x2);
    EXPECT_GE(solutions.size(), 1u);
    EXPECT_LE(solutions.size(), 3u);
    for (const Eigen::Matrix3d& F : solutions) {
      EXPECT_LT(std::abs(F.determinant()), 1e-9 * std::pow(F.norm(), 3));
    }
    if (MinProjectiveDistance(solutions, scene.F()) < 1e-6) ++successes;
  }
  EXPECT_GE(successes, 98);
}

TEST(FundamentalSevenPointTest, AgreesWithOpenCvSevenPoint) {
  // Every OpenCV FM_7POINT solution is one of ours, on the same float-rounded
  // pixels. OpenCV's own solutions fit the 7 points only to ~1e-5 px (Sampson)
  // where ours fit them to < 1e-9 px, so the agreement margin is a projective
  // distance of 1e-3 (seen: up to 2e-4), not 1e-6.
  for (int trial = 0; trial < 30; ++trial) {
    Scene scene = MakeScene(5000 + trial, NoiseFree(7));
    RoundToFloat(&scene.x1);
    RoundToFloat(&scene.x2);
    const std::vector<Eigen::Matrix3d> ours =
        FundamentalSevenPoint(scene.x1, scene.x2);
    const cv::Mat theirs =
        cv::findFundamentalMat(ToCv(scene.x1), ToCv(scene.x2), cv::FM_7POINT);
    ASSERT_FALSE(theirs.empty());
    ASSERT_EQ(theirs.rows % 3, 0);
    for (int k = 0; k < theirs.rows / 3; ++k) {
      EXPECT_LT(MinProjectiveDistance(ours, FromCv(theirs, 3 * k)), 1e-3)
          << "trial " << trial;
    }
    for (const Eigen::Matrix3d& F : ours) {
      for (size_t i = 0; i < 7; ++i)
        EXPECT_LT(std::sqrt(SampsonErrorSquared(F, scene.x1[i], scene.x2[i])),
                  1e-9);
    }
  }
}

TEST(FundamentalSevenPointTest, RejectsBadInput) {
  const Scene scene = MakeScene(6, NoiseFree(7));
  EXPECT_TRUE(FundamentalSevenPoint({}, {}).empty());
  const Points2D six(scene.x1.begin(), scene.x1.begin() + 6);
  EXPECT_TRUE(FundamentalSevenPoint(six, six).empty());
  Points2D with_inf = scene.x2;
  with_inf[0].y() = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(FundamentalSevenPoint(scene.x1, with_inf).empty());
  EXPECT_TRUE(FundamentalSevenPoint(scene.x1, six).empty());
}

// --- 8-point
// ------------------------------------------------------------------

TEST(FundamentalEightPointTest, RecoversTruthNoiseFree) {
  // Margin: projective distance < 1e-6 with 8 and with 100 points.
  for (int trial = 0; trial < 20; ++trial) {
    for (int n : {8, 100}) {
      const Scene scene = MakeScene(7000 + trial, NoiseFree(n));
      Eigen::Matrix3d F;
      ASSERT_TRUE(FundamentalEightPoint(scene.x1, scene.x2, &F));
      EXPECT_LT(ProjectiveDistance(F, scene.F()), 1e-6)
          << "trial " << trial << " n " << n;
      EXPECT_LT(std::abs(F.determinant()), 1e-12);  // rank 2 enforced, |F| = 1
    }
  }
}

TEST(FundamentalEightPointTest, MatchesOpenCvOnNoisyData) {
  // Same algorithm (Hartley normalization, rank 2 by SVD): on 200 noisy
  // float-rounded matches the results agree to a projective distance < 1e-6
  // (both fit the noise the same way); both fit the data (Sampson RMS < 1 px).
  for (int trial = 0; trial < 10; ++trial) {
    SceneOptions o;
    o.num_inliers = 200;
    o.num_outliers = 0;
    Scene scene = MakeScene(8000 + trial, o);
    RoundToFloat(&scene.x1);
    RoundToFloat(&scene.x2);
    Eigen::Matrix3d F;
    ASSERT_TRUE(FundamentalEightPoint(scene.x1, scene.x2, &F));
    const cv::Mat theirs =
        cv::findFundamentalMat(ToCv(scene.x1), ToCv(scene.x2), cv::FM_8POINT);
    ASSERT_EQ(theirs.rows, 3);
    EXPECT_LT(ProjectiveDistance(F, FromCv(theirs)), 1e-6) << "trial " << trial;
    EXPECT_LT(SampsonRmsPx(F, scene), 1.0);
  }
}

TEST(FundamentalEightPointTest, RejectsDegenerateInput) {
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();
  const Scene scene = MakeScene(9, NoiseFree(20));
  const Points2D seven(scene.x1.begin(), scene.x1.begin() + 7);
  EXPECT_FALSE(FundamentalEightPoint(seven, seven, &F));
  EXPECT_FALSE(FundamentalEightPoint(scene.x1, seven, &F));
  const Points2D same(20, Eigen::Vector2d(100.0, 200.0));
  EXPECT_FALSE(FundamentalEightPoint(same, scene.x2, &F));
  Points2D with_nan = scene.x1;
  with_nan[5].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(FundamentalEightPoint(with_nan, scene.x2, &F));
  // A noise-free planar scene leaves a 3-dimensional solution space.
  SceneOptions planar = NoiseFree(50);
  planar.planar = true;
  const Scene plane = MakeScene(10, planar);
  EXPECT_FALSE(FundamentalEightPoint(plane.x1, plane.x2, &F));
  EXPECT_TRUE(F.isIdentity());  // untouched on failure
}

// --- Homography
// ---------------------------------------------------------------

SceneOptions PlanarNoiseFree(int n) {
  SceneOptions o = NoiseFree(n);
  o.planar = true;
  return o;
}

TEST(HomographyDltTest, RecoversTruthNoiseFree) {
  // Margin: projective distance < 1e-6 with 4 and with 100 points.
  for (int trial = 0; trial < 20; ++trial) {
    for (int n : {4, 100}) {
      const Scene scene = MakeScene(11000 + trial, PlanarNoiseFree(n));
      Eigen::Matrix3d H;
      ASSERT_TRUE(HomographyDlt(scene.x1, scene.x2, &H));
      EXPECT_LT(ProjectiveDistance(H, scene.H()), 1e-6)
          << "trial " << trial << " n " << n;
      for (size_t i = 0; i < scene.x1.size(); ++i)
        EXPECT_LT(HomographyErrorSquared(H, scene.x1[i], scene.x2[i]), 1e-12);
    }
  }
}

TEST(HomographyDltTest, MatchesOpenCvOnNoisyData) {
  // OpenCV's findHomography(method 0) is a normalized DLT followed by 10
  // Levenberg-Marquardt steps on the transfer error, so it is not identical:
  // on 200 noisy planar matches the two differ by a projective distance
  // < 1e-3 and map the points to within 0.1 px of each other (the noise is
  // 0.5 px); both are within 0.3 px RMS of the true homography.
  for (int trial = 0; trial < 10; ++trial) {
    SceneOptions o;
    o.num_inliers = 200;
    o.num_outliers = 0;
    o.planar = true;
    Scene scene = MakeScene(12000 + trial, o);
    RoundToFloat(&scene.x1);
    RoundToFloat(&scene.x2);
    Eigen::Matrix3d H;
    ASSERT_TRUE(HomographyDlt(scene.x1, scene.x2, &H));
    const cv::Mat theirs =
        cv::findHomography(ToCv(scene.x1), ToCv(scene.x2), 0);
    ASSERT_EQ(theirs.rows, 3);
    const Eigen::Matrix3d Hcv = FromCv(theirs);
    EXPECT_LT(ProjectiveDistance(H, Hcv), 1e-3) << "trial " << trial;
    double max_diff = 0.0, sum_truth = 0.0;
    for (const Eigen::Vector2d& p : scene.x1) {
      const Eigen::Vector3d a = H * p.homogeneous();
      const Eigen::Vector3d b = Hcv * p.homogeneous();
      const Eigen::Vector3d c = scene.H() * p.homogeneous();
      max_diff = std::max(max_diff, (a.hnormalized() - b.hnormalized()).norm());
      sum_truth += (a.hnormalized() - c.hnormalized()).squaredNorm();
    }
    EXPECT_LT(max_diff, 0.1) << "trial " << trial;
    EXPECT_LT(std::sqrt(sum_truth / scene.x1.size()), 0.3) << "trial " << trial;
  }
}

TEST(HomographyDltTest, RejectsDegenerateInput) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  const Scene scene = MakeScene(13, PlanarNoiseFree(10));
  const Points2D three(scene.x1.begin(), scene.x1.begin() + 3);
  EXPECT_FALSE(HomographyDlt(three, three, &H));
  EXPECT_FALSE(HomographyDlt(scene.x1, three, &H));
  // Four collinear points.
  const Points2D line = {{0.0, 0.0}, {1.0, 1.0}, {2.0, 2.0}, {3.0, 3.0}};
  const Points2D other = {{5.0, 1.0}, {7.0, 2.0}, {3.0, 9.0}, {1.0, 1.0}};
  EXPECT_FALSE(HomographyDlt(line, other, &H));
  EXPECT_FALSE(HomographyDlt(other, line, &H));
  Points2D with_nan = scene.x1;
  with_nan[0].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(HomographyDlt(with_nan, scene.x2, &H));
  EXPECT_TRUE(H.isIdentity());
}

// --- Errors
// -------------------------------------------------------------------

TEST(TwoViewErrorsTest, SampsonAndTransferOnKnownGeometry) {
  // Rectified pair (pure x translation): F = [e_x]_x, epipolar lines are rows.
  // A vertical offset d splits evenly between the two images: Sampson^2 =
  // d^2/2.
  const Eigen::Matrix3d F = Skew(Eigen::Vector3d::UnitX());
  EXPECT_NEAR(SampsonErrorSquared(F, {10.0, 20.0}, {50.0, 22.0}), 2.0, 1e-12);
  EXPECT_NEAR(SampsonErrorSquared(F, {10.0, 20.0}, {-30.0, 20.0}), 0.0, 1e-12);
  EXPECT_NEAR(SampsonErrorSquared(2.5 * F, {10.0, 20.0}, {50.0, 22.0}), 2.0,
              1e-12);  // scale-free
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  H(0, 2) = 3.0;
  H(1, 2) = 4.0;
  EXPECT_NEAR(HomographyErrorSquared(H, {1.0, 1.0}, {5.0, 5.0}), 1.0, 1e-12);
  EXPECT_NEAR(HomographyErrorSquared(7.0 * H, {1.0, 1.0}, {4.0, 5.0}), 0.0,
              1e-12);
  // Points mapped to infinity and NaN are never inliers.
  Eigen::Matrix3d Hinf = Eigen::Matrix3d::Identity();
  Hinf.row(2) << 1.0, 0.0, 0.0;
  EXPECT_FALSE(HomographyErrorSquared(Hinf, {0.0, 3.0}, {1.0, 1.0}) <= 1e6);
  EXPECT_FALSE(SampsonErrorSquared(F, {std::nan(""), 1.0}, {1.0, 1.0}) <= 1e6);
}

// --- Decomposition, pose, triangulation
// -----------------------------------------

TEST(EssentialDecompositionTest, MatchesOpenCvDecomposeEssentialMat) {
  // The two rotations agree with cv::decomposeEssentialMat as a set
  // (< 1e-9 deg) and t up to sign (< 1e-9 deg); one of them is the truth.
  for (int trial = 0; trial < 20; ++trial) {
    const Scene scene = MakeScene(14000 + trial, NoiseFree(5));
    const Eigen::Matrix3d E = scene.E();
    Eigen::Matrix3d R1, R2;
    Eigen::Vector3d t;
    DecomposeEssential(E, &R1, &R2, &t);
    cv::Mat E_cv(3, 3, CV_64F), R1_cv, R2_cv, t_cv;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) E_cv.at<double>(r, c) = E(r, c);
    cv::decomposeEssentialMat(E_cv, R1_cv, R2_cv, t_cv);
    const Eigen::Matrix3d A = FromCv(R1_cv), B = FromCv(R2_cv);
    const double same =
        std::max(RotationErrorDeg(R1, A), RotationErrorDeg(R2, B));
    const double swapped =
        std::max(RotationErrorDeg(R1, B), RotationErrorDeg(R2, A));
    EXPECT_LT(std::min(same, swapped), 1e-9);
    const Eigen::Vector3d tcv(t_cv.at<double>(0), t_cv.at<double>(1),
                              t_cv.at<double>(2));
    EXPECT_NEAR(t.norm(), 1.0, 1e-12);
    EXPECT_LT(std::min(AngleBetweenDeg(t, tcv), AngleBetweenDeg(-t, tcv)),
              1e-9);
    EXPECT_LT(
        std::min(RotationErrorDeg(R1, scene.R), RotationErrorDeg(R2, scene.R)),
        1e-9);
    EXPECT_NEAR(R1.determinant(), 1.0, 1e-12);
    EXPECT_NEAR(R2.determinant(), 1.0, 1e-12);
  }
}

TEST(EssentialPoseTest, RecoverPoseFindsTheTruePose) {
  // Noise-free: R within 1e-6 deg, t direction within 1e-6 deg, all points in
  // front.
  for (int trial = 0; trial < 20; ++trial) {
    const Scene scene = MakeScene(15000 + trial, NoiseFree(100));
    for (double sign : {1.0, -1.0}) {  // E is defined up to sign
      Rigid3 pose;
      std::vector<bool> in_front;
      const size_t count = RecoverPoseFromEssential(
          sign * scene.E(), scene.x1n, scene.x2n, &pose, &in_front);
      EXPECT_EQ(count, 100u);
      EXPECT_EQ(std::count(in_front.begin(), in_front.end(), true), 100);
      EXPECT_LT(RotationErrorDeg(pose.rotation.toRotationMatrix(), scene.R),
                1e-6);
      EXPECT_LT(AngleBetweenDeg(pose.translation, scene.t), 1e-6);
      EXPECT_NEAR(pose.translation.norm(), 1.0, 1e-12);
    }
  }
}

TEST(EssentialPoseTest, PointsAtInfinityAreNotInFront) {
  // 60 points at depth 3-8 (baselines) and 40 at depth 1e5: the far ones are
  // beyond 1000 baselines and count as not in front (as COLMAP's cheirality).
  SceneOptions o = NoiseFree(60);
  Scene scene = MakeScene(16, o);
  o.num_inliers = 40;
  o.min_depth = 1e5;
  o.max_depth = 2e5;
  const Scene far = MakeScene(16, o);  // same pose (same seed)
  ASSERT_LT((far.R - scene.R).norm(), 1e-15);
  scene.x1n.insert(scene.x1n.end(), far.x1n.begin(), far.x1n.end());
  scene.x2n.insert(scene.x2n.end(), far.x2n.begin(), far.x2n.end());
  Rigid3 pose;
  std::vector<bool> in_front;
  const size_t count = RecoverPoseFromEssential(scene.E(), scene.x1n, scene.x2n,
                                                &pose, &in_front);
  EXPECT_EQ(count, 60u);
  for (size_t i = 0; i < in_front.size(); ++i)
    EXPECT_EQ(in_front[i], i < 60) << i;
  EXPECT_LT(RotationErrorDeg(pose.rotation.toRotationMatrix(), scene.R), 1e-6);
}

TEST(EssentialPoseTest, BadInputGivesNoPointsInFront) {
  const Scene scene = MakeScene(17, NoiseFree(10));
  Rigid3 pose;
  std::vector<bool> in_front;
  EXPECT_EQ(RecoverPoseFromEssential(Eigen::Matrix3d::Zero(), scene.x1n,
                                     scene.x2n, &pose, &in_front),
            0u);
  EXPECT_EQ(in_front.size(), 10u);
  Eigen::Matrix3d nan_E = scene.E();
  nan_E(1, 1) = std::nan("");
  EXPECT_EQ(
      RecoverPoseFromEssential(nan_E, scene.x1n, scene.x2n, &pose, &in_front),
      0u);
  const Points2D fewer(scene.x2n.begin(), scene.x2n.begin() + 3);
  EXPECT_EQ(
      RecoverPoseFromEssential(scene.E(), scene.x1n, fewer, &pose, &in_front),
      0u);
}

TEST(TwoViewTriangulationTest, TriangulatesExactlyAndMeasuresTheAngle) {
  // cam2 = cam1 shifted by 1 along +x (centre (1, 0, 0)), no rotation.
  const Rigid3 pose(Eigen::Quaterniond::Identity(),
                    Eigen::Vector3d(-1.0, 0.0, 0.0));
  const Eigen::Vector3d X(0.5, 0.0, 2.0);
  const Eigen::Vector3d X2 = pose * X;
  const Eigen::Vector3d T =
      TriangulatePoint(pose, X.hnormalized(), X2.hnormalized());
  EXPECT_LT((T - X).norm(), 1e-12);
  // Rays from (0,0,0) and (1,0,0) to (0.5, 0, 2): atan(0.25) + atan(0.25).
  EXPECT_NEAR(TriangulationAngle(pose, X), 2.0 * std::atan(0.25), 1e-12);
  // Random general poses.
  const Scene scene = MakeScene(18, NoiseFree(50));
  for (size_t i = 0; i < scene.points.size(); ++i) {
    const Eigen::Vector3d Ti =
        TriangulatePoint(scene.Pose(), scene.x1n[i], scene.x2n[i]);
    EXPECT_LT((Ti - scene.points[i]).norm(), 1e-9 * scene.points[i].norm());
  }
}

// --- RANSAC
// -------------------------------------------------------------------

RansacOptions TestRansacOptions(double max_error, uint64_t seed) {
  RansacOptions o;
  o.max_error = max_error;
  o.seed = seed;
  return o;
}

TEST(EssentialRansacTest, RecoversPoseWithHalfOutliers) {
  // 1000 inliers (0.5 px noise) + 1000 random pixel pairs; threshold 2 px.
  // Margins: rotation < 0.1 deg, translation direction < 1 deg, Sampson RMS
  // over the true inliers < 1 px (the noise alone gives ~0.5 px), recall of
  // the true inliers > 95%, precision > 95%. (With 500 inliers the
  // maximum-likelihood fit on the clean inliers alone is off by up to 0.16 deg
  // on some of these random geometries, so 1000 are used; over 30 seeds the
  // errors seen were <= 0.06 deg for E and <= 0.08 deg for F.)
  for (int trial = 0; trial < 5; ++trial) {
    const Scene scene = MakeScene(20000 + trial, SceneOptions());
    const TwoViewModelResult r = EstimateEssentialRansac(
        scene.x1n, scene.x2n, TestRansacOptions(2.0 / kFocal, trial));
    ASSERT_TRUE(r.success);
    Rigid3 pose;
    RecoverPoseFromEssential(r.matrix, Select(scene.x1n, r.inlier_mask),
                             Select(scene.x2n, r.inlier_mask), &pose);
    EXPECT_LT(RotationErrorDeg(pose.rotation.toRotationMatrix(), scene.R), 0.1)
        << trial;
    EXPECT_LT(AngleBetweenDeg(pose.translation, scene.t), 1.0) << trial;
    EXPECT_LT(SampsonRmsPx(FundamentalFromEssential(r.matrix), scene), 1.0)
        << trial;
    double recall, precision;
    MaskQuality(r.inlier_mask, scene, &recall, &precision);
    EXPECT_GT(recall, 0.95) << trial;
    EXPECT_GT(precision, 0.95) << trial;
    EXPECT_EQ(r.num_inliers,
              static_cast<size_t>(std::count(r.inlier_mask.begin(),
                                             r.inlier_mask.end(), true)));
    EXPECT_LT(r.report.num_trials, 10000u);
  }
}

TEST(FundamentalRansacTest, RecoversPoseWithHalfOutliers) {
  // As the E test, in pixels; the pose comes from E = K^T F K.
  for (int trial = 0; trial < 5; ++trial) {
    const Scene scene = MakeScene(21000 + trial, SceneOptions());
    const TwoViewModelResult r = EstimateFundamentalRansac(
        scene.x1, scene.x2, TestRansacOptions(2.0, trial));
    ASSERT_TRUE(r.success);
    EXPECT_LT(std::abs(r.matrix.determinant()), 1e-12);
    const Eigen::Matrix3d E =
        Intrinsics().transpose() * r.matrix * Intrinsics();
    Rigid3 pose;
    RecoverPoseFromEssential(E, Select(scene.x1n, r.inlier_mask),
                             Select(scene.x2n, r.inlier_mask), &pose);
    EXPECT_LT(RotationErrorDeg(pose.rotation.toRotationMatrix(), scene.R), 0.1)
        << trial;
    EXPECT_LT(AngleBetweenDeg(pose.translation, scene.t), 1.0) << trial;
    EXPECT_LT(SampsonRmsPx(r.matrix, scene), 1.0) << trial;
    double recall, precision;
    MaskQuality(r.inlier_mask, scene, &recall, &precision);
    EXPECT_GT(recall, 0.95) << trial;
    EXPECT_GT(precision, 0.95) << trial;
  }
}

TEST(HomographyRansacTest, RecoversThePlaneWithHalfOutliers) {
  // Planar scene, 1000 inliers + 1000 outliers, threshold 2 px. Margins: the
  // estimate maps the noise-free points within 0.3 px RMS of the true
  // homography; recall > 95%, precision > 95%.
  for (int trial = 0; trial < 5; ++trial) {
    SceneOptions o;
    o.planar = true;
    const Scene scene = MakeScene(22000 + trial, o);
    const TwoViewModelResult r = EstimateHomographyRansac(
        scene.x1, scene.x2, TestRansacOptions(2.0, trial));
    ASSERT_TRUE(r.success);
    double sum = 0.0;
    size_t n = 0;
    for (size_t i = 0; i < scene.points.size(); ++i) {
      if (!scene.inlier[i]) continue;
      const Eigen::Vector2d clean1 = ToPixel(scene.points[i]);
      const Eigen::Vector2d clean2 =
          ToPixel(scene.R * scene.points[i] + scene.t);
      sum += HomographyErrorSquared(r.matrix, clean1, clean2);
      ++n;
    }
    EXPECT_LT(std::sqrt(sum / n), 0.3) << trial;
    double recall, precision;
    MaskQuality(r.inlier_mask, scene, &recall, &precision);
    EXPECT_GT(recall, 0.95) << trial;
    EXPECT_GT(precision, 0.95) << trial;
  }
}

TEST(EssentialRansacTest, AgreesWithOpenCvFindEssentialMat) {
  // Noise-free, 200 matches of which 10% outliers, threshold 0.1 px (so that
  // only an all-inlier sample reaches the maximum inlier count): OpenCV's
  // RANSAC findEssentialMat + recoverPose and ours give the same R within
  // 0.01 deg (both are then within 1e-3 deg of the truth).
  for (int trial = 0; trial < 10; ++trial) {
    SceneOptions o = NoiseFree(180);
    o.num_outliers = 20;
    const Scene scene = MakeScene(23000 + trial, o);
    const TwoViewModelResult r = EstimateEssentialRansac(
        scene.x1n, scene.x2n, TestRansacOptions(0.1 / kFocal, trial));
    ASSERT_TRUE(r.success);
    Rigid3 pose;
    RecoverPoseFromEssential(r.matrix, Select(scene.x1n, r.inlier_mask),
                             Select(scene.x2n, r.inlier_mask), &pose);
    const Eigen::Matrix3d ours = pose.rotation.toRotationMatrix();

    cv::Mat mask;
    const std::vector<cv::Point2d> p1 = ToCv(scene.x1), p2 = ToCv(scene.x2);
    const cv::Mat E_cv = cv::findEssentialMat(p1, p2, CvIntrinsics(),
                                              cv::RANSAC, 0.999, 0.1, mask);
    ASSERT_EQ(E_cv.rows, 3);
    cv::Mat R_cv, t_cv;
    cv::recoverPose(E_cv, p1, p2, CvIntrinsics(), R_cv, t_cv, mask);
    const Eigen::Matrix3d theirs = FromCv(R_cv);
    EXPECT_LT(RotationErrorDeg(ours, theirs), 0.01) << trial;
    EXPECT_LT(RotationErrorDeg(ours, scene.R), 1e-3) << trial;
    EXPECT_LT(RotationErrorDeg(theirs, scene.R), 1e-3) << trial;
  }
}

TEST(EssentialRansacTest, MismatchedSizesFail) {
  const Scene scene = MakeScene(24, NoiseFree(20));
  const Points2D fewer(scene.x2n.begin(), scene.x2n.begin() + 10);
  const TwoViewModelResult r =
      EstimateEssentialRansac(scene.x1n, fewer, TestRansacOptions(1e-3, 0));
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.inlier_mask.size(), 20u);
  EXPECT_EQ(r.num_inliers, 0u);
  EXPECT_FALSE(
      EstimateFundamentalRansac(scene.x1, fewer, TestRansacOptions(1.0, 0))
          .success);
  EXPECT_FALSE(
      EstimateHomographyRansac(fewer, scene.x1, TestRansacOptions(1.0, 0))
          .success);
  // Too few data for a sample.
  const Points2D four(scene.x1n.begin(), scene.x1n.begin() + 4);
  EXPECT_FALSE(
      EstimateEssentialRansac(four, four, TestRansacOptions(1e-3, 0)).success);
}

TEST(HomographyRansacTest, TrialCountFollowsRansacRequiredTrials) {
  // Noise-free plane, 400 inliers + 600 outliers (w = 0.4), confidence 0.999.
  // The engine stops at the first trial >= RansacRequiredTrials(best inliers),
  // so num_trials >= that number always; it equals it unless the first
  // all-inlier sample came later, which has probability <= 1 - confidence
  // per run: over 20 seeds, at most 2 runs may exceed it. Either way it is
  // far below max_iterations.
  SceneOptions o = PlanarNoiseFree(400);
  o.num_outliers = 600;
  const Scene scene = MakeScene(25, o);
  const size_t max_iterations = 100000;
  int exact = 0;
  for (uint64_t seed = 0; seed < 20; ++seed) {
    RansacOptions options = TestRansacOptions(2.0, seed);
    options.max_iterations = static_cast<int>(max_iterations);
    const TwoViewModelResult r =
        EstimateHomographyRansac(scene.x1, scene.x2, options);
    ASSERT_TRUE(r.success);
    EXPECT_GE(r.num_inliers, 400u);
    EXPECT_LE(r.num_inliers, 410u);  // a few outliers may fall within 2 px
    const size_t required = RansacRequiredTrials(
        r.num_inliers, scene.x1.size(), 4, options.confidence, max_iterations);
    const size_t required_true = RansacRequiredTrials(
        400, scene.x1.size(), 4, options.confidence, max_iterations);
    EXPECT_GE(r.report.num_trials, required) << seed;
    EXPECT_LE(required, required_true);
    if (r.report.num_trials == required) ++exact;
    EXPECT_LT(r.report.num_trials, max_iterations / 20) << seed;
  }
  EXPECT_GE(exact, 18);
}

TEST(FundamentalRansacTest, TrialCountFollowsRansacRequiredTrials) {
  // As the homography test with samples of 7: 600 inliers + 400 outliers.
  SceneOptions o = NoiseFree(600);
  o.num_outliers = 400;
  const Scene scene = MakeScene(26, o);
  const size_t max_iterations = 100000;
  int exact = 0;
  for (uint64_t seed = 0; seed < 20; ++seed) {
    RansacOptions options = TestRansacOptions(1.0, seed);
    options.max_iterations = static_cast<int>(max_iterations);
    const TwoViewModelResult r =
        EstimateFundamentalRansac(scene.x1, scene.x2, options);
    ASSERT_TRUE(r.success);
    EXPECT_GE(r.num_inliers, 600u);
    const size_t required = RansacRequiredTrials(
        r.num_inliers, scene.x1.size(), 7, options.confidence, max_iterations);
    EXPECT_GE(r.report.num_trials, required) << seed;
    if (r.report.num_trials == required) ++exact;
    EXPECT_LT(r.report.num_trials, max_iterations / 20) << seed;
  }
  EXPECT_GE(exact, 18);
}

// --- Model selection
// ----------------------------------------------------------

TwoViewGeometry Verify(const Scene& scene, bool calibrated,
                       const TwoViewOptions& options = TwoViewOptions()) {
  const Camera camera = PinholeCamera();
  return EstimateTwoViewGeometry(scene.x1, scene.x2,
                                 calibrated ? &camera : nullptr,
                                 calibrated ? &camera : nullptr, options);
}

SceneOptions SelectionScene() {
  SceneOptions o;
  o.num_inliers = 300;
  o.num_outliers = 100;
  return o;
}

void ExpectSortedUnique(const std::vector<uint32_t>& inliers, size_t n) {
  for (size_t i = 1; i < inliers.size(); ++i)
    EXPECT_LT(inliers[i - 1], inliers[i]);
  for (uint32_t i : inliers) EXPECT_LT(i, n);
}

TEST(TwoViewGeometryTest, GeneralSceneIsCalibrated) {
  // Margins: rotation < 0.1 deg, translation direction < 1 deg, inlier recall
  // and precision > 95%, median triangulation angle within 0.5 deg of the
  // truth's.
  for (int trial = 0; trial < 3; ++trial) {
    const Scene scene = MakeScene(30000 + trial, SelectionScene());
    const TwoViewGeometry g = Verify(scene, true);
    ASSERT_EQ(g.config, TwoViewConfig::kCalibrated) << g.reason;
    EXPECT_TRUE(g.reason.empty());
    EXPECT_LT(
        RotationErrorDeg(g.cam2_from_cam1.rotation.toRotationMatrix(), scene.R),
        0.1);
    EXPECT_LT(AngleBetweenDeg(g.cam2_from_cam1.translation, scene.t), 1.0);
    EXPECT_NEAR(g.cam2_from_cam1.translation.norm(), 1.0, 1e-9);
    ExpectSortedUnique(g.inliers, scene.x1.size());
    double recall, precision;
    MaskQuality(IndicesToMask(g.inliers, scene.x1.size()), scene, &recall,
                &precision);
    EXPECT_GT(recall, 0.95);
    EXPECT_GT(precision, 0.95);
    EXPECT_NEAR(g.median_tri_angle_deg, TrueMedianAngleDeg(scene), 0.5);
    EXPECT_LT(g.h_f_inlier_ratio, 0.8);
    EXPECT_LT(ProjectiveDistance(g.E, scene.E()), 0.01);
    EXPECT_LT(SampsonRmsPx(g.F, scene), 1.0);
    EXPECT_GT(g.H.norm(), 0.0);
  }
}

TEST(TwoViewGeometryTest, GeneralSceneWithoutCamerasIsUncalibrated) {
  for (int trial = 0; trial < 3; ++trial) {
    const Scene scene = MakeScene(31000 + trial, SelectionScene());
    const TwoViewGeometry g = Verify(scene, false);
    ASSERT_EQ(g.config, TwoViewConfig::kUncalibrated) << g.reason;
    EXPECT_LT(SampsonRmsPx(g.F, scene), 1.0);
    EXPECT_TRUE(g.E.isZero());
    EXPECT_EQ(g.median_tri_angle_deg, 0.0);
    double recall, precision;
    MaskQuality(IndicesToMask(g.inliers, scene.x1.size()), scene, &recall,
                &precision);
    EXPECT_GT(recall, 0.95);
    EXPECT_GT(precision, 0.95);
  }
}

TEST(TwoViewGeometryTest, OnlyOneCameraIsUncalibrated) {
  const Scene scene = MakeScene(31500, SelectionScene());
  const Camera camera = PinholeCamera();
  const TwoViewGeometry g = EstimateTwoViewGeometry(scene.x1, scene.x2, &camera,
                                                    nullptr, TwoViewOptions());
  EXPECT_EQ(g.config, TwoViewConfig::kUncalibrated) << g.reason;
}

TEST(TwoViewGeometryTest, PlanarSceneWithTranslationIsPlanar) {
  // A tilted plane at ~5 baselines: H explains the matches, the triangulation
  // angle (~10 deg) is far above min_tri_angle_deg.
  for (int trial = 0; trial < 3; ++trial) {
    SceneOptions o = SelectionScene();
    o.planar = true;
    const Scene scene = MakeScene(32000 + trial, o);
    const TwoViewGeometry g = Verify(scene, true);
    ASSERT_EQ(g.config, TwoViewConfig::kPlanar)
        << TwoViewConfigName(g.config) << " " << g.reason;
    EXPECT_GT(g.h_f_inlier_ratio, 0.8);
    EXPECT_GT(g.median_tri_angle_deg, 1.5);
    EXPECT_NEAR(g.cam2_from_cam1.translation.norm(), 1.0, 1e-9);
    double recall, precision;
    MaskQuality(IndicesToMask(g.inliers, scene.x1.size()), scene, &recall,
                &precision);
    EXPECT_GT(recall, 0.95);
    EXPECT_GT(precision, 0.95);
  }
}

TEST(TwoViewGeometryTest, PureRotationIsPanoramic) {
  // t = 0: every E = [t]x R fits, the triangulation angle is ~0. Margin: the
  // rotation from the inlier bearings within 0.1 deg of the truth.
  for (int trial = 0; trial < 3; ++trial) {
    SceneOptions o = SelectionScene();
    o.baseline = 0.0;
    const Scene scene = MakeScene(33000 + trial, o);
    const TwoViewGeometry g = Verify(scene, true);
    ASSERT_EQ(g.config, TwoViewConfig::kPanoramic)
        << TwoViewConfigName(g.config) << " " << g.reason;
    EXPECT_LT(g.median_tri_angle_deg, 1.5);
    EXPECT_GT(g.h_f_inlier_ratio, 0.8);
    EXPECT_LT(
        RotationErrorDeg(g.cam2_from_cam1.rotation.toRotationMatrix(), scene.R),
        0.1);
    EXPECT_TRUE(g.cam2_from_cam1.translation.isZero());
    double recall, precision;
    MaskQuality(IndicesToMask(g.inliers, scene.x1.size()), scene, &recall,
                &precision);
    EXPECT_GT(recall, 0.95);
  }
}

TEST(TwoViewGeometryTest, UncalibratedPlanarOrRotationIsPlanarOrPanoramic) {
  for (int trial = 0; trial < 2; ++trial) {
    for (bool planar : {true, false}) {
      SceneOptions o = SelectionScene();
      o.planar = planar;
      o.baseline = planar ? 1.0 : 0.0;
      const Scene scene = MakeScene(34000 + trial, o);
      const TwoViewGeometry g = Verify(scene, false);
      EXPECT_EQ(g.config, TwoViewConfig::kPlanarOrPanoramic)
          << TwoViewConfigName(g.config) << " " << g.reason;
      EXPECT_GT(g.h_f_inlier_ratio, 0.8);
      EXPECT_GT(g.H.norm(), 0.0);
    }
  }
}

TEST(TwoViewGeometryTest, IdenticalPointsAreDegenerate) {
  std::mt19937_64 rng(35);
  std::uniform_real_distribution<double> u(0.0, 1000.0);
  Points2D points;
  for (int i = 0; i < 200; ++i) points.emplace_back(u(rng), 0.75 * u(rng));
  const Camera camera = PinholeCamera();
  for (bool calibrated : {true, false}) {
    const TwoViewGeometry g = EstimateTwoViewGeometry(
        points, points, calibrated ? &camera : nullptr,
        calibrated ? &camera : nullptr, TwoViewOptions());
    EXPECT_EQ(g.config, TwoViewConfig::kDegenerate);
    EXPECT_NE(g.reason.find("displacement"), std::string::npos) << g.reason;
    EXPECT_TRUE(g.inliers.empty());
  }
}

TEST(TwoViewGeometryTest, IdenticalImagesWithOutliersAreDegenerate) {
  // 45% identical points and 55% random pairs: the median over all matches
  // is large, but the winning model's inliers do not move.
  std::mt19937_64 rng(36);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Points2D a, b;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector2d p(kWidth * u(rng), kHeight * u(rng));
    a.push_back(p);
    if (i % 20 < 9) {
      b.push_back(p);
    } else {
      b.emplace_back(kWidth * u(rng), kHeight * u(rng));
    }
  }
  const Camera camera = PinholeCamera();
  for (bool calibrated : {true, false}) {
    const TwoViewGeometry g = EstimateTwoViewGeometry(
        a, b, calibrated ? &camera : nullptr, calibrated ? &camera : nullptr,
        TwoViewOptions());
    EXPECT_EQ(g.config, TwoViewConfig::kDegenerate)
        << TwoViewConfigName(g.config) << " calibrated " << calibrated;
    EXPECT_NE(g.reason.find("displacement"), std::string::npos) << g.reason;
  }
}

TEST(TwoViewGeometryTest, TooFewMatchesIsUnverifiedWithReason) {
  SceneOptions o = NoiseFree(10);
  const Scene scene = MakeScene(37, o);
  TwoViewGeometry g = Verify(scene, true);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason, "10 matches, below min_inliers 15");
  TwoViewOptions low;
  low.min_inliers = 3;
  const Points2D four1(scene.x1.begin(), scene.x1.begin() + 4);
  const Points2D four2(scene.x2.begin(), scene.x2.begin() + 4);
  const Camera camera = PinholeCamera();
  g = EstimateTwoViewGeometry(four1, four2, &camera, &camera, low);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason,
            "4 usable matches, fewer than the 5 an essential matrix needs");
  const Points2D six1(scene.x1.begin(), scene.x1.begin() + 6);
  const Points2D six2(scene.x2.begin(), scene.x2.begin() + 6);
  g = EstimateTwoViewGeometry(six1, six2, nullptr, nullptr, low);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason,
            "6 usable matches, fewer than the 7 a fundamental matrix needs");
}

TEST(TwoViewGeometryTest, TooFewInliersIsUnverifiedWithReason) {
  // 20 true matches among 120: no model reaches min_inliers 30.
  SceneOptions o;
  o.num_inliers = 20;
  o.num_outliers = 100;
  const Scene scene = MakeScene(38, o);
  TwoViewOptions options;
  options.min_inliers = 30;
  for (bool calibrated : {true, false}) {
    const TwoViewGeometry g = Verify(scene, calibrated, options);
    EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
    EXPECT_TRUE(std::regex_match(
        g.reason, std::regex("[0-9]+ inliers, below min_inliers 30")))
        << g.reason;
    EXPECT_TRUE(g.inliers.empty());
  }
}

TEST(TwoViewGeometryTest, BadInputNeverCrashes) {
  const Camera camera = PinholeCamera();
  const TwoViewOptions options;
  TwoViewGeometry g =
      EstimateTwoViewGeometry({}, {}, &camera, &camera, options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason, "no matches");

  const Scene scene = MakeScene(39, SelectionScene());
  const Points2D fewer(scene.x2.begin(), scene.x2.begin() + 100);
  g = EstimateTwoViewGeometry(scene.x1, fewer, &camera, &camera, options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason,
            "x1 has 400 points but x2 has 100 points; they must correspond one "
            "to one");

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Points2D all_nan(50, Eigen::Vector2d(nan, nan));
  g = EstimateTwoViewGeometry(all_nan, all_nan, &camera, &camera, options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason,
            "0 usable matches (50 of 50 dropped for non-finite coordinates), "
            "fewer than the 5 "
            "an essential matrix needs");
  const Points2D all_inf(50, Eigen::Vector2d(inf, -inf));
  g = EstimateTwoViewGeometry(all_inf, all_nan, nullptr, nullptr, options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);

  // Huge but finite coordinates: overflowing residuals are outliers.
  Points2D huge = scene.x1;
  for (Eigen::Vector2d& p : huge) p *= 1e300;
  for (bool calibrated : {true, false}) {
    g = EstimateTwoViewGeometry(huge, scene.x2, calibrated ? &camera : nullptr,
                                calibrated ? &camera : nullptr, options);
    EXPECT_NE(g.config, TwoViewConfig::kCalibrated);
    EXPECT_NE(g.config, TwoViewConfig::kUncalibrated);
  }

  // 10% of the matches with NaN or inf coordinates: still verified, and none
  // of them is an inlier.
  Points2D x1 = scene.x1, x2 = scene.x2;
  std::set<uint32_t> broken;
  for (uint32_t i = 0; i < x1.size(); i += 10) {
    (i % 20 == 0 ? x1[i].x() : x2[i].y()) = (i % 30 == 0) ? inf : nan;
    broken.insert(i);
  }
  for (bool calibrated : {true, false}) {
    g = EstimateTwoViewGeometry(x1, x2, calibrated ? &camera : nullptr,
                                calibrated ? &camera : nullptr, options);
    EXPECT_EQ(g.config, calibrated ? TwoViewConfig::kCalibrated
                                   : TwoViewConfig::kUncalibrated)
        << g.reason;
    for (uint32_t i : g.inliers) EXPECT_EQ(broken.count(i), 0u) << i;
    EXPECT_GT(g.inliers.size(), 250u);
  }

  // Invalid cameras.
  Camera wrong_params = camera;
  wrong_params.params.pop_back();
  g = EstimateTwoViewGeometry(scene.x1, scene.x2, &wrong_params, &camera,
                              options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(
      g.reason.rfind("camera1: camera model PINHOLE takes 4 parameters", 0), 0u)
      << g.reason;
  Camera zero_focal = camera;
  zero_focal.params[0] = zero_focal.params[1] = 0.0;
  g = EstimateTwoViewGeometry(scene.x1, scene.x2, &camera, &zero_focal,
                              options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_EQ(g.reason, "camera2: the focal length must be > 0, got 0");
  Camera nan_params = camera;
  nan_params.params[2] = nan;
  g = EstimateTwoViewGeometry(scene.x1, scene.x2, &nan_params, &camera,
                              options);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_NE(g.reason.find("finite"), std::string::npos) << g.reason;

  // Invalid options.
  TwoViewOptions bad;
  bad.max_error_px = -1.0;
  g = EstimateTwoViewGeometry(scene.x1, scene.x2, &camera, &camera, bad);
  EXPECT_EQ(g.config, TwoViewConfig::kUnverified);
  EXPECT_NE(g.reason.find("max_error_px"), std::string::npos) << g.reason;
}

TEST(TwoViewGeometryTest, OptionsCheckNamesTheField) {
  EXPECT_TRUE(TwoViewOptions().Check().ok());
  const auto expect_invalid = [](const TwoViewOptions& o,
                                 const std::string& field) {
    const Status s = o.Check();
    EXPECT_FALSE(s.ok()) << field;
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("TwoViewOptions." + field), std::string::npos)
        << s.message();
  };
  TwoViewOptions o;
  o.min_inliers = 0;
  expect_invalid(o, "min_inliers");
  o = TwoViewOptions();
  o.max_error_px = std::numeric_limits<double>::quiet_NaN();
  expect_invalid(o, "max_error_px");
  o = TwoViewOptions();
  o.max_error_px = 0.0;
  expect_invalid(o, "max_error_px");
  o = TwoViewOptions();
  o.confidence = 1.5;
  expect_invalid(o, "confidence");
  o = TwoViewOptions();
  o.confidence = 0.0;
  expect_invalid(o, "confidence");
  o = TwoViewOptions();
  o.max_iterations = 0;
  expect_invalid(o, "max_iterations");
  o = TwoViewOptions();
  o.max_h_inlier_ratio = -0.1;
  expect_invalid(o, "max_h_inlier_ratio");
  o = TwoViewOptions();
  o.min_tri_angle_deg = std::numeric_limits<double>::infinity();
  expect_invalid(o, "min_tri_angle_deg");
  o = TwoViewOptions();
  o.min_e_f_inlier_ratio = 2.0;
  expect_invalid(o, "min_e_f_inlier_ratio");
  o = TwoViewOptions();
  o.max_error_px = -2.0;
  EXPECT_EQ(o.Check().message(),
            "TwoViewOptions.max_error_px (the RANSAC inlier threshold in "
            "pixels) must be a finite "
            "number > 0, got -2");
}

TEST(TwoViewGeometryTest, DeterministicForASeed) {
  const Scene scene = MakeScene(40, SelectionScene());
  TwoViewOptions options;
  options.seed = 7;
  const TwoViewGeometry a = Verify(scene, true, options);
  const TwoViewGeometry b = Verify(scene, true, options);
  EXPECT_EQ(a.config, b.config);
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(a.E, b.E);
  EXPECT_EQ(a.F, b.F);
  EXPECT_EQ(a.H, b.H);
  EXPECT_EQ(a.cam2_from_cam1.rotation.coeffs(),
            b.cam2_from_cam1.rotation.coeffs());
  EXPECT_EQ(a.median_tri_angle_deg, b.median_tri_angle_deg);
  options.seed = 8;
  const TwoViewGeometry c = Verify(scene, true, options);
  EXPECT_EQ(c.config, TwoViewConfig::kCalibrated);
}

TEST(TwoViewGeometryTest, WrongIntrinsicsFallBackToUncalibrated) {
  // Focal 1000 px, told 250 px with a principal point far off: E fits far
  // fewer matches than F (E/F < 0.95), so the pair is uncalibrated.
  const Scene scene = MakeScene(41, SelectionScene());
  Camera wrong = PinholeCamera();
  wrong.params = {250.0, 250.0, 100.0, 700.0};
  const TwoViewGeometry g = EstimateTwoViewGeometry(scene.x1, scene.x2, &wrong,
                                                    &wrong, TwoViewOptions());
  EXPECT_EQ(g.config, TwoViewConfig::kUncalibrated)
      << TwoViewConfigName(g.config) << " " << g.reason;
}

TEST(TwoViewGeometryTest, ConfigNames) {
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kUnverified), "unverified");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kDegenerate), "degenerate");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kCalibrated), "calibrated");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kUncalibrated), "uncalibrated");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kPlanar), "planar");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kPanoramic), "panoramic");
  EXPECT_STREQ(TwoViewConfigName(TwoViewConfig::kPlanarOrPanoramic),
               "planar_or_panoramic");
}

TEST(TwoViewGeometryTest, TimingOn8000Matches) {
  // Not an assertion on speed (that is the benchmarks' job): prints the wall
  // time of one EstimateTwoViewGeometry call on 8000 matches for the budget.
  for (int outliers_percent : {20, 50}) {
    SceneOptions o;
    o.num_outliers = 8000 * outliers_percent / 100;
    o.num_inliers = 8000 - o.num_outliers;
    const Scene scene = MakeScene(42, o);
    for (bool calibrated : {true, false}) {
      const auto start = std::chrono::steady_clock::now();
      const TwoViewGeometry g = Verify(scene, calibrated);
      const double ms = std::chrono::duration<double, std::milli>(
                            std::chrono::steady_clock::now() - start)
                            .count();
      std::printf(
          "[ timing   ] EstimateTwoViewGeometry, 8000 matches, %d%% outliers, "
          "%s: %.1f ms"
          " (%s, %zu inliers)\n",
          outliers_percent, calibrated ? "calibrated" : "uncalibrated", ms,
          TwoViewConfigName(g.config), g.inliers.size());
      EXPECT_EQ(g.config, calibrated ? TwoViewConfig::kCalibrated
                                     : TwoViewConfig::kUncalibrated);
    }
  }
}

}  // namespace
}  // namespace percept::geometry
