// The incremental mapper on synthetic scenes with exact ground truth: points
// in a box seen by cameras on an arc, projected with known intrinsics and
// noise; the verified pairs are built from the true correspondences.
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "percept/geometry/camera_evaluation.h"
#include "percept/geometry/two_view.h"
#include "percept/sfm/mapper.h"
#include "percept/sfm/tracks.h"

namespace percept::sfm {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Scene {
  MapperInput input;
  std::vector<geometry::NamedPose> truth;
  std::vector<Eigen::Vector3d> points;
};

Camera MakeCamera(uint32_t id, const std::vector<double>& params,
                  CameraModelId model = CameraModelId::kPinhole) {
  Camera c;
  c.id = CameraId(id);
  c.model = model;
  c.width = 1600;
  c.height = 1200;
  c.params = params;
  return c;
}

// Cameras on an arc of `arc_deg` around the origin at distance 10, looking at
// it; points uniform in a 4 x 4 x 4 box. `first_id` offsets the image ids, so
// that two scenes can be mixed.
Scene MakeScene(int num_images, int num_points, double arc_deg, double noise_px,
                uint32_t seed, uint32_t first_id = 1, double focal_error = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-2, 2);
  std::normal_distribution<double> noise(0, noise_px);
  Scene s;
  const Camera truth_cam = MakeCamera(first_id, {1200, 1200, 800, 600});
  Camera given = truth_cam;
  given.params[0] *= focal_error;
  given.params[1] *= focal_error;
  s.input.cameras.push_back({given, focal_error == 1.0});
  for (int i = 0; i < num_points; ++i) s.points.emplace_back(u(rng), u(rng), u(rng));

  // per image: keypoint index of each point (or -1)
  std::vector<std::vector<int>> kp_of(static_cast<size_t>(num_images));
  for (int i = 0; i < num_images; ++i) {
    const double a = (arc_deg * kPi / 180.0) * (i / std::max(1.0, num_images - 1.0) - 0.5);
    const Eigen::Vector3d centre(10 * std::sin(a), 0.3 * std::cos(3.0 * a), -10 * std::cos(a));
    // Look at the origin: z axis towards it, y down.
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d R;
    R.row(0) = x;
    R.row(1) = y;
    R.row(2) = z;
    Rigid3 pose(Eigen::Quaterniond(R), -(R * centre));
    MapperImage im;
    im.id = ImageId(first_id + static_cast<uint32_t>(i));
    im.camera_id = truth_cam.id;
    im.name = "img" + std::to_string(first_id + i) + ".png";
    // Keypoints in a shuffled order, so that indices carry no information.
    std::vector<int> order(static_cast<size_t>(num_points));
    for (int k = 0; k < num_points; ++k) order[static_cast<size_t>(k)] = k;
    std::shuffle(order.begin(), order.end(), rng);
    kp_of[static_cast<size_t>(i)].assign(static_cast<size_t>(num_points), -1);
    for (int k : order) {
      const Eigen::Vector3d pc = pose * s.points[static_cast<size_t>(k)];
      Eigen::Vector2d px;
      if (!Project(truth_cam.model, truth_cam.params.data(), pc.data(), px.data())) continue;
      if (px.x() < 0 || px.y() < 0 || px.x() > 1600 || px.y() > 1200) continue;
      px += Eigen::Vector2d(noise(rng), noise(rng));
      kp_of[static_cast<size_t>(i)][static_cast<size_t>(k)] = static_cast<int>(im.keypoints.size());
      im.keypoints.push_back(px);
    }
    s.input.images.push_back(std::move(im));
    s.truth.push_back({s.input.images.back().name, pose});
  }
  for (int i = 0; i < num_images; ++i) {
    for (int j = i + 1; j < num_images; ++j) {
      MapperPair p;
      p.image1 = s.input.images[static_cast<size_t>(i)].id;
      p.image2 = s.input.images[static_cast<size_t>(j)].id;
      for (int k = 0; k < num_points; ++k) {
        const int a = kp_of[static_cast<size_t>(i)][static_cast<size_t>(k)];
        const int b = kp_of[static_cast<size_t>(j)][static_cast<size_t>(k)];
        if (a >= 0 && b >= 0) p.inliers.push_back({static_cast<uint32_t>(a), static_cast<uint32_t>(b)});
      }
      const Rigid3 rel = s.truth[static_cast<size_t>(j)].cam_from_world *
                         s.truth[static_cast<size_t>(i)].cam_from_world.Inverse();
      p.cam2_from_cam1 = Rigid3(rel.rotation, rel.translation.normalized());
      // F is a property of the images: the true intrinsics.
      Eigen::Matrix3d K;
      K << truth_cam.params[0], 0, truth_cam.params[2], 0, truth_cam.params[1],
          truth_cam.params[3], 0, 0, 1;
      Eigen::Matrix3d tx;
      const Eigen::Vector3d t = rel.translation;
      tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
      p.F = K.inverse().transpose() * tx * rel.rotation.toRotationMatrix() * K.inverse();
      p.config = focal_error == 1.0 ? geometry::TwoViewConfig::kCalibrated
                                    : geometry::TwoViewConfig::kUncalibrated;
      p.h_f_inlier_ratio = 0.1;
      // Angle at the scene centre, as a stand-in for the median over points.
      const Eigen::Vector3d c1 = s.truth[static_cast<size_t>(i)].cam_from_world.Center();
      const Eigen::Vector3d c2 = s.truth[static_cast<size_t>(j)].cam_from_world.Center();
      p.median_tri_angle_deg = std::acos(c1.normalized().dot(c2.normalized())) * 180 / kPi;
      if (p.inliers.size() >= 15) s.input.pairs.push_back(std::move(p));
    }
  }
  return s;
}

