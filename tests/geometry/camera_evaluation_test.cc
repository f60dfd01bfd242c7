#include "percept/geometry/camera_evaluation.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

namespace percept::geometry {
namespace {

namespace fs = std::filesystem;

const std::string kSharedDatasets = PERCEPT_SHARED_DATASETS;

// ---------------------------------------------------------------------------
// Synthetic evaluation.

// Ten cameras on a circle of radius 10 in the z = 0 plane, looking at the
// origin.
std::vector<NamedPose> CircleOfCameras() {
  std::vector<NamedPose> poses;
  for (int i = 0; i < 10; ++i) {
    const double angle = 2.0 * M_PI * i / 10.0;
    const Eigen::Vector3d centre(10.0 * std::cos(angle), 10.0 * std::sin(angle),
                                 0.0);
    const Eigen::Vector3d z = -centre.normalized();  // optical axis
    const Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d world_from_cam;
    world_from_cam << x, y, z;
    const Eigen::Quaterniond cam_from_world(world_from_cam.transpose());
    NamedPose pose;
    pose.name = "img" + std::to_string(100 + i) + ".jpg";
    pose.cam_from_world = Rigid3(cam_from_world, -(cam_from_world * centre));
    poses.push_back(pose);
  }
  return poses;
}

Sim3 KnownSim3() {
  Sim3 s;
  s.scale = 3.7;
  s.rotation = Eigen::Quaterniond(
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, -2, 0.5).normalized()));
  s.translation = Eigen::Vector3d(4.0, -1.0, 12.0);
  return s;
}

TEST(EvaluateCamerasTest, RecoversTheAlignmentAndFlagsABadCamera) {
  const std::vector<NamedPose> gt = CircleOfCameras();
  const Sim3 gt_from_est = KnownSim3();
  const Sim3 est_from_gt = gt_from_est.Inverse();
  std::vector<NamedPose> est;
  for (const NamedPose& p : gt)
    est.push_back({p.name, est_from_gt.TransformPose(p.cam_from_world)});
  // Camera 3: 30 degrees off and far from where it should be.
  Rigid3& bad = est[3].cam_from_world;
  const Eigen::Vector3d bad_centre =
      bad.Center() + Eigen::Vector3d(1.0, 0.5, -0.7);
  bad.rotation = Eigen::Quaterniond(
                     Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitY())) *
                 bad.rotation;
  bad.translation = -(bad.rotation * bad_centre);
  // Camera 7 was not estimated; an extra estimated image has no ground truth.
  est.erase(est.begin() + 7);
  est.push_back({"extra.jpg", Rigid3()});

  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(est, gt, CameraEvaluationOptions());
  ASSERT_TRUE(eval.ok()) << eval.status().message();
  EXPECT_EQ(eval->num_ground_truth, 10u);
  EXPECT_EQ(eval->num_estimated, 10u);
  EXPECT_EQ(eval->num_matched, 9u);
  EXPECT_EQ(eval->num_inliers, 8u);
  // Automatic threshold: 5% of the median distance of the matched GT centres
  // to their centroid (camera 7 is not matched, so the centroid is off 0).
  {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    std::vector<double> distances;
    for (size_t i = 0; i < gt.size(); ++i) {
      if (i != 7) centroid += gt[i].cam_from_world.Center() / 9.0;
    }
    for (size_t i = 0; i < gt.size(); ++i) {
      if (i != 7)
        distances.push_back((gt[i].cam_from_world.Center() - centroid).norm());
    }
    std::sort(distances.begin(), distances.end());
    EXPECT_NEAR(eval->threshold, 0.05 * distances[4], 1e-12);
  }
  ASSERT_EQ(eval->missing, std::vector<std::string>{"img107.jpg"});

  EXPECT_NEAR(eval->gt_from_estimated.scale, gt_from_est.scale, 1e-9);
  EXPECT_LT(RotationAngleDeg(eval->gt_from_estimated.rotation *
                             gt_from_est.rotation.conjugate()),
            1e-7);
  EXPECT_LT(
      (eval->gt_from_estimated.translation - gt_from_est.translation).norm(),
      1e-8);

  ASSERT_EQ(eval->images.size(), 9u);
  for (const ImageEvaluation& image : eval->images) {
    if (image.name == "img103.jpg") {
      EXPECT_FALSE(image.inlier);
      EXPECT_NEAR(image.center_error,
                  gt_from_est.scale * Eigen::Vector3d(1.0, 0.5, -0.7).norm(),
                  1e-8);
      EXPECT_NEAR(image.rotation_error_deg, 30.0, 1e-6);
    } else {
      EXPECT_TRUE(image.inlier) << image.name;
      EXPECT_LT(image.center_error, 1e-9) << image.name;
      EXPECT_LT(image.rotation_error_deg, 1e-6) << image.name;
    }
  }
  EXPECT_EQ(eval->images[0].name, "img100.jpg");  // ground-truth order
  EXPECT_NEAR(eval->center_error.max,
              gt_from_est.scale * Eigen::Vector3d(1.0, 0.5, -0.7).norm(), 1e-8);
  EXPECT_NEAR(eval->rotation_error.max, 30.0, 1e-6);
  EXPECT_NEAR(eval->rotation_error.mean, 30.0 / 9.0, 1e-6);
  EXPECT_LT(eval->center_error.median, 1e-9);
  EXPECT_LT(eval->rotation_error.median, 1e-6);
  // Relative rotations: the 8 pairs with camera 3 (of 36) are 30 degrees off.
  EXPECT_NEAR(eval->relative_rotation_error.max, 30.0, 1e-6);
  EXPECT_NEAR(eval->relative_rotation_error.mean, 30.0 * 8.0 / 36.0, 1e-6);
  EXPECT_LT(eval->relative_rotation_error.median, 1e-6);
  // The chordal mean of one 30-degree and eight identity rotations is
  // atan(sin 30 / (8 + cos 30)) = 3.23 degrees from the identity.
  EXPECT_NEAR(eval->shared_rotation_deg,
              std::atan(0.5 / (8.0 + std::sqrt(3.0) / 2.0)) * 180.0 / M_PI, 1e-6);
}

