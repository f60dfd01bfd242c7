// Tests for percept/core/reconstruction.h (statistics and Check on a small
// hand-built model) and percept/core/pose.h (Rigid3, Sim3, RotationAngleDeg).
#include "percept/core/reconstruction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "percept/core/pose.h"

namespace percept {
namespace {

bool Contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// Camera 1; images 1..4; points 1..3.
//   image 1: kp0 -> P1, kp1 -> P2, kp2 none, kp3 -> P3
//   image 2: kp0 -> P2, kp1 -> P1, kp2 none
//   image 3: kp0 none,  kp1 -> P1
//   image 4: no keypoints
// Tracks: P1 {(1,0), (2,1), (3,1)}, P2 {(1,1), (2,0)}, P3 {(1,3)}.
Reconstruction MakeModel() {
  Reconstruction r;
  Camera cam;
  cam.id = CameraId(1);
  cam.model = CameraModelId::kPinhole;
  cam.width = 100;
  cam.height = 80;
  cam.params = {100.0, 100.0, 50.0, 40.0};
  r.cameras().Insert(cam.id, cam);

  auto add_image = [&](uint32_t id, std::vector<int64_t> sees) {
    Image image;
    image.id = ImageId(id);
    image.camera_id = CameraId(1);
    image.name = "img" + std::to_string(id) + ".jpg";
    for (size_t k = 0; k < sees.size(); ++k) {
      Point2D p;
      p.xy = Eigen::Vector2d(10.0 * static_cast<double>(k), 5.0);
      if (sees[k] >= 0)
        p.point3D_id = Point3DId(static_cast<uint64_t>(sees[k]));
      image.points2D.push_back(p);
    }
    r.images().Insert(image.id, image);
  };
  add_image(1, {1, 2, -1, 3});
  add_image(2, {2, 1, -1});
  add_image(3, {-1, 1});
  add_image(4, {});

  auto add_point = [&](uint64_t id, double error,
                       std::vector<std::pair<uint32_t, uint32_t>> track) {
    Point3D p;
    p.id = Point3DId(id);
    p.xyz = Eigen::Vector3d(static_cast<double>(id), 0.0, 5.0);
    p.error = error;
    for (const auto& [image, kp] : track)
      p.track.push_back(TrackElement{ImageId(image), kp});
    r.points3D().Insert(p.id, p);
  };
  add_point(1, 0.5, {{1, 0}, {2, 1}, {3, 1}});
  add_point(2, 1.0, {{1, 1}, {2, 0}});
  add_point(3, -1.0, {{1, 3}});
  return r;
}

TEST(ReconstructionTest, HandBuiltModelIsConsistent) {
  const Reconstruction r = MakeModel();
  const Status s = r.Check();
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.cameras().size(), 1u);
  EXPECT_EQ(r.images().size(), 4u);
  EXPECT_EQ(r.points3D().size(), 3u);
}

TEST(ReconstructionTest, EmptyModel) {
  const Reconstruction r;
  EXPECT_TRUE(r.Check().ok());
  EXPECT_EQ(r.NumObservations(), 0u);
  EXPECT_EQ(r.MeanTrackLength(), 0.0);
  EXPECT_EQ(r.MeanObservationsPerImage(), 0.0);
  EXPECT_EQ(r.MeanReprojectionError(), 0.0);
  EXPECT_EQ(r.FindImageByName("x.jpg"), nullptr);
}

TEST(ReconstructionTest, Statistics) {
  const Reconstruction r = MakeModel();
  EXPECT_EQ(r.images().at(ImageId(1)).NumPoints3D(), 3u);
  EXPECT_EQ(r.images().at(ImageId(2)).NumPoints3D(), 2u);
  EXPECT_EQ(r.images().at(ImageId(3)).NumPoints3D(), 1u);
  EXPECT_EQ(r.images().at(ImageId(4)).NumPoints3D(), 0u);
  // 3 + 2 + 1 + 0 observations over 4 images.
  EXPECT_EQ(r.NumObservations(), 6u);
  EXPECT_DOUBLE_EQ(r.MeanObservationsPerImage(), 1.5);
  // Track lengths 3, 2, 1.
  EXPECT_DOUBLE_EQ(r.MeanTrackLength(), 2.0);
  // Errors 0.5 and 1.0; the unknown (-1) one is left out.
  EXPECT_DOUBLE_EQ(r.MeanReprojectionError(), 0.75);
}

TEST(ReconstructionTest, FindImageByName) {
  const Reconstruction r = MakeModel();
  const Image* image = r.FindImageByName("img3.jpg");
  ASSERT_NE(image, nullptr);
  EXPECT_EQ(image->id, ImageId(3));
  EXPECT_EQ(r.FindImageByName("img5.jpg"), nullptr);
  EXPECT_EQ(r.FindImageByName("img3"), nullptr);
}

TEST(ReconstructionTest, CheckCatchesMissingCamera) {
  Reconstruction r = MakeModel();
  r.images().Find(ImageId(2))->camera_id = CameraId(9);
  const Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "image 2")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "camera 9")) << s.message();

  Reconstruction no_cameras = MakeModel();
  no_cameras.cameras().Erase(CameraId(1));
  EXPECT_FALSE(no_cameras.Check().ok());
}

