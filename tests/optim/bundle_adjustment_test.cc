#include "percept/optim/bundle_adjustment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "optim/synthetic_scene.h"

namespace percept::optim {
namespace {

using test::MakeScene;
using test::SceneOptions;
using test::SmallRotation;

// Perturbs the model away from the truth, keeping what the gauge holds
// (image 1's pose, image 2's translation) so that the truth is the unique
// optimum: every point by ~0.05, images 3.. by 0.02 rad and ~0.05, image 2's
// rotation by 0.02 rad, focal lengths by +3%, distortion by 20%.
void Perturb(Reconstruction* rec, uint64_t seed = 11) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 0.05);
  for (Point3D& p : rec->points3D())
    p.xyz += Eigen::Vector3d(n(rng), n(rng), n(rng));
  for (Image& im : rec->images()) {
    if (im.id.value() == 1) continue;
    im.cam_from_world.rotation =
        SmallRotation(rng, 0.02) * im.cam_from_world.rotation;
    if (im.id.value() >= 3)
      im.cam_from_world.translation += Eigen::Vector3d(n(rng), n(rng), n(rng));
  }
  for (Camera& cam : rec->cameras()) {
    const int num_focal = (cam.model == CameraModelId::kPinhole ||
                           cam.model == CameraModelId::kOpenCV)
                              ? 2
                              : 1;
    for (int k = 0; k < num_focal; ++k) cam.params[k] *= 1.03;
    for (size_t k = num_focal + 2; k < cam.params.size(); ++k)
      cam.params[k] *= 1.2;
  }
}

struct Errors {
  double point = 0;       // max |X - X_true|
  double rotation = 0;    // max angle, degrees
  double center = 0;      // max |C - C_true|
  double intrinsics = 0;  // max relative parameter error
};

Errors Compare(const Reconstruction& rec, const Reconstruction& truth) {
  Errors e;
  for (const Point3D& p : truth.points3D()) {
    e.point = std::max(e.point, (rec.points3D().at(p.id).xyz - p.xyz).norm());
  }
  for (const Image& im : truth.images()) {
    const Rigid3& pose = rec.images().at(im.id).cam_from_world;
    e.rotation = std::max(
        e.rotation, RotationAngleDeg(pose.rotation *
                                     im.cam_from_world.rotation.conjugate()));
    e.center =
        std::max(e.center, (pose.Center() - im.cam_from_world.Center()).norm());
  }
  for (const Camera& cam : truth.cameras()) {
    const auto& got = rec.cameras().at(cam.id).params;
    for (size_t k = 0; k < cam.params.size(); ++k) {
      e.intrinsics =
          std::max(e.intrinsics, std::abs(got[k] - cam.params[k]) /
                                     std::max(1e-3, std::abs(cam.params[k])));
    }
  }
  return e;
}

bool SameBits(const double* a, const double* b, size_t n) {
  return std::memcmp(a, b, n * sizeof(double)) == 0;
}
bool SamePose(const Rigid3& a, const Rigid3& b) {
  return SameBits(a.rotation.coeffs().data(), b.rotation.coeffs().data(), 4) &&
         SameBits(a.translation.data(), b.translation.data(), 3);
}

// Everything refined (the principal point too), tolerances tight enough to
// reach the truth of a noise-free scene to ~1e-9.
BundleAdjustmentOptions Exact() {
  BundleAdjustmentOptions o;
  o.refine_principal_point = true;
  o.function_tolerance = 1e-14;
  o.parameter_tolerance = 1e-14;
  o.gradient_tolerance = 1e-16;
  o.num_threads = 2;
  return o;
}

// ------------------------------------------------------------------ options

TEST(BundleAdjustmentOptionsTest, DefaultsAreValid) {
  EXPECT_TRUE(BundleAdjustmentOptions().Check().ok());
}