// Every camera turned by the same 0.5 degrees about the world x axis (in the
// world frame, about its own centre), the centres exact: the centre alignment
// is exact, so every camera is 0.5 degrees off, all of it shared, and the
// relative rotations are exact.
TEST(EvaluateCamerasTest, SeparatesASharedRotationFromErrorsBetweenCameras) {
  const std::vector<NamedPose> gt = CircleOfCameras();
  const Eigen::Quaterniond shared(
      Eigen::AngleAxisd(0.5 * M_PI / 180.0, Eigen::Vector3d::UnitX()));
  std::vector<NamedPose> est;
  for (const NamedPose& p : gt) {
    const Eigen::Vector3d centre = p.cam_from_world.Center();
    const Eigen::Quaterniond r = p.cam_from_world.rotation * shared;
    est.push_back({p.name, Rigid3(r, -(r * centre))});
  }
  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(est, gt, CameraEvaluationOptions());
  ASSERT_TRUE(eval.ok()) << eval.status().message();
  EXPECT_LT(eval->center_error.max, 1e-9);
  EXPECT_NEAR(eval->rotation_error.median, 0.5, 1e-6);
  EXPECT_NEAR(eval->rotation_error.max, 0.5, 1e-6);
  EXPECT_NEAR(eval->shared_rotation_deg, 0.5, 1e-6);
  EXPECT_LT(eval->relative_rotation_error.max, 1e-6);
}