TEST(ReconstructionTest, CheckCatchesTrackElementNamingMissingImage) {
  Reconstruction r = MakeModel();
  r.points3D().Find(Point3DId(2))->track.push_back(TrackElement{ImageId(7), 0});
  const Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "point 2")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "(7, 0)")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "missing image")) << s.message();
}

TEST(ReconstructionTest, CheckCatchesErasedImageStillInTrack) {
  Reconstruction r = MakeModel();
  r.images().Erase(ImageId(3));  // P1 still has (3, 1)
  const Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "point 1")) << s.message();
}

TEST(ReconstructionTest, CheckCatchesOutOfRangeKeypointIndex) {
  Reconstruction r = MakeModel();
  // Image 3 has 2 keypoints; index 5 is past them.
  r.points3D().Find(Point3DId(1))->track[2].point2D_idx = 5;
  const Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "point 1")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "(3, 5)")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "2 keypoints")) << s.message();

  // Exactly one past the end is also out of range.
  Reconstruction edge = MakeModel();
  edge.points3D().Find(Point3DId(1))->track[2].point2D_idx = 2;
  EXPECT_FALSE(edge.Check().ok());
}

TEST(ReconstructionTest, CheckCatchesKeypointThatDoesNotPointBack) {
  // A keypoint that sees no point at all.
  Reconstruction r = MakeModel();
  r.points3D().Find(Point3DId(3))->track.push_back(TrackElement{ImageId(1), 2});
  Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "point 3")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "does not see")) << s.message();

  // A keypoint that sees another point.
  Reconstruction other = MakeModel();
  other.points3D().Find(Point3DId(2))->track[0] =
      TrackElement{ImageId(1), 0};  // sees P1
  s = other.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "point 2")) << s.message();
}

TEST(ReconstructionTest, CheckCatchesKeypointNamingMissingPoint) {
  Reconstruction r = MakeModel();
  r.images().Find(ImageId(3))->points2D[0].point3D_id = Point3DId(44);
  const Status s = r.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), "image 3")) << s.message();
  EXPECT_TRUE(Contains(s.message(), "point 44")) << s.message();
}

// ---------------------------------------------------------------------------
// Poses.

class PoseTest : public ::testing::Test {
 protected:
  Eigen::Quaterniond RandomRotation() {
    std::normal_distribution<double> n(0.0, 1.0);
    Eigen::Quaterniond q(n(rng_), n(rng_), n(rng_), n(rng_));
    return q.normalized();
  }
  Eigen::Vector3d RandomVector(double scale = 10.0) {
    std::uniform_real_distribution<double> u(-scale, scale);
    return Eigen::Vector3d(u(rng_), u(rng_), u(rng_));
  }
  Rigid3 RandomRigid() { return Rigid3(RandomRotation(), RandomVector()); }
  Sim3 RandomSim() {
    Sim3 s;
    s.scale = std::exp(std::uniform_real_distribution<double>(-2.0, 2.0)(rng_));
    s.rotation = RandomRotation();
    s.translation = RandomVector(100.0);
    return s;
  }

  std::mt19937 rng_{42};
};

constexpr double kTol = 1e-9;

// Same rotation (q and -q are the same rotation).
void ExpectSameRotation(const Eigen::Quaterniond& a,
                        const Eigen::Quaterniond& b) {
  EXPECT_LT((a.toRotationMatrix() - b.toRotationMatrix()).norm(), kTol);
}