TEST(BundleAdjustmentOptionsTest, BadValuesAreRejectedNamingTheField) {
  struct Case {
    const char* field;
    void (*set)(BundleAdjustmentOptions*);
  };
  const Case cases[] = {
      {"loss_scale", [](BundleAdjustmentOptions* o) { o->loss_scale = 0; }},
      {"loss_scale", [](BundleAdjustmentOptions* o) { o->loss_scale = -2; }},
      {"loss_scale",
       [](BundleAdjustmentOptions* o) { o->loss_scale = std::nan(""); }},
      {"loss_scale",
       [](BundleAdjustmentOptions* o) { o->loss_scale = INFINITY; }},
      {"max_iterations",
       [](BundleAdjustmentOptions* o) { o->max_iterations = -1; }},
      {"function_tolerance",
       [](BundleAdjustmentOptions* o) { o->function_tolerance = -1e-6; }},
      {"gradient_tolerance",
       [](BundleAdjustmentOptions* o) {
         o->gradient_tolerance = std::nan("");
       }},
      {"parameter_tolerance",
       [](BundleAdjustmentOptions* o) { o->parameter_tolerance = -1; }},
      {"num_threads", [](BundleAdjustmentOptions* o) { o->num_threads = -3; }},
      {"loss",
       [](BundleAdjustmentOptions* o) { o->loss = static_cast<LossType>(42); }},
      {"solver",
       [](BundleAdjustmentOptions* o) {
         o->solver = static_cast<BundleAdjustmentOptions::Solver>(42);
       }},
  };
  for (const Case& c : cases) {
    BundleAdjustmentOptions o;
    c.set(&o);
    const Status s = o.Check();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << c.field;
    EXPECT_NE(s.message().find(c.field), std::string::npos) << s.message();
  }
  // BundleAdjust checks them too, before touching the model.
  Reconstruction rec = MakeScene({});
  BundleAdjustmentOptions o;
  o.loss_scale = -1;
  EXPECT_EQ(BundleAdjust(&rec, {}, o).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(BundleAdjustmentOptionsTest, NamesRoundTrip) {
  for (LossType l : {LossType::kTrivial, LossType::kSoftL1, LossType::kHuber,
                     LossType::kCauchy}) {
    EXPECT_EQ(LossTypeFromName(LossTypeName(l)), l);
  }
  using Solver = BundleAdjustmentOptions::Solver;
  for (Solver s : {Solver::kAuto, Solver::kDenseSchur, Solver::kSparseSchur,
                   Solver::kIterativeSchur}) {
    EXPECT_EQ(SolverOptionFromName(SolverOptionName(s)), s);
  }
  EXPECT_FALSE(LossTypeFromName("l2").has_value());
  EXPECT_FALSE(SolverOptionFromName("cholesky").has_value());
}

// ------------------------------------------------- convergence per model

class PerModelTest : public ::testing::TestWithParam<CameraModelId> {};

TEST_P(PerModelTest, NoiseFreePerturbedSceneConvergesToTheTruth) {
  SceneOptions so;
  so.model = GetParam();
  const Reconstruction truth = MakeScene(so);
  Reconstruction rec = truth;
  Perturb(&rec);
  const Errors before = Compare(rec, truth);
  ASSERT_GT(before.point, 0.1);
  ASSERT_GT(before.intrinsics, 0.02);

  auto r = BundleAdjust(&rec, {}, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->success) << r->termination;
  EXPECT_GT(r->initial_rms_px, 5.0);
  EXPECT_LT(r->final_cost, 1e-10);
  EXPECT_GT(r->initial_cost, 1e3);
  EXPECT_GT(r->iterations, 0);
  EXPECT_EQ(r->num_images, 8u);
  EXPECT_EQ(r->num_points, 150u);
  EXPECT_EQ(r->num_residuals, truth.NumObservations());
  EXPECT_EQ(r->num_skipped_behind, 0u);
  EXPECT_EQ(r->solver, "DENSE_SCHUR");
  EXPECT_EQ(r->num_threads, 2);

  // The gauge is held at the truth, so the truth is the unique optimum.
  // Measured on every model: RMS 3-4e-14 px, points and centres within
  // 3e-14, intrinsics within 1e-11 (relative).
  EXPECT_LT(r->final_rms_px, 1e-9);
  const Errors after = Compare(rec, truth);
  EXPECT_LT(after.point, 1e-9);
  EXPECT_LT(after.rotation, 1e-6);
  EXPECT_LT(after.center, 1e-9);
  EXPECT_LT(after.intrinsics, 1e-9);
  for (const Point3D& p : rec.points3D()) {
    EXPECT_GE(p.error, 0.0);
    EXPECT_LT(p.error, 1e-6);
  }
  for (const Image& im : rec.images())
    EXPECT_NEAR(im.cam_from_world.rotation.norm(), 1.0, 1e-15);

  // The default tolerances stop earlier (measured RMS 1e-10 to 8e-9 px).
  Reconstruction again = truth;
  Perturb(&again);
  BundleAdjustmentOptions defaults;
  defaults.refine_principal_point = true;
  auto d = BundleAdjust(&again, {}, defaults);
  ASSERT_TRUE(d.ok()) << d.status().message();
  EXPECT_LT(d->final_rms_px, 1e-6) << d->termination;
  EXPECT_LT(Compare(again, truth).point, 1e-5);
}

INSTANTIATE_TEST_SUITE_P(
    AllModels, PerModelTest,
    ::testing::Values(CameraModelId::kSimplePinhole, CameraModelId::kPinhole,
                      CameraModelId::kSimpleRadial, CameraModelId::kRadial,
                      CameraModelId::kOpenCV),
    [](const auto& info) {
      return std::string(GetCameraModelInfo(info.param).name);
    });

TEST(BundleAdjustTest, EverySolverConverges) {
  using Solver = BundleAdjustmentOptions::Solver;
  const std::pair<Solver, const char*> solvers[] = {
      {Solver::kDenseSchur, "DENSE_SCHUR"},
      {Solver::kSparseSchur, "SPARSE_SCHUR"},
      {Solver::kIterativeSchur, "ITERATIVE_SCHUR (SCHUR_JACOBI)"}};
  for (const auto& [solver, name] : solvers) {
    const Reconstruction truth = MakeScene({});
    Reconstruction rec = truth;
    Perturb(&rec);
    BundleAdjustmentOptions o = Exact();
    o.solver = solver;
    o.max_iterations = 200;
    auto r = BundleAdjust(&rec, {}, o);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_EQ(r->solver.rfind(name, 0), 0u) << r->solver;
    EXPECT_LT(r->final_rms_px, 1e-5) << name << ": " << r->termination;
    EXPECT_LT(Compare(rec, truth).point, 1e-5) << name;
  }
}

// ------------------------------------------------------ what stays fixed

TEST(BundleAdjustTest, GaugeHoldsFirstPoseAndOneTranslationOfTheSecond) {
  const Reconstruction truth = MakeScene({});
  Reconstruction rec = truth;
  Perturb(&rec);
  // Move image 2 entirely: the solution is then the truth up to a scaling
  // about camera 1, and exactly one coordinate of t2 may not move.
  rec.images().at(ImageId(2)).cam_from_world.translation +=
      Eigen::Vector3d(0.03, -0.02, 0.04);
  const Reconstruction start = rec;
  auto r = BundleAdjust(&rec, {}, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(r->final_rms_px, 1e-6);
  EXPECT_TRUE(SamePose(rec.images().at(ImageId(1)).cam_from_world,
                       start.images().at(ImageId(1)).cam_from_world));
  const Eigen::Vector3d t0 =
      start.images().at(ImageId(2)).cam_from_world.translation;
  const Eigen::Vector3d t1 =
      rec.images().at(ImageId(2)).cam_from_world.translation;
  int same = 0;
  for (int k = 0; k < 3; ++k)
    same += std::memcmp(&t0[k], &t1[k], sizeof(double)) == 0;
  EXPECT_EQ(same, 1);
  // Only the scale is off: distances between camera centres have one ratio.
  const auto centre = [](const Reconstruction& m, uint32_t id) {
    return m.images().at(ImageId(id)).cam_from_world.Center();
  };
  const double s = (centre(rec, 5) - centre(rec, 1)).norm() /
                   (centre(truth, 5) - centre(truth, 1)).norm();
  EXPECT_GT(std::abs(s - 1.0), 1e-4);  // the perturbation did change the scale
  for (uint32_t id = 2; id <= 8; ++id) {
    EXPECT_NEAR((centre(rec, id) - centre(rec, 1)).norm(),
                s * (centre(truth, id) - centre(truth, 1)).norm(), 1e-7);
  }
}

TEST(BundleAdjustTest, ConstantPosesCamerasAndPointsStayBitIdentical) {
  SceneOptions so;
  so.model = CameraModelId::kRadial;
  const Reconstruction truth = MakeScene(so);
  Reconstruction rec = truth;
  Perturb(&rec);
  rec.images().at(ImageId(1)).cam_from_world.translation.x() += 0.05;
  const Reconstruction start = rec;
  BundleAdjustmentConfig config;
  config.constant_poses = {ImageId(3), ImageId(6)};
  config.constant_cameras = {CameraId(2)};
  for (uint64_t id = 1; id <= 20; ++id)
    config.constant_points.push_back(Point3DId(id));
  auto r = BundleAdjust(&rec, config, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->success);
  for (const Image& im : rec.images()) {
    const bool constant = im.id == ImageId(3) || im.id == ImageId(6);
    EXPECT_EQ(
        SamePose(im.cam_from_world, start.images().at(im.id).cam_from_world),
        constant)
        << im.id;
  }
  EXPECT_TRUE(SameBits(rec.cameras().at(CameraId(2)).params.data(),
                       start.cameras().at(CameraId(2)).params.data(), 5));
  EXPECT_FALSE(SameBits(rec.cameras().at(CameraId(1)).params.data(),
                        start.cameras().at(CameraId(1)).params.data(), 5));
  for (const Point3D& p : rec.points3D()) {
    EXPECT_EQ(SameBits(p.xyz.data(), start.points3D().at(p.id).xyz.data(), 3),
              p.id.value() <= 20)
        << p.id;
  }
  // The perturbed constants keep the cost above zero, but it still drops.
  EXPECT_LT(r->final_cost, 0.1 * r->initial_cost);
}

TEST(BundleAdjustTest, RefineFlagsHoldTheirParameters) {
  SceneOptions so;
  so.model = CameraModelId::kOpenCV;
  const Reconstruction truth = MakeScene(so);
  struct Case {
    bool focal, pp, extra;
    std::vector<int> held;  // OPENCV: fx fy cx cy k1 k2 p1 p2
  };
  const Case cases[] = {{false, true, true, {0, 1}},
                        {true, false, true, {2, 3}},
                        {true, true, false, {4, 5, 6, 7}},
                        {false, false, false, {0, 1, 2, 3, 4, 5, 6, 7}}};
  for (const Case& c : cases) {
    Reconstruction rec = truth;
    Perturb(&rec);
    for (Camera& cam : rec.cameras())
      cam.params[2] += 1.5;  // the principal point too
    const Reconstruction start = rec;
    BundleAdjustmentOptions o = Exact();
    o.refine_focal_length = c.focal;
    o.refine_principal_point = c.pp;
    o.refine_extra_params = c.extra;
    auto r = BundleAdjust(&rec, {}, o);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_LT(r->final_cost, 0.5 * r->initial_cost);
    for (const Camera& cam : rec.cameras()) {
      const auto& before = start.cameras().at(cam.id).params;
      for (int k = 0; k < 8; ++k) {
        const bool held =
            std::find(c.held.begin(), c.held.end(), k) != c.held.end();
        EXPECT_EQ(std::memcmp(&cam.params[k], &before[k], sizeof(double)) == 0,
                  held)
            << "param " << k << " focal " << c.focal << " pp " << c.pp
            << " extra " << c.extra;
      }
    }
  }
}

TEST(BundleAdjustTest, WithoutExtrinsicsEveryPoseStays) {
  const Reconstruction truth = MakeScene({});
  Reconstruction rec = truth;
  for (Point3D& p : rec.points3D()) p.xyz.x() += 0.02;
  for (Camera& cam : rec.cameras()) cam.params[0] *= 1.01;
  BundleAdjustmentOptions o = Exact();
  o.refine_extrinsics = false;
  auto r = BundleAdjust(&rec, {}, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  for (const Image& im : rec.images()) {
    EXPECT_TRUE(
        SamePose(im.cam_from_world, truth.images().at(im.id).cam_from_world));
  }
  // The poses are the true ones, so points and focal lengths return to the
  // truth.
  EXPECT_LT(r->final_rms_px, 1e-6);
  EXPECT_LT(Compare(rec, truth).point, 1e-7);
}

TEST(BundleAdjustTest, AllPointsConstantRefinesPosesWithoutSchur) {
  const Reconstruction truth = MakeScene({});
  Reconstruction rec = truth;
  std::mt19937_64 rng(3);
  for (Image& im : rec.images()) {
    im.cam_from_world.rotation =
        SmallRotation(rng, 0.01) * im.cam_from_world.rotation;
    im.cam_from_world.translation += Eigen::Vector3d(0.02, -0.01, 0.03);
  }
  BundleAdjustmentConfig config;
  for (const Point3D& p : rec.points3D())
    config.constant_points.push_back(p.id);
  auto r = BundleAdjust(&rec, config, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->solver.rfind("SPARSE_NORMAL_CHOLESKY", 0), 0u) << r->solver;
  EXPECT_LT(r->final_rms_px, 1e-6);
  const Errors e = Compare(rec, truth);
  EXPECT_LT(e.rotation, 1e-6);
  EXPECT_LT(e.center, 1e-7);
  EXPECT_EQ(e.point, 0.0);
}

TEST(BundleAdjustTest, ImageSubsetLeavesOtherImagesAlone) {
  const Reconstruction truth = MakeScene({});
  Reconstruction rec = truth;
  Perturb(&rec);
  const Reconstruction start = rec;
  BundleAdjustmentConfig config;
  config.images = {ImageId(1), ImageId(2), ImageId(3), ImageId(4)};
  auto r = BundleAdjust(&rec, config, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->num_images, 4u);
  size_t obs = 0;
  for (uint32_t id = 1; id <= 4; ++id)
    obs += truth.images().at(ImageId(id)).NumPoints3D();
  EXPECT_EQ(r->num_residuals, obs);
  for (uint32_t id = 5; id <= 8; ++id) {
    EXPECT_TRUE(SamePose(rec.images().at(ImageId(id)).cam_from_world,
                         start.images().at(ImageId(id)).cam_from_world));
  }
  EXPECT_LT(r->final_rms_px, 1e-6);
  EXPECT_LT(MeanReprojectionErrorPx(rec, config.images), 1e-6);
  EXPECT_GT(MeanReprojectionErrorPx(rec, {ImageId(5)}), 1.0);
}

// ------------------------------------------------------------ noise, loss

TEST(BundleAdjustTest, NoisyObservationsEndAtTheNoiseLevel) {
  SceneOptions so;
  so.model = CameraModelId::kSimpleRadial;
  so.num_points = 300;
  const Reconstruction truth = MakeScene(so);
  Reconstruction rec = truth;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.5);
  for (Image& im : rec.images()) {
    for (Point2D& p2 : im.points2D)
      p2.xy += Eigen::Vector2d(noise(rng), noise(rng));
  }
  Reconstruction noisy_truth = rec;
  Perturb(&rec);
  BundleAdjustmentOptions defaults;
  defaults.num_threads = 2;
  auto r = BundleAdjust(&rec, {}, defaults);
  ASSERT_TRUE(r.ok()) << r.status().message();
  // sigma 0.5 px per coordinate: the RMS 2D error at the truth is ~0.71 px.
  // The fit absorbs ~950 of the 4800 residual degrees of freedom, so the
  // optimum's RMS is ~sqrt(3850 / 4800) = 0.90 of that (measured 0.897).
  const double at_truth = [&] {
    BundleAdjustmentOptions o = Exact();
    o.max_iterations = 0;
    return BundleAdjust(&noisy_truth, {}, o)->initial_rms_px;
  }();
  EXPECT_NEAR(at_truth, 0.5 * std::sqrt(2.0), 0.05);
  {
    // Zero iterations: an evaluation only, the model is untouched.
    const Reconstruction before = noisy_truth;
    BundleAdjustmentOptions o = Exact();
    o.max_iterations = 0;
    auto z = BundleAdjust(&noisy_truth, {}, o);
    ASSERT_TRUE(z.ok());
    EXPECT_EQ(z->iterations, 0);
    EXPECT_EQ(z->final_cost, z->initial_cost);
    EXPECT_TRUE(SameBits(noisy_truth.points3D().at(Point3DId(1)).xyz.data(),
                         before.points3D().at(Point3DId(1)).xyz.data(), 3));
  }
  EXPECT_LT(r->final_rms_px, at_truth)
      << r->termination << " " << r->iterations;
  EXPECT_GT(r->final_rms_px, 0.85 * at_truth)
      << r->termination << " " << r->iterations << " " << r->initial_rms_px;
  // Measured: points within 0.004 of the truth, up to the unfixable gauge.
  // Measured: points within 0.0105 of the truth (median 0.004), rotations
  // 0.074 deg, centres 0.013; the distortion of this narrow field of view is
  // weakly observable (k1 -0.077 for -0.05).
  const Errors e = Compare(rec, truth);
  EXPECT_LT(e.point, 0.03);
  EXPECT_LT(e.rotation, 0.3);
  EXPECT_LT(e.center, 0.05);
}

TEST(BundleAdjustTest, CauchyLossResistsOutliers) {
  const Reconstruction truth = MakeScene({});
  Reconstruction with_outliers = truth;
  size_t k = 0;
  for (Image& im : with_outliers.images()) {
    for (Point2D& p2 : im.points2D) {
      if (++k % 40 == 0)
        p2.xy += Eigen::Vector2d(25.0, -30.0);  // 2.5% gross outliers
    }
  }
  Perturb(&with_outliers);
  Reconstruction plain = with_outliers, robust = with_outliers;
  BundleAdjustmentOptions o = Exact();
  ASSERT_TRUE(BundleAdjust(&plain, {}, o).ok());
  o.loss = LossType::kCauchy;
  o.loss_scale = 1.0;
  auto r = BundleAdjust(&robust, {}, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const double plain_error = Compare(plain, truth).point;
  const double robust_error = Compare(robust, truth).point;
  EXPECT_GT(plain_error, 0.01);
  EXPECT_LT(robust_error, 0.1 * plain_error)
      << plain_error << " " << robust_error;
  // The robustified cost is below half the squared sum of the outliers.
  EXPECT_LT(r->final_cost,
            0.5 * r->final_rms_px * r->final_rms_px * r->num_residuals);
}

// --------------------------------------------------------- bad situations

TEST(BundleAdjustTest, PointBehindACameraIsLeftOutNotACrash) {
  Reconstruction rec = MakeScene({});
  // A point in front of image 2 and behind image 1, observed by both.
  const Rigid3 pose1 = rec.images().at(ImageId(1)).cam_from_world;
  Point3D p;
  p.id = Point3DId(1000);
  p.xyz = pose1.Center() -
          2.0 * (pose1.rotation.conjugate() * Eigen::Vector3d::UnitZ());
  for (uint32_t id : {1u, 2u}) {
    Image& im = rec.images().at(ImageId(id));
    Point2D p2;
    p2.xy = Eigen::Vector2d(320, 240);
    p2.point3D_id = p.id;
    p.track.push_back({im.id, static_cast<uint32_t>(im.points2D.size())});
    im.points2D.push_back(p2);
  }
  rec.points3D().Insert(p.id, p);
  auto r = BundleAdjust(&rec, {}, Exact());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->success);
  EXPECT_GE(r->num_skipped_behind, 1u);
  EXPECT_TRUE(std::isfinite(r->final_cost));
  EXPECT_TRUE(rec.points3D().at(p.id).xyz.allFinite());
}

TEST(BundleAdjustTest, BadInputGivesClearErrors) {
  const Reconstruction good = MakeScene({});
  BundleAdjustmentOptions o;
  EXPECT_EQ(BundleAdjust(nullptr, {}, o).status().code(),
            StatusCode::kInvalidArgument);

  Reconstruction rec = good;
  BundleAdjustmentConfig c;
  c.images = {ImageId(99)};
  auto r = BundleAdjust(&rec, c, o);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("image 99"), std::string::npos)
      << r.status().message();

  c = {};
  c.constant_cameras = {CameraId(7)};
  r = BundleAdjust(&rec, c, o);
  EXPECT_NE(r.status().message().find("camera 7"), std::string::npos)
      << r.status().message();
  c = {};
  c.constant_points = {Point3DId(123456)};
  r = BundleAdjust(&rec, c, o);
  EXPECT_NE(r.status().message().find("point 123456"), std::string::npos)
      << r.status().message();
  c = {};
  c.constant_poses = {ImageId(42)};
  r = BundleAdjust(&rec, c, o);
  EXPECT_NE(r.status().message().find("constant_poses names image 42"),
            std::string::npos);

  Reconstruction empty;
  r = BundleAdjust(&empty, {}, o);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("no observations"), std::string::npos);

  rec = good;
  rec.images().at(ImageId(2)).points2D[3].point3D_id = Point3DId(777777);
  r = BundleAdjust(&rec, {}, o);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find(
                "image 2 (image2.png) keypoint 3 sees point 777777"),
            std::string::npos)
      << r.status().message();

  rec = good;
  rec.points3D().at(Point3DId(5)).xyz.y() = std::nan("");
  r = BundleAdjust(&rec, {}, o);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("point 5"), std::string::npos)
      << r.status().message();

  rec = good;
  rec.cameras().at(CameraId(1)).params.pop_back();
  r = BundleAdjust(&rec, {}, o);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("camera 1"), std::string::npos)
      << r.status().message();

  rec = good;
  rec.images().at(ImageId(4)).camera_id = CameraId(9);
  r = BundleAdjust(&rec, {}, o);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("uses camera 9"), std::string::npos)
      << r.status().message();
}