// The alignment's rotation sigma against Monte Carlo: eight cameras along a
// walk like Herz-Jesu's (16 m long, 0.8 m of sideways and 0.1 m of vertical
// spread), the estimated centres the true ones plus 3 mm of seeded noise,
// the orientations exact. The fitted alignment's rotation about the walk's
// axis then scatters as the sigma says; about the other axes far less.
TEST(EvaluateCamerasTest, AlignmentRotationSigmaMatchesTheScatterOfTheFit) {
  std::vector<NamedPose> gt;
  for (int i = 0; i < 8; ++i) {
    const double y = -14.0 + 16.0 * i / 7.0;
    const Eigen::Vector3d centre(0.9 * std::sin(0.9 * i), y, 0.12 * std::cos(1.7 * i));
    const Eigen::Quaterniond r(Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitZ()));
    gt.push_back({"img" + std::to_string(i) + ".jpg", Rigid3(r, -(r * centre))});
  }
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.003);
  const int trials = 300;
  double sum_sigma = 0, sum_about2 = 0, sum_other2 = 0;
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  for (int t = 0; t < trials; ++t) {
    std::vector<NamedPose> est;
    for (const NamedPose& p : gt) {
      const Eigen::Vector3d centre =
          p.cam_from_world.Center() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      est.push_back({p.name, Rigid3(p.cam_from_world.rotation, -(p.cam_from_world.rotation * centre))});
    }
    const StatusOr<CameraEvaluation> eval = EvaluateCameras(est, gt, CameraEvaluationOptions());
    ASSERT_TRUE(eval.ok()) << eval.status().message();
    ASSERT_EQ(eval->num_inliers, 8u);
    for (const ImageEvaluation& im : eval->images) EXPECT_NEAR(im.center_residual.norm(), im.center_error, 1e-12);
    axis = eval->alignment_rotation_sigma_axis;
    sum_sigma += eval->alignment_rotation_sigma_deg;
    const Eigen::AngleAxisd w(eval->gt_from_estimated.rotation);
    const Eigen::Vector3d v = w.angle() * w.axis() * 180.0 / M_PI;  // degrees, truth: 0
    const double about = v.dot(axis);
    sum_about2 += about * about;
    sum_other2 += (v - about * axis).squaredNorm() / 2;
  }
  // The weakest axis is the walk's.
  EXPECT_GT(std::abs(axis.y()), 0.99) << axis.transpose();
  const double predicted = sum_sigma / trials, scatter = std::sqrt(sum_about2 / trials);
  std::printf("alignment rotation sigma: predicted %.4f deg, Monte Carlo %.4f deg (other axes %.4f)\n",
              predicted, scatter, std::sqrt(sum_other2 / trials));
  EXPECT_NEAR(scatter / predicted, 1.0, 0.2);
  EXPECT_LT(std::sqrt(sum_other2 / trials), 0.3 * scatter);
}

TEST(EvaluateCamerasTest, ExplicitThresholdIsUsed) {
  const std::vector<NamedPose> gt = CircleOfCameras();
  CameraEvaluationOptions options;
  options.max_center_error = 0.123;
  const StatusOr<CameraEvaluation> eval = EvaluateCameras(gt, gt, options);
  ASSERT_TRUE(eval.ok()) << eval.status().message();
  EXPECT_EQ(eval->threshold, 0.123);
  EXPECT_EQ(eval->num_inliers, 10u);
  EXPECT_TRUE(eval->missing.empty());
  EXPECT_NEAR(eval->gt_from_estimated.scale, 1.0, 1e-12);

  options.max_center_error = -1.0;
  const StatusOr<CameraEvaluation> negative = EvaluateCameras(gt, gt, options);
  ASSERT_FALSE(negative.ok());
  EXPECT_EQ(negative.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(negative.status().message().find("max_center_error"),
            std::string::npos);
}

TEST(EvaluateCamerasTest, TooFewMatchesExplainsTheNames) {
  const std::vector<NamedPose> gt = CircleOfCameras();
  std::vector<NamedPose> est = gt;
  for (NamedPose& p : est)
    p.name = "images/" + p.name.substr(0, p.name.size() - 4) + ".png";
  est[0].name = gt[0].name;  // one match only
  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(est, gt, CameraEvaluationOptions());
  ASSERT_FALSE(eval.ok());
  EXPECT_EQ(eval.status().code(), StatusCode::kFailedPrecondition);
  const std::string& m = eval.status().message();
  EXPECT_NE(m.find("only 1 of 10 estimated"), std::string::npos) << m;
  EXPECT_NE(m.find("'images/img101.png'"), std::string::npos)
      << m;  // estimated example
  EXPECT_NE(m.find("'img101.jpg'"), std::string::npos)
      << m;  // ground-truth example
  EXPECT_NE(m.find("ignoring folders and extensions"), std::string::npos) << m;

  const StatusOr<CameraEvaluation> none =
      EvaluateCameras({}, gt, CameraEvaluationOptions());
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("only 0 of 0 estimated"),
            std::string::npos);
}