geometry::CameraEvaluation Evaluate(const Reconstruction& rec,
                                    const std::vector<geometry::NamedPose>& truth) {
  geometry::CameraEvaluationOptions eo;
  eo.max_center_error = 0.5;
  auto ev = geometry::EvaluateCameras(geometry::PosesFromReconstruction(rec), truth, eo);
  EXPECT_TRUE(ev.ok()) << ev.status().message();
  return ev.ok() ? *ev : geometry::CameraEvaluation{};
}

TEST(TracksTest, UnionFindJoinsChainsAndSplitsAtTheWeakestMatch) {
  // 3 images. Chain 0:0 - 1:0 - 2:0 is one track. 0:1 - 1:1 and 1:1 - 2:1
  // hold, and 2:1 - 0:2 would put two keypoints of image 0 (0:1 and 0:2)
  // in one track: pair (0, 2) has the fewest matches, so that match is the
  // one skipped.
  std::vector<PairCorrespondences> pairs = {
      {0, 2, {{0, 0}, {2, 1}}}, {0, 1, {{0, 0}, {1, 1}, {2, 2}}}, {1, 2, {{0, 0}, {1, 1}, {2, 2}}}};
  // Image 1 and 2 have 3 keypoints; 0:2 - 1:2 - 2:2 is the third track, so
  // 2:1 - 0:2 would also merge tracks 2 and 3 through image 0 and 2.
  const TrackSet t = BuildTracks({3, 3, 3}, pairs);
  ASSERT_EQ(t.tracks.size(), 3u);
  for (const auto& track : t.tracks) EXPECT_EQ(track.size(), 3u);
  EXPECT_EQ(t.skipped_matches, 1u);
  EXPECT_EQ(t.track_of[0][1], t.track_of[1][1]);
  EXPECT_EQ(t.track_of[0][1], t.track_of[2][1]);
  EXPECT_EQ(t.track_of[0][2], t.track_of[2][2]);
  EXPECT_NE(t.track_of[0][1], t.track_of[0][2]);
  // Every track has at most one keypoint per image.
  for (const auto& track : t.tracks) {
    for (size_t i = 1; i < track.size(); ++i) EXPECT_LT(track[i - 1].image, track[i].image);
  }
  // Out-of-range matches are ignored, not a crash.
  const TrackSet u = BuildTracks({1, 1}, {{0, 1, {{0, 0}, {5, 0}}}, {0, 7, {{0, 0}}}});
  EXPECT_EQ(u.tracks.size(), 1u);
}