TEST(BundleAdjustTest, CancelStopsWithCancelled) {
  Reconstruction rec = MakeScene({});
  Perturb(&rec);
  BundleAdjustmentOptions o;
  int polls = 0;
  o.cancelled = [&polls] { return ++polls >= 2; };
  auto r = BundleAdjust(&rec, {}, o);
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
  EXPECT_EQ(polls, 2);
}

TEST(ReprojectionErrorTest, MeanAndPointErrors) {
  Reconstruction rec = MakeScene({});
  EXPECT_LT(MeanReprojectionErrorPx(rec), 1e-9);
  // Move one observation of point 7 by a 3-4-5 triangle.
  Image& im = rec.images().at(ImageId(3));
  size_t k = 0;
  while (im.points2D[k].point3D_id != Point3DId(7)) ++k;
  im.points2D[k].xy += Eigen::Vector2d(3, 4);
  const size_t n = rec.NumObservations();
  EXPECT_NEAR(MeanReprojectionErrorPx(rec), 5.0 / n, 1e-9);
  EXPECT_NEAR(MeanReprojectionErrorPx(rec, {ImageId(3)}),
              5.0 / im.NumPoints3D(), 1e-9);
  EXPECT_LT(MeanReprojectionErrorPx(rec, {ImageId(4)}), 1e-9);
  UpdatePointErrors(&rec, {Point3DId(7), Point3DId(8)});
  const Point3D& p7 = rec.points3D().at(Point3DId(7));
  EXPECT_NEAR(p7.error, 5.0 / p7.track.size(), 1e-9);
  EXPECT_LT(rec.points3D().at(Point3DId(8)).error, 1e-9);
  EXPECT_EQ(rec.points3D().at(Point3DId(9)).error, -1.0);  // not asked for
  UpdatePointErrors(&rec);
  EXPECT_GE(rec.points3D().at(Point3DId(9)).error, 0.0);
}

}  // namespace
}  // namespace percept::optim