TEST(EvaluateCamerasTest, DuplicateNamesAreRejected) {
  std::vector<NamedPose> gt = CircleOfCameras();
  std::vector<NamedPose> est = gt;
  est[4].name = est[2].name;
  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(est, gt, CameraEvaluationOptions());
  ASSERT_FALSE(eval.ok());
  EXPECT_EQ(eval.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(eval.status().message().find("'img102.jpg'"), std::string::npos);
  EXPECT_NE(eval.status().message().find("estimated"), std::string::npos);
}

TEST(EvaluateCamerasTest, CollinearCentresCannotBeAligned) {
  std::vector<NamedPose> gt;
  for (int i = 0; i < 5; ++i) {
    gt.push_back(
        {"c" + std::to_string(i), Rigid3(Eigen::Quaterniond::Identity(),
                                         Eigen::Vector3d(-i, 0.0, 0.0))});
  }
  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(gt, gt, CameraEvaluationOptions());
  ASSERT_FALSE(eval.ok());
  EXPECT_EQ(eval.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(eval.status().message().find("aligning the 5 matched"),
            std::string::npos)
      << eval.status().message();
}

TEST(PosesFromReconstructionTest, NamesAndPosesInOrder) {
  Reconstruction rec;
  Image a;
  a.id = ImageId(7);
  a.name = "a.jpg";
  a.cam_from_world.translation = Eigen::Vector3d(1, 2, 3);
  Image b;
  b.id = ImageId(3);
  b.name = "b.jpg";
  b.cam_from_world.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  rec.images().Insert(a.id, a);
  rec.images().Insert(b.id, b);
  const std::vector<NamedPose> poses = PosesFromReconstruction(rec);
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_EQ(poses[0].name, "a.jpg");
  EXPECT_EQ(poses[0].cam_from_world.translation, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(poses[1].name, "b.jpg");
  EXPECT_EQ(poses[1].cam_from_world.rotation.coeffs(),
            b.cam_from_world.rotation.coeffs());
  EXPECT_TRUE(PosesFromReconstruction(Reconstruction()).empty());
}

// ---------------------------------------------------------------------------
// Real ground truth from the shared datasets.

TEST(ReadStrechaCamerasTest, HerzJesuP8CentresMatchTheReadme) {
  const std::string dir =
      kSharedDatasets + "/sfm/herz-jesus-p8/gt_dense_cameras";
  if (!fs::is_directory(dir))
    GTEST_SKIP() << "shared dataset not found: " << dir;
  const StatusOr<std::vector<NamedPose>> poses = ReadStrechaCameras(dir);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  ASSERT_EQ(poses->size(), 8u);
  // From the dataset README (metres, rounded to 1 mm).
  const double expected[8][3] = {
      {-6.720, -14.255, 0.280}, {-4.232, -12.865, 0.068},
      {-5.235, -10.183, 0.286}, {-5.673, -8.270, 0.354},
      {-4.581, -5.845, 0.298},  {-4.058, -2.773, 0.600},
      {-3.389, -0.132, 0.897},  {-1.354, 2.369, 0.870},
  };
  for (size_t i = 0; i < 8; ++i) {
    const NamedPose& pose = (*poses)[i];
    EXPECT_EQ(pose.name, "000" + std::to_string(i) + ".jpg");
    const Eigen::Vector3d centre = pose.cam_from_world.Center();
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(centre(k), expected[i][k], 1e-3)
          << pose.name << " axis " << k;
    }
  }
  // The file's R is camera-to-world: its third column (the optical axis in
  // world coordinates) for 0000.jpg is (0.98958, 0.0534769, -0.133684).
  const Eigen::Vector3d axis = (*poses)[0].cam_from_world.rotation.conjugate() *
                               Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(axis.x(), 0.98958, 1e-5);
  EXPECT_NEAR(axis.y(), 0.0534769, 1e-5);
  EXPECT_NEAR(axis.z(), -0.133684, 1e-5);
  // Consecutive centres 0000-0001 are 2.858 m apart.
  EXPECT_NEAR(((*poses)[0].cam_from_world.Center() -
               (*poses)[1].cam_from_world.Center())
                  .norm(),
              2.858, 1e-3);

  // Evaluating the ground truth against itself, scaled and moved: no error.
  std::vector<NamedPose> moved;
  for (const NamedPose& p : *poses)
    moved.push_back({p.name, KnownSim3().TransformPose(p.cam_from_world)});
  const StatusOr<CameraEvaluation> eval =
      EvaluateCameras(moved, *poses, CameraEvaluationOptions());
  ASSERT_TRUE(eval.ok()) << eval.status().message();
  EXPECT_EQ(eval->num_inliers, 8u);
  EXPECT_LT(eval->center_error.max, 1e-9);
  EXPECT_LT(eval->rotation_error.max, 1e-6);
}

TEST(ReadMiddleburyParTest, TempleSparseRing) {
  const std::string path =
      kSharedDatasets + "/sfm/middlebury-templesparsering/templeSR_par.txt";
  if (!fs::exists(path)) GTEST_SKIP() << "shared dataset not found: " << path;
  const StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  ASSERT_EQ(poses->size(), 16u);
  const Eigen::Vector3d box_min(-0.073568, 0.021728, -0.012445);
  const Eigen::Vector3d box_max(0.028855, 0.181892, 0.062736);
  const Eigen::Vector3d box_centre = 0.5 * (box_min + box_max);
  for (size_t i = 0; i < poses->size(); ++i) {
    const NamedPose& pose = (*poses)[i];
    char name[48];
    std::snprintf(name, sizeof(name), "templeSR%04zu.png", i + 1);
    EXPECT_EQ(pose.name, name);
    const double distance = (pose.cam_from_world.Center() - box_centre).norm();
    EXPECT_GE(distance, 0.558 - 5e-4) << pose.name;
    EXPECT_LE(distance, 0.574 + 5e-4) << pose.name;
    // World-to-camera convention: the object is in front of every camera.
    EXPECT_GT((pose.cam_from_world * box_centre).z(), 0.5) << pose.name;
  }
  // templeSR0001 and templeSR0011 are the same viewpoint.
  EXPECT_LT(((*poses)[0].cam_from_world.Center() -
             (*poses)[10].cam_from_world.Center())
                .norm(),
            1e-9);
  // The first camera's translation is taken as is.
  EXPECT_NEAR((*poses)[0].cam_from_world.translation.z(), 0.614604845959,
              1e-12);
}

// ---------------------------------------------------------------------------
// Bad input.

class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info =
        ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) /
           ("percept_geometry_" + std::string(info->name()) + "_" +
            std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string Write(const std::string& name, const std::string& content) {
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << content;
    return path.string();
  }
  fs::path dir_;
};

// The 9 lines of a valid .camera file (Herz-Jesu 0000).
std::vector<std::string> StrechaLines() {
  return {"2759.48 0 1520.69 ",
          "0 2764.16 1006.81 ",
          "0 0 1 ",
          "0 0 0",
          "-0.0552 0.132982 0.98958 ",
          "0.998433 0.0164966 0.0534769 ",
          "-0.00921322 0.990981 -0.133684 ",
          "-6.71999 -14.2551 0.279539 ",
          "3072 2048"};
}

std::string JoinLines(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& l : lines) out += l + "\n";
  return out;
}

