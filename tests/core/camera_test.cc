#include "percept/core/camera.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

namespace percept {
namespace {

constexpr uint64_t kWidth = 3072;
constexpr uint64_t kHeight = 2048;

struct ModelCase {
  CameraModelId model;
  std::vector<double> params;
};

// Realistic parameters for a 3072x2048 image.
std::vector<ModelCase> AllModels() {
  return {
      {CameraModelId::kSimplePinhole, {1400.0, 1536.0, 1024.0}},
      {CameraModelId::kPinhole, {1400.0, 1390.0, 1530.5, 1020.25}},
      {CameraModelId::kSimpleRadial, {1400.0, 1536.0, 1024.0, -0.08}},
      {CameraModelId::kRadial, {1400.0, 1536.0, 1024.0, -0.1, 0.02}},
      {CameraModelId::kOpenCV,
       {1400.0, 1390.0, 1536.0, 1024.0, -0.1, 0.02, 1e-3, -5e-4}},
  };
}

TEST(CameraModel, ModelTableMatchesColmap) {
  const std::vector<std::string> names = {"SIMPLE_PINHOLE", "PINHOLE",
                                          "SIMPLE_RADIAL", "RADIAL", "OPENCV"};
  const std::vector<int> counts = {3, 4, 4, 5, 8};
  ASSERT_EQ(CameraModels().size(), names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    const std::optional<CameraModelId> by_name = CameraModelFromName(names[i]);
    ASSERT_TRUE(by_name.has_value()) << names[i];
    EXPECT_EQ(static_cast<size_t>(*by_name), i);
    EXPECT_EQ(CameraModelFromColmapId(static_cast<int32_t>(i)), by_name);
    EXPECT_EQ(CameraModelNumParams(*by_name), counts[i]);
  }
  EXPECT_FALSE(CameraModelFromName("OPENCV_FISHEYE").has_value());
  EXPECT_FALSE(CameraModelFromColmapId(5).has_value());
  for (const ModelCase& c : AllModels()) {
    EXPECT_EQ(static_cast<int>(c.params.size()), CameraModelNumParams(c.model));
  }
}

TEST(CameraModel, UnprojectInvertsProjectOverTheImage) {
  for (const ModelCase& c : AllModels()) {
    SCOPED_TRACE(GetCameraModelInfo(c.model).name);
    double fx, fy, cx, cy;
    const double* extra;
    camera_internal::Intrinsics(c.model, c.params.data(), &fx, &fy, &cx, &cy,
                                &extra);
    int n = 0;
    for (uint64_t py = 0; py <= kHeight; py += 64) {
      for (uint64_t px = 0; px <= kWidth; px += 64) {
        // A point whose undistorted projection is this pixel, at some depth.
        const double z = 1.5 + 0.01 * n++;
        const double point[3] = {(static_cast<double>(px) - cx) / fx * z,
                                 (static_cast<double>(py) - cy) / fy * z, z};
        double pixel[2];
        ASSERT_TRUE(Project(c.model, c.params.data(), point, pixel));
        // Distortion keeps the grid roughly in the image.
        EXPECT_GT(pixel[0], -0.2 * kWidth);
        EXPECT_LT(pixel[0], 1.2 * kWidth);
        double ray[3];
        Unproject(c.model, c.params.data(), pixel, ray);
        EXPECT_EQ(ray[2], 1.0);
        EXPECT_NEAR(ray[0], point[0] / point[2], 1e-9) << px << "," << py;
        EXPECT_NEAR(ray[1], point[1] / point[2], 1e-9) << px << "," << py;
        // And back: the ray projects onto the same pixel.
        double again[2];
        ASSERT_TRUE(Project(c.model, c.params.data(), ray, again));
        EXPECT_NEAR(again[0], pixel[0], 1e-6);
        EXPECT_NEAR(again[1], pixel[1], 1e-6);
      }
    }
  }
}

TEST(CameraModel, PrincipalPointAndPixelConvention) {
  for (const ModelCase& c : AllModels()) {
    double fx, fy, cx, cy;
    const double* extra;
    camera_internal::Intrinsics(c.model, c.params.data(), &fx, &fy, &cx, &cy,
                                &extra);
    const double on_axis[3] = {0.0, 0.0, 7.0};
    double pixel[2];
    ASSERT_TRUE(Project(c.model, c.params.data(), on_axis, pixel));
    EXPECT_EQ(pixel[0], cx);
    EXPECT_EQ(pixel[1], cy);
  }
}

TEST(CameraModel, PointsAtOrBehindTheCameraAreRejected) {
  for (const ModelCase& c : AllModels()) {
    double pixel[2] = {-1.0, -1.0};
    const double behind[3] = {0.1, 0.2, -1.0};
    const double at_zero[3] = {0.1, 0.2, 0.0};
    EXPECT_FALSE(Project(c.model, c.params.data(), behind, pixel));
    EXPECT_FALSE(Project(c.model, c.params.data(), at_zero, pixel));
  }
}

TEST(CameraModel, OpenCVMatchesCvProjectPoints) {
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const std::vector<double> params = {1400.0, 1390.0, 1536.0, 1024.0,
                                      -0.1,   0.02,   1e-3,   -5e-4};
  const cv::Matx33d k(params[0], 0.0, params[2], 0.0, params[1], params[3], 0.0,
                      0.0, 1.0);
  const std::vector<double> dist = {params[4], params[5], params[6], params[7]};
  for (int trial = 0; trial < 20; ++trial) {
    const cv::Vec3d rvec(0.3 * uni(rng), 0.3 * uni(rng), 0.3 * uni(rng));
    const cv::Vec3d tvec(0.5 * uni(rng), 0.5 * uni(rng), 0.5 * uni(rng));
    const Eigen::Vector3d axis(rvec[0], rvec[1], rvec[2]);
    const Eigen::Matrix3d rot =
        Eigen::AngleAxisd(axis.norm(), axis.normalized()).toRotationMatrix();
    const Eigen::Vector3d trans(tvec[0], tvec[1], tvec[2]);

    std::vector<cv::Point3d> world;
    for (int i = 0; i < 50; ++i) {
      world.emplace_back(2.0 * uni(rng), 1.5 * uni(rng), 6.0 + 2.0 * uni(rng));
    }
    std::vector<cv::Point2d> expected;
    cv::projectPoints(world, rvec, tvec, k, dist, expected);
    ASSERT_EQ(expected.size(), world.size());
    for (size_t i = 0; i < world.size(); ++i) {
      const Eigen::Vector3d cam =
          rot * Eigen::Vector3d(world[i].x, world[i].y, world[i].z) + trans;
      ASSERT_GT(cam.z(), 0.0);
      double pixel[2];
      ASSERT_TRUE(
          Project(CameraModelId::kOpenCV, params.data(), cam.data(), pixel));
      EXPECT_NEAR(pixel[0], expected[i].x, 1e-9) << "trial " << trial;
      EXPECT_NEAR(pixel[1], expected[i].y, 1e-9) << "trial " << trial;
    }
  }
}

// A minimal forward-mode dual number: the kind of scalar Ceres' Jet is.
struct Dual {
  double a = 0.0;  // value
  double d = 0.0;  // derivative
  Dual() = default;
  explicit Dual(double value, double derivative = 0.0)
      : a(value), d(derivative) {}
};
Dual operator+(Dual x, Dual y) { return Dual(x.a + y.a, x.d + y.d); }
Dual operator-(Dual x, Dual y) { return Dual(x.a - y.a, x.d - y.d); }
Dual operator-(Dual x) { return Dual(-x.a, -x.d); }
Dual operator*(Dual x, Dual y) {
  return Dual(x.a * y.a, x.d * y.a + x.a * y.d);
}
Dual operator/(Dual x, Dual y) {
  return Dual(x.a / y.a, (x.d * y.a - x.a * y.d) / (y.a * y.a));
}
Dual& operator+=(Dual& x, Dual y) { return x = x + y; }
Dual& operator-=(Dual& x, Dual y) { return x = x - y; }
bool operator<(Dual x, Dual y) { return x.a < y.a; }
bool operator>(Dual x, Dual y) { return x.a > y.a; }

TEST(CameraModel, ProjectWorksWithFloat) {
  for (const ModelCase& c : AllModels()) {
    SCOPED_TRACE(GetCameraModelInfo(c.model).name);
    const std::vector<float> fparams(c.params.begin(), c.params.end());
    const double point[3] = {0.37, -0.21, 1.9};
    const float fpoint[3] = {0.37f, -0.21f, 1.9f};
    double pixel[2];
    float fpixel[2];
    ASSERT_TRUE(Project(c.model, c.params.data(), point, pixel));
    ASSERT_TRUE(Project(c.model, fparams.data(), fpoint, fpixel));
    EXPECT_NEAR(fpixel[0], pixel[0], 1e-2);
    EXPECT_NEAR(fpixel[1], pixel[1], 1e-2);
  }
}

TEST(CameraModel, ProjectAndUnprojectWithDualNumbers) {
  for (const ModelCase& c : AllModels()) {
    SCOPED_TRACE(GetCameraModelInfo(c.model).name);
    std::vector<Dual> dparams;
    for (double p : c.params) dparams.emplace_back(p);
    const double point[3] = {0.37, -0.21, 1.9};
    // d pixel / d x by forward mode.
    const Dual dpoint[3] = {Dual(point[0], 1.0), Dual(point[1]),
                            Dual(point[2])};
    Dual dpixel[2];
    ASSERT_TRUE(Project(c.model, dparams.data(), dpoint, dpixel));
    double pixel[2];
    ASSERT_TRUE(Project(c.model, c.params.data(), point, pixel));
    EXPECT_EQ(dpixel[0].a, pixel[0]);
    EXPECT_EQ(dpixel[1].a, pixel[1]);
    // Against central differences.
    const double h = 1e-6;
    double plus[2], minus[2];
    const double p_plus[3] = {point[0] + h, point[1], point[2]};
    const double p_minus[3] = {point[0] - h, point[1], point[2]};
    ASSERT_TRUE(Project(c.model, c.params.data(), p_plus, plus));
    ASSERT_TRUE(Project(c.model, c.params.data(), p_minus, minus));
    EXPECT_NEAR(dpixel[0].d, (plus[0] - minus[0]) / (2 * h),
                1e-6 * std::abs(dpixel[0].d) + 1e-4);
    EXPECT_NEAR(dpixel[1].d, (plus[1] - minus[1]) / (2 * h),
                1e-6 * std::abs(dpixel[0].d) + 1e-4);

    // Unproject through Newton's iterations: d ray / d pixel_x.
    const Dual dpx[2] = {Dual(pixel[0], 1.0), Dual(pixel[1])};
    Dual dray[3];
    Unproject(c.model, dparams.data(), dpx, dray);
    EXPECT_NEAR(dray[0].a, point[0] / point[2], 1e-12);
    EXPECT_NEAR(dray[1].a, point[1] / point[2], 1e-12);
    const double hp = 1e-3;
    double rp[3], rm[3];
    const double px_plus[2] = {pixel[0] + hp, pixel[1]};
    const double px_minus[2] = {pixel[0] - hp, pixel[1]};
    Unproject(c.model, c.params.data(), px_plus, rp);
    Unproject(c.model, c.params.data(), px_minus, rm);
    EXPECT_NEAR(dray[0].d, (rp[0] - rm[0]) / (2 * hp), 1e-9);
    EXPECT_NEAR(dray[1].d, (rp[1] - rm[1]) / (2 * hp), 1e-9);
  }
}

}  // namespace
}  // namespace percept