TEST_F(PoseTest, Rigid3ActsAsRotationPlusTranslation) {
  for (int trial = 0; trial < 50; ++trial) {
    const Rigid3 t = RandomRigid();
    const Eigen::Vector3d x = RandomVector();
    const Eigen::Vector3d expected =
        t.rotation.toRotationMatrix() * x + t.translation;
    EXPECT_LT((t * x - expected).norm(), kTol);
    const Eigen::Matrix<double, 3, 4> m = t.Matrix();
    EXPECT_LT((m * x.homogeneous() - expected).norm(), kTol);
  }
  const Rigid3 identity;
  EXPECT_EQ(identity * Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 2, 3));
}

TEST_F(PoseTest, Rigid3Inverse) {
  for (int trial = 0; trial < 50; ++trial) {
    const Rigid3 t = RandomRigid();
    const Rigid3 inv = t.Inverse();
    const Eigen::Vector3d x = RandomVector();
    EXPECT_LT((inv * (t * x) - x).norm(), kTol);
    EXPECT_LT((t * (inv * x) - x).norm(), kTol);
    const Rigid3 id = t * inv;
    ExpectSameRotation(id.rotation, Eigen::Quaterniond::Identity());
    EXPECT_LT(id.translation.norm(), kTol);
    // Against the 4x4 matrix inverse.
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topRows<3>() = t.Matrix();
    Eigen::Matrix4d mi = Eigen::Matrix4d::Identity();
    mi.topRows<3>() = inv.Matrix();
    EXPECT_LT((mi - m.inverse()).norm(), 1e-8);
  }
}

TEST_F(PoseTest, Rigid3Center) {
  for (int trial = 0; trial < 50; ++trial) {
    const Rigid3 cam_from_world = RandomRigid();
    const Eigen::Vector3d c = cam_from_world.Center();
    // The centre maps to the camera's origin.
    EXPECT_LT((cam_from_world * c).norm(), kTol);
    // C = -R^T t.
    const Eigen::Matrix3d r = cam_from_world.rotation.toRotationMatrix();
    EXPECT_LT((c - (-r.transpose() * cam_from_world.translation)).norm(), kTol);
    EXPECT_LT((c - cam_from_world.Inverse().translation).norm(), kTol);
  }
  // A camera at world (1, 2, 3) looking along +z: t = -C.
  const Rigid3 p(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-1, -2, -3));
  EXPECT_LT((p.Center() - Eigen::Vector3d(1, 2, 3)).norm(), kTol);
}

TEST_F(PoseTest, Rigid3Composition) {
  for (int trial = 0; trial < 50; ++trial) {
    const Rigid3 a = RandomRigid();
    const Rigid3 b = RandomRigid();
    const Rigid3 c = RandomRigid();
    const Eigen::Vector3d x = RandomVector();
    EXPECT_LT(((a * b) * x - a * (b * x)).norm(), kTol);
    // Associativity and inverse of a product.
    const Eigen::Vector3d abc1 = ((a * b) * c) * x;
    const Eigen::Vector3d abc2 = (a * (b * c)) * x;
    EXPECT_LT((abc1 - abc2).norm(), kTol);
    EXPECT_LT(((a * b).Inverse() * x - b.Inverse() * (a.Inverse() * x)).norm(),
              kTol);
    // Matrix of a product is the product of matrices.
    Eigen::Matrix4d ma = Eigen::Matrix4d::Identity(),
                    mb = Eigen::Matrix4d::Identity();
    ma.topRows<3>() = a.Matrix();
    mb.topRows<3>() = b.Matrix();
    EXPECT_LT(((ma * mb).topRows<3>() - (a * b).Matrix()).norm(), 1e-8);
  }
}

TEST_F(PoseTest, Sim3ActionAndMatrix) {
  for (int trial = 0; trial < 50; ++trial) {
    const Sim3 s = RandomSim();
    const Eigen::Vector3d x = RandomVector();
    const Eigen::Vector3d expected =
        s.scale * (s.rotation.toRotationMatrix() * x) + s.translation;
    EXPECT_LT((s * x - expected).norm(), 1e-8);
    EXPECT_LT((s.Matrix() * x.homogeneous() - expected.homogeneous()).norm(),
              1e-8);
  }
  // Distances scale by s.
  Sim3 s;
  s.scale = 2.5;
  s.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  s.translation = Eigen::Vector3d(1, -1, 4);
  const Eigen::Vector3d a(1, 2, 3), b(-4, 0, 2);
  EXPECT_NEAR((s * a - s * b).norm(), 2.5 * (a - b).norm(), 1e-12);
}