using ReadStrechaCamerasBadInputTest = TempDirTest;

TEST_F(ReadStrechaCamerasBadInputTest, ValidFileAndCrlfParse) {
  Write("a.png.camera", JoinLines(StrechaLines()));
  std::string crlf;
  for (const std::string& l : StrechaLines()) crlf += l + "\r\n";
  Write("b.png.camera", crlf);
  Write("notes.txt", "not a camera");
  const StatusOr<std::vector<NamedPose>> poses =
      ReadStrechaCameras(dir_.string());
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  ASSERT_EQ(poses->size(), 2u);
  EXPECT_EQ((*poses)[0].name, "a.png");
  EXPECT_EQ((*poses)[1].name, "b.png");
  EXPECT_LT(((*poses)[0].cam_from_world.Center() -
             Eigen::Vector3d(-6.71999, -14.2551, 0.279539))
                .norm(),
            1e-9);
}

TEST_F(ReadStrechaCamerasBadInputTest, TruncatedFile) {
  std::vector<std::string> lines = StrechaLines();
  lines.resize(6);
  const std::string path = Write("0000.jpg.camera", JoinLines(lines));
  const StatusOr<std::vector<NamedPose>> poses =
      ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kParseError);
  const std::string& m = poses.status().message();
  EXPECT_NE(m.find(path + ":7:1:"), std::string::npos) << m;
  EXPECT_NE(m.find("end of file"), std::string::npos) << m;
  EXPECT_NE(m.find("expected 3 numbers for row 3 of R"), std::string::npos)
      << m;
}