TEST(MapperTest, RegistersEveryImageOfASyntheticSceneWithKnownIntrinsics) {
  const Scene s = MakeScene(8, 600, 60, 0.5, 1);
  MapperOptions o;
  o.num_threads = 1;
  auto r = RunMapper(s.input, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->models.size(), 1u);
  const Reconstruction& rec = r->models[0];
  EXPECT_EQ(rec.images().size(), 8u);
  EXPECT_TRUE(r->unregistered.empty());
  EXPECT_TRUE(rec.Check().ok());
  // Most points are triangulated and reproject within the noise.
  EXPECT_GT(rec.points3D().size(), 500u);
  EXPECT_LT(rec.MeanReprojectionError(), 1.0);
  const geometry::CameraEvaluation ev = Evaluate(rec, s.truth);
  // 0.5 px noise, f = 1200, 10 units away: centres within 1 cm of 10 m-ish.
  EXPECT_LT(ev.center_error.max, 0.02);
  EXPECT_LT(ev.rotation_error.max, 0.1);
  // Intrinsics were known: unchanged.
  EXPECT_EQ(rec.cameras().begin()->params, s.input.cameras[0].camera.params);
}

TEST(MapperTest, RecoversTheFocalLengthFromAWrongPrior) {
  const Scene s = MakeScene(8, 600, 60, 0.5, 2, 1, 1.15);
  MapperOptions o;
  o.num_threads = 1;
  auto r = RunMapper(s.input, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_GE(r->models.size(), 1u);
  const Reconstruction& rec = r->models[0];
  EXPECT_EQ(rec.images().size(), 8u);
  const double f = rec.cameras().begin()->params[0];
  EXPECT_NEAR(f, 1200.0, 12.0);  // 1% of the truth, from a 15% error
  const geometry::CameraEvaluation ev = Evaluate(rec, s.truth);
  EXPECT_LT(ev.center_error.median, 0.05);
  EXPECT_LT(ev.rotation_error.median, 0.2);
}

TEST(MapperTest, TwoUnrelatedScenesGiveTwoModelsAndAnIsolatedImageIsReported) {
  Scene a = MakeScene(5, 400, 40, 0.5, 3, 1);
  Scene b = MakeScene(4, 400, 40, 0.5, 4, 100);
  MapperInput in = a.input;
  in.cameras.push_back(b.input.cameras[0]);
  in.images.insert(in.images.end(), b.input.images.begin(), b.input.images.end());
  in.pairs.insert(in.pairs.end(), b.input.pairs.begin(), b.input.pairs.end());
  MapperImage lonely;
  lonely.id = ImageId(500);
  lonely.camera_id = CameraId(1);
  lonely.name = "lonely.png";
  lonely.keypoints = {{10, 10}, {20, 20}};
  in.images.push_back(lonely);
  MapperOptions o;
  o.num_threads = 1;
  auto r = RunMapper(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->models.size(), 2u);
  EXPECT_EQ(r->models[0].images().size(), 5u);
  EXPECT_EQ(r->models[1].images().size(), 4u);
  // No image of one scene leaks into the other model.
  for (const Image& im : r->models[1].images()) EXPECT_GE(im.id.value(), 100u);
  ASSERT_EQ(r->unregistered.size(), 1u);
  EXPECT_EQ(r->unregistered[0].name, "lonely.png");
  EXPECT_EQ(r->unregistered[0].reason, "no verified pair");
  // With multiple_models off, only the first model is built.
  o.multiple_models = false;
  auto r1 = RunMapper(in, o);
  ASSERT_TRUE(r1.ok());
  EXPECT_EQ(r1->models.size(), 1u);
  EXPECT_EQ(r1->unregistered.size(), 5u);
}

TEST(MapperTest, NoUsablePairGivesNoModelAndEveryImageHasAReason) {
  Scene s = MakeScene(4, 300, 40, 0.5, 5);
  for (MapperPair& p : s.input.pairs) p.h_f_inlier_ratio = 0.95;  // all planar-looking
  MapperOptions o;
  auto r = RunMapper(s.input, o);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->models.empty());
  ASSERT_EQ(r->unregistered.size(), 4u);
  for (const auto& u : r->unregistered) EXPECT_FALSE(u.reason.empty());
}

TEST(MapperTest, BadInputIsAnErrorNotACrash) {
  Scene s = MakeScene(3, 200, 30, 0.5, 6);
  MapperInput dup = s.input;
  dup.images.push_back(dup.images[0]);
  EXPECT_FALSE(RunMapper(dup, {}).ok());
  MapperInput bad_pair = s.input;
  bad_pair.pairs[0].inliers.push_back({100000, 0});
  auto r = RunMapper(bad_pair, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("beyond the keypoints"), std::string::npos);
  MapperOptions o;
  o.max_reproj_error_px = -1;
  EXPECT_FALSE(RunMapper(s.input, o).ok());
}

}  // namespace
}  // namespace percept::sfm