TEST_F(PoseTest, Sim3Inverse) {
  for (int trial = 0; trial < 50; ++trial) {
    const Sim3 s = RandomSim();
    const Sim3 inv = s.Inverse();
    EXPECT_NEAR(inv.scale * s.scale, 1.0, 1e-12);
    const Eigen::Vector3d x = RandomVector(50.0);
    EXPECT_LT((inv * (s * x) - x).norm(), 1e-8);
    EXPECT_LT((s * (inv * x) - x).norm(), 1e-8);
    EXPECT_LT((inv.Matrix() - s.Matrix().inverse()).norm(), 1e-8);
  }
}

TEST_F(PoseTest, Sim3TransformPose) {
  for (int trial = 0; trial < 50; ++trial) {
    const Sim3 tgt_from_src = RandomSim();
    const Rigid3 cam_from_src = RandomRigid();
    const Rigid3 cam_from_tgt = tgt_from_src.TransformPose(cam_from_src);

    // The camera centre moves with the similarity.
    EXPECT_LT(
        (cam_from_tgt.Center() - tgt_from_src * cam_from_src.Center()).norm(),
        1e-7);
    // The orientation composes: R' = R_cam * R_sim^T.
    ExpectSameRotation(
        cam_from_tgt.rotation,
        cam_from_src.rotation * tgt_from_src.rotation.conjugate());
    EXPECT_NEAR(cam_from_tgt.rotation.norm(), 1.0, 1e-12);
    // A world point is seen in the same direction, at s times the distance.
    const Eigen::Vector3d x_src = RandomVector();
    const Eigen::Vector3d in_cam = cam_from_src * x_src;
    const Eigen::Vector3d in_cam_tgt = cam_from_tgt * (tgt_from_src * x_src);
    EXPECT_LT((in_cam_tgt - tgt_from_src.scale * in_cam).norm(), 1e-7);
  }
}

TEST_F(PoseTest, Sim3TransformPoseIdentity) {
  const Sim3 identity;
  const Rigid3 p = RandomRigid();
  const Rigid3 q = identity.TransformPose(p);
  ExpectSameRotation(q.rotation, p.rotation);
  EXPECT_LT((q.translation - p.translation).norm(), kTol);
}

TEST(RotationAngleTest, KnownAngles) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 2, -0.5).normalized();
  EXPECT_NEAR(RotationAngleDeg(Eigen::Quaterniond::Identity()), 0.0, 1e-6);
  for (double deg : {1.0, 30.0, 90.0, 135.0, 179.0, 180.0}) {
    const Eigen::Quaterniond q(Eigen::AngleAxisd(deg * M_PI / 180.0, axis));
    EXPECT_NEAR(RotationAngleDeg(q), deg, 1e-6) << deg;
    // -q is the same rotation.
    const Eigen::Quaterniond neg(-q.w(), -q.x(), -q.y(), -q.z());
    EXPECT_NEAR(RotationAngleDeg(neg), deg, 1e-6) << deg;
  }
  // 270 degrees one way is 90 the other way.
  EXPECT_NEAR(
      RotationAngleDeg(Eigen::Quaterniond(Eigen::AngleAxisd(1.5 * M_PI, axis))),
      90.0, 1e-6);
  // An unnormalised quaternion is normalised first.
  const Eigen::Quaterniond q60(
      Eigen::AngleAxisd(M_PI / 3.0, Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond scaled(3.0 * q60.w(), 3.0 * q60.x(), 3.0 * q60.y(),
                                  3.0 * q60.z());
  EXPECT_NEAR(RotationAngleDeg(scaled), 60.0, 1e-6);
}

TEST(RotationAngleTest, RelativeRotationBetweenRandomPoses) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> ang(0.0, M_PI);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d axis =
        Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const double a = ang(rng);
    const Eigen::Quaterniond base = Eigen::Quaterniond(Eigen::AngleAxisd(
        ang(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()));
    const Eigen::Quaterniond rotated =
        Eigen::Quaterniond(Eigen::AngleAxisd(a, axis)) * base;
    EXPECT_NEAR(RotationAngleDeg(rotated * base.conjugate()), a * 180.0 / M_PI,
                1e-6);
  }
}

}  // namespace
}  // namespace percept