TEST_F(ReadStrechaCamerasBadInputTest, NonNumericToken) {
  std::vector<std::string> lines = StrechaLines();
  lines[5] = "0.998433 abc 0.0534769";
  const std::string path = Write("0000.jpg.camera", JoinLines(lines));
  const StatusOr<std::vector<NamedPose>> poses =
      ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  const std::string& m = poses.status().message();
  EXPECT_NE(m.find(path + ":6:10:"), std::string::npos) << m;
  EXPECT_NE(m.find("expected a number for row 2 of R, found 'abc'"),
            std::string::npos)
      << m;
}

TEST_F(ReadStrechaCamerasBadInputTest, WrongNumberOfValues) {
  std::vector<std::string> lines = StrechaLines();
  lines[4] = "-0.0552 0.132982";
  const std::string path = Write("0000.jpg.camera", JoinLines(lines));
  StatusOr<std::vector<NamedPose>> poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  std::string m = poses.status().message();
  EXPECT_NE(m.find(path + ":5:17:"), std::string::npos) << m;
  EXPECT_NE(m.find("expected 3 numbers for row 1 of R, found 2"),
            std::string::npos)
      << m;

  lines = StrechaLines();
  lines[7] = "-6.71999 -14.2551 0.279539 1";
  Write("0000.jpg.camera", JoinLines(lines));
  poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(m.find(path + ":8:28:"), std::string::npos) << m;
  EXPECT_NE(m.find("camera centre"), std::string::npos) << m;

  lines = StrechaLines();
  lines.push_back("42");
  Write("0000.jpg.camera", JoinLines(lines));
  poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(m.find(path + ":10:1:"), std::string::npos) << m;
}

TEST_F(ReadStrechaCamerasBadInputTest, NonRotationMatrix) {
  std::vector<std::string> lines = StrechaLines();
  lines[4] = "-0.1104 0.265964 1.97916";  // row 1 of R doubled
  const std::string path = Write("0000.jpg.camera", JoinLines(lines));
  StatusOr<std::vector<NamedPose>> poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  std::string m = poses.status().message();
  EXPECT_NE(m.find(path + ":5:1:"), std::string::npos) << m;
  EXPECT_NE(m.find("not a rotation"), std::string::npos) << m;

  lines = StrechaLines();
  lines[4] = "0.0552 -0.132982 -0.98958";  // a reflection: det = -1
  Write("0000.jpg.camera", JoinLines(lines));
  poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(m.find("not a rotation"), std::string::npos) << m;
  EXPECT_NE(m.find("det(R) = -"), std::string::npos) << m;
}

TEST_F(ReadStrechaCamerasBadInputTest, ErrorNamesTheBadFileAmongGoodOnes) {
  Write("0000.jpg.camera", JoinLines(StrechaLines()));
  std::vector<std::string> lines = StrechaLines();
  lines[2] = "0 0 one";
  const std::string bad = Write("0001.jpg.camera", JoinLines(lines));
  const StatusOr<std::vector<NamedPose>> poses =
      ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  EXPECT_NE(poses.status().message().find(bad + ":3:5:"), std::string::npos)
      << poses.status().message();
}

TEST_F(ReadStrechaCamerasBadInputTest, EmptyAndMissingFolders) {
  StatusOr<std::vector<NamedPose>> poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kNotFound);
  EXPECT_NE(poses.status().message().find(dir_.string()), std::string::npos);
  EXPECT_NE(poses.status().message().find(".camera"), std::string::npos);

  Write("readme.txt", "no cameras here");
  poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kNotFound);

  const std::string missing = (dir_ / "nope").string();
  poses = ReadStrechaCameras(missing);
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kNotFound);
  EXPECT_NE(poses.status().message().find(missing), std::string::npos);

  const std::string empty_file = Write("0000.jpg.camera", "");
  poses = ReadStrechaCameras(dir_.string());
  ASSERT_FALSE(poses.ok());
  EXPECT_NE(poses.status().message().find(empty_file + ":1:1:"),
            std::string::npos)
      << poses.status().message();
}

// A valid par line: K of the temple, R = identity, t = (0.1, 0.2, 0.6).
std::string ParLine(const std::string& name) {
  return name +
         " 1520.4 0 302.32 0 1525.9 246.87 0 0 1 1 0 0 0 1 0 0 0 1 0.1 0.2 0.6";
}

using ReadMiddleburyParBadInputTest = TempDirTest;

TEST_F(ReadMiddleburyParBadInputTest, ValidFile) {
  const std::string path =
      Write("par.txt", "2\n" + ParLine("a.png") + "\n\n" + ParLine("b.png"));
  const StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_TRUE(poses.ok()) << poses.status().message();
  ASSERT_EQ(poses->size(), 2u);
  EXPECT_EQ((*poses)[1].name, "b.png");
  EXPECT_EQ((*poses)[1].cam_from_world.translation,
            Eigen::Vector3d(0.1, 0.2, 0.6));
}

TEST_F(ReadMiddleburyParBadInputTest, TruncatedFile) {
  const std::string path = Write(
      "par.txt", "3\n" + ParLine("a.png") + "\n" + ParLine("b.png") + "\n");
  StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kParseError);
  std::string m = poses.status().message();
  EXPECT_NE(m.find(path + ":4:1:"), std::string::npos) << m;
  EXPECT_NE(m.find("says 3 cameras, found 2"), std::string::npos) << m;

  // A line cut short.
  const std::string line = ParLine("a.png");
  const std::string cut = line.substr(0, line.rfind(' '));
  Write("par.txt", "1\n" + cut);
  poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(m.find(path + ":2:" + std::to_string(cut.size() + 1) + ":"),
            std::string::npos)
      << m;
  EXPECT_NE(m.find("found 20 numbers"), std::string::npos) << m;

  Write("par.txt", "");
  poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  EXPECT_NE(poses.status().message().find(path + ":1:1:"), std::string::npos);
}

TEST_F(ReadMiddleburyParBadInputTest, NonNumericToken) {
  std::string line = ParLine("a.png");
  const size_t pos = line.find(" 0.2 ");
  line.replace(pos + 1, 3, "x.y");
  const std::string path = Write("par.txt", "1\n" + line + "\n");
  StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  std::string m = poses.status().message();
  EXPECT_NE(m.find(path + ":2:" + std::to_string(pos + 2) + ":"),
            std::string::npos)
      << m;
  EXPECT_NE(m.find("expected a number for t2 of t, found 'x.y'"),
            std::string::npos)
      << m;

  Write("par.txt", "sixteen\n" + ParLine("a.png") + "\n");
  poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(m.find(path + ":1:1:"), std::string::npos) << m;
  EXPECT_NE(m.find("number of cameras"), std::string::npos) << m;
}

TEST_F(ReadMiddleburyParBadInputTest, WrongCount) {
  const std::string path = Write(
      "par.txt", "1\n" + ParLine("a.png") + "\n" + ParLine("b.png") + "\n");
  StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  std::string m = poses.status().message();
  EXPECT_NE(m.find(path + ":3:1:"), std::string::npos) << m;
  EXPECT_NE(m.find("says 1 cameras"), std::string::npos) << m;

  Write("par.txt", "1\n" + ParLine("a.png") + " 7\n");
  poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  m = poses.status().message();
  EXPECT_NE(
      m.find(path + ":2:" + std::to_string(ParLine("a.png").size() + 2) + ":"),
      std::string::npos)
      << m;
  EXPECT_NE(m.find("found 22 numbers"), std::string::npos) << m;
}

TEST_F(ReadMiddleburyParBadInputTest, NonRotationMatrix) {
  const std::string line =
      "a.png 1520.4 0 302.32 0 1525.9 246.87 0 0 1 1 0 0 0 1 0 0 0 -1 0.1 0.2 "
      "0.6";
  const std::string path = Write("par.txt", "1\n" + line + "\n");
  const StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  const std::string& m = poses.status().message();
  const size_t r11 =
      std::string("a.png 1520.4 0 302.32 0 1525.9 246.87 0 0 1 ").size() + 1;
  EXPECT_NE(m.find(path + ":2:" + std::to_string(r11) + ":"), std::string::npos)
      << m;
  EXPECT_NE(m.find("not a rotation"), std::string::npos) << m;
}

TEST_F(ReadMiddleburyParBadInputTest, MissingFile) {
  const std::string path = (dir_ / "missing_par.txt").string();
  const StatusOr<std::vector<NamedPose>> poses = ReadMiddleburyPar(path);
  ASSERT_FALSE(poses.ok());
  EXPECT_EQ(poses.status().code(), StatusCode::kNotFound);
  EXPECT_NE(poses.status().message().find(path), std::string::npos);
}

}  // namespace
}  // namespace percept::geometry
