// Unit tests of module recognition3d on synthetic shapes with exact truth:
// keypoints, descriptor invariance (the issue: SHOT and FPFH of a cloud and
// of its rigidly transformed copy agree to 1e-4), matching, and recognition
// of two posed copies of a model in a synthetic scene.
#include <algorithm>
#include <array>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "test_util.h"

#include "percept/cloud/io.h"
#include "percept/cloud/normals.h"
#include "percept/cloud/registration.h"
#include "percept/recognition3d/descriptors.h"
#include "percept/recognition3d/keypoints.h"
#include "percept/recognition3d/model_io.h"
#include "percept/cloud/kdtree.h"
#include "percept/recognition3d/recognizer.h"
#include "percept/recognition3d/synthetic.h"

namespace percept::recognition3d {
namespace {

// Appends an axis-aligned box [lo, hi] with outward (counter-clockwise) faces.
void AddBox(cloud::Mesh* mesh, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const int base = static_cast<int>(mesh->vertices.cols());
  mesh->vertices.conservativeResize(3, base + 8);
  for (int i = 0; i < 8; ++i) {
    mesh->vertices.col(base + i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()),
        (i & 4 ? hi.z() : lo.z());
  }
  const int faces[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                            {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  const int t0 = static_cast<int>(mesh->triangles.cols());
  mesh->triangles.conservativeResize(3, t0 + 12);
  for (int f = 0; f < 12; ++f) {
    mesh->triangles.col(t0 + f) << base + faces[f][0], base + faces[f][1], base + faces[f][2];
  }
}

// An asymmetric object about 0.2 m across: a slab, a tower on one corner,
// a bar along one side (no symmetry maps it onto itself).
cloud::Mesh ObjectMesh() {
  cloud::Mesh mesh;
  mesh.vertices.resize(3, 0);
  mesh.triangles.resize(3, 0);
  AddBox(&mesh, {0, 0, 0}, {0.16, 0.10, 0.03});
  AddBox(&mesh, {0.0, 0.0, 0.03}, {0.05, 0.04, 0.12});
  AddBox(&mesh, {0.09, 0.07, 0.03}, {0.16, 0.10, 0.06});
  return mesh;
}

Eigen::Matrix4d Pose(double rx, double ry, double rz, const Eigen::Vector3d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  m.topRightCorner<3, 1>() = t;
  return m;
}

PointSet Transformed(const PointSet& in, const Eigen::Matrix4d& m) {
  PointSet out = in;
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = m.topRightCorner<3, 1>();
  for (Eigen::Index i = 0; i < in.positions.cols(); ++i) {
    out.positions.col(i) = r * in.positions.col(i) + t;
    if (in.HasNormals()) out.normals.col(i) = (r.cast<float>() * in.normals.col(i)).normalized();
  }
  return out;
}

TEST(Keypoints, UniformKeepsOnePointPerOccupiedCell) {
  const PointSet points = cloud::SampleMesh(ObjectMesh(), 20000, 3);
  KeypointOptions o;
  o.radius = 0.01;
  auto kp = DetectKeypoints(points, o);
  ASSERT_TRUE(kp.ok()) << kp.status().ToString();
  // Count the occupied cells independently.
  std::vector<std::array<int64_t, 3>> cells;
  for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
    const Eigen::Vector3d c = (points.positions.col(i) / 0.01).array().floor();
    cells.push_back({static_cast<int64_t>(c.x()), static_cast<int64_t>(c.y()),
                     static_cast<int64_t>(c.z())});
  }
  std::sort(cells.begin(), cells.end());
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  EXPECT_EQ(kp->size(), cells.size());
}

TEST(Keypoints, IssAvoidsFaceInteriors) {
  // A box surface: inside a face the scatter is flat and isotropic in the
  // plane (l2 / l1 near 1), which ISS rejects; salient points lie at the
  // edges and corners.
  cloud::Mesh mesh;
  mesh.vertices.resize(3, 0);
  mesh.triangles.resize(3, 0);
  const Eigen::Vector3d size(0.2, 0.12, 0.08);
  AddBox(&mesh, {0, 0, 0}, size);
  const PointSet points = cloud::SampleMesh(mesh, 30000, 4);
  KeypointOptions o;
  o.method = KeypointMethod::kIss;
  o.radius = 0.02;
  o.gamma21 = 0.8;
  o.gamma32 = 0.8;
  auto kp = DetectKeypoints(points, o);
  ASSERT_TRUE(kp.ok()) << kp.status().ToString();
  ASSERT_GE(kp->size(), 8u);
  for (int k : *kp) {
    const Eigen::Vector3d p = points.positions.col(k);
    // Distances to the six face planes; the smallest is the point's own
    // face, the second smallest its distance to the nearest edge.
    std::vector<double> d;
    for (int a = 0; a < 3; ++a) {
      d.push_back(std::abs(p(a)));
      d.push_back(std::abs(size(a) - p(a)));
    }
    std::sort(d.begin(), d.end());
    EXPECT_LT(d[1], o.radius) << "keypoint " << k << " at " << p.transpose();
  }
}

// LSP on a flat sheet with three Gaussian bumps (exact normals): keypoints
// only where the surface bends, and one at each bump's top (a cap, the
// largest shape index around). Then Harris 3D.
TEST(Keypoints, LspAndHarrisFindTheBumpsAndNotThePlane) {
  const Eigen::Vector2d bumps[3] = {{-0.1, -0.08}, {0.09, -0.05}, {0.0, 0.1}};
  const double height = 0.03, sigma = 0.02;
  auto z = [&](double x, double y, Eigen::Vector2d* grad) {
    double v = 0;
    *grad = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& b : bumps) {
      const Eigen::Vector2d d(x - b.x(), y - b.y());
      const double g = height * std::exp(-d.squaredNorm() / (2 * sigma * sigma));
      v += g;
      *grad += -g * d / (sigma * sigma);
    }
    return v;
  };
  PointSet sheet;
  const int side = 160;  // 2.5 mm spacing over 0.4 m
  sheet.positions.resize(3, side * side);
  sheet.normals.resize(3, side * side);
  for (int i = 0; i < side; ++i) {
    for (int j = 0; j < side; ++j) {
      const double x = -0.2 + 0.4 * i / (side - 1), y = -0.2 + 0.4 * j / (side - 1);
      Eigen::Vector2d grad;
      const double h = z(x, y, &grad);
      sheet.positions.col(i * side + j) << x, y, h;
      sheet.normals.col(i * side + j) = Eigen::Vector3d(-grad.x(), -grad.y(), 1).normalized().cast<float>();
    }
  }
  KeypointOptions ko;
  ko.method = KeypointMethod::kLsp;
  ko.radius = 0.02;
  auto kp = DetectKeypoints(sheet, ko);
  ASSERT_TRUE(kp.ok()) << kp.status().ToString();
  ASSERT_FALSE(kp->empty());
  std::vector<double> nearest_top(3, 1e9);
  for (int k : *kp) {
    const Eigen::Vector2d p = sheet.positions.col(k).head<2>();
    double closest = 1e9;
    for (int b = 0; b < 3; ++b) {
      closest = std::min(closest, (p - bumps[b]).norm());
      nearest_top[b] = std::min(nearest_top[b], (p - bumps[b]).norm());
    }
    // Within 3 sigma of a bump: beyond, the sheet is flat (curvedness ~ 0).
    EXPECT_LT(closest, 3 * sigma) << "a keypoint on the flat sheet at " << p.transpose();
  }
  for (int b = 0; b < 3; ++b) EXPECT_LT(nearest_top[b], 0.005) << "bump " << b;
  // Without normals it is refused.
  PointSet bare = sheet;
  bare.normals.resize(3, 0);
  EXPECT_FALSE(DetectKeypoints(bare, ko).ok());

  // Harris 3D on the same sheet: where the normals turn in two directions,
  // which is on the bumps, never on the flat sheet.
  ko.method = KeypointMethod::kHarris;
  auto harris = DetectKeypoints(sheet, ko);
  ASSERT_TRUE(harris.ok()) << harris.status().ToString();
  EXPECT_FALSE(harris->empty());
  for (int k : *harris) {
    const Eigen::Vector2d p = sheet.positions.col(k).head<2>();
    double closest = 1e9;
    for (const Eigen::Vector2d& b : bumps) closest = std::min(closest, (p - b).norm());
    EXPECT_LT(closest, 3 * sigma) << "a Harris keypoint on the flat sheet at " << p.transpose();
  }
  EXPECT_FALSE(DetectKeypoints(bare, ko).ok());
}

TEST(Keypoints, RepeatabilityOfUniformSamplingUnderAShift) {
  const PointSet model = cloud::SampleMesh(ObjectMesh(), 20000, 5);
  KeypointOptions o;
  o.radius = 0.01;
  auto kp = DetectKeypoints(model, o);
  ASSERT_TRUE(kp.ok());
  // The same cloud: every keypoint is repeated.
  const Repeatability same =
      KeypointRepeatability(model, *kp, model, *kp, Eigen::Matrix4d::Identity(), 1e-9);
  EXPECT_EQ(same.visible, kp->size());
  EXPECT_EQ(same.repeated, kp->size());
  EXPECT_DOUBLE_EQ(same.rate, 1.0);
  // No scene keypoints: none repeated.
  const Repeatability none =
      KeypointRepeatability(model, *kp, model, {}, Eigen::Matrix4d::Identity(), 1e-3);
  EXPECT_EQ(none.repeated, 0u);
}

// Uniform-sampling keypoints of `points` in cells of `radius` (empty, with
// the failure reported, when detection fails).
std::vector<int> UniformKeypoints(const PointSet& points, double radius) {
  KeypointOptions ko;
  ko.radius = radius;
  auto kp = DetectKeypoints(points, ko);
  EXPECT_TRUE(kp.ok()) << kp.status().ToString();
  return kp.ok() ? *kp : std::vector<int>{};
}

class Invariance : public ::testing::TestWithParam<DescriptorType> {};

// Points on an ellipsoid (semi-axes 0.1, 0.07, 0.05 m) with exact normals:
// a curved surface. (On the flat faces of ObjectMesh every neighbour pair
// has the same angle features, exactly on FPFH's bin edges, where float
// rounding of the motion moves whole bins.)
PointSet Ellipsoid(size_t n, uint64_t seed) {
  const Eigen::Vector3d axes(0.1, 0.07, 0.05);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  PointSet out;
  out.positions.resize(3, static_cast<Eigen::Index>(n));
  out.normals.resize(3, static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < static_cast<Eigen::Index>(n); ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3d p = u.cwiseProduct(axes);
    out.positions.col(i) = p;
    out.normals.col(i) = p.cwiseQuotient(axes.cwiseProduct(axes)).normalized().cast<float>();
  }
  return out;
}

TEST_P(Invariance, DescriptorsOfARigidCopyAgree) {
  PointSet points = Ellipsoid(20000, 6);
  const std::vector<int> kp = UniformKeypoints(points, 0.02);
  ASSERT_FALSE(kp.empty());
  const Eigen::Matrix4d m = Pose(0.7, -0.4, 2.1, {0.3, -1.2, 0.8});
  const PointSet moved = Transformed(points, m);
  DescriptorOptions o;
  o.type = GetParam();
  // PFH is quadratic in the neighbours (80 s at 4 cm here): a smaller radius.
  o.radius = GetParam() == DescriptorType::kPfh ? 0.015 : 0.04;
  auto a = ComputeDescriptors(points, kp, o);
  auto b = ComputeDescriptors(moved, kp, o);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  ASSERT_EQ(a->values.rows(), DescriptorSize(o));
  size_t compared = 0;
  double worst = 0;
  for (size_t k = 0; k < kp.size(); ++k) {
    ASSERT_EQ(a->valid[k], b->valid[k]) << k;
    if (!a->valid[k]) continue;
    ++compared;
    // Relative to the descriptor's scale (FPFH bins sum to 300, SHOT and
    // spin images have unit norm).
    const double scale = std::max(1.0f, a->values.col(static_cast<Eigen::Index>(k)).cwiseAbs().maxCoeff());
    worst = std::max(worst, (a->values.col(static_cast<Eigen::Index>(k)) -
                             b->values.col(static_cast<Eigen::Index>(k)))
                                    .cwiseAbs()
                                    .maxCoeff() /
                                scale);
  }
  EXPECT_GT(compared, kp.size() / 2);
  std::printf("%s: %zu descriptors, largest difference %.3g\n", DescriptorTypeName(GetParam()),
              compared, worst);
  EXPECT_LT(worst, 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Types, Invariance,
                         ::testing::Values(DescriptorType::kShot, DescriptorType::kFpfh,
                                           DescriptorType::kSpin, DescriptorType::kPfh,
                                           DescriptorType::kShapeContext),
                         [](const auto& info) { return std::string(DescriptorTypeName(info.param)); });

// Our SHOT is the descriptor of PCL's SHOTEstimation: on a curved surface
// and on a noisy scan of a box object (corners, edges, flat faces), the
// frames and histograms agree within float rounding.
TEST(Descriptors, OurShotIsPclsShot) {
  PointSet noisy = cloud::SampleMesh(ObjectMesh(), 20000, 8);
  {
    std::mt19937_64 rng(9);
    std::normal_distribution<double> g(0, 0.0005);
    for (Eigen::Index i = 0; i < noisy.positions.cols(); ++i) {
      noisy.positions.col(i) += Eigen::Vector3d(g(rng), g(rng), g(rng));
    }
    cloud::NormalOptions no;
    no.k = 10;
    ASSERT_TRUE(cloud::EstimateNormals(&noisy, no).ok());
  }
  for (const PointSet& points : {Ellipsoid(20000, 6), noisy}) {
    const std::vector<int> kp = UniformKeypoints(points, 0.01);
    ASSERT_FALSE(kp.empty());
    DescriptorOptions o;
    o.radius = 0.03;
    auto ours = ComputeDescriptors(points, kp, o);
    o.pcl_shot = true;
    auto pcl = ComputeDescriptors(points, kp, o);
    ASSERT_TRUE(ours.ok() && pcl.ok());
    size_t compared = 0, differ = 0;
    double worst_frame = 0, worst_bin = 0;
    for (size_t k = 0; k < kp.size(); ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      EXPECT_EQ(ours->valid[k], pcl->valid[k]) << k;
      if (!ours->valid[k] || !pcl->valid[k]) continue;
      ++compared;
      const double frame = (ours->frames.col(c) - pcl->frames.col(c)).cwiseAbs().maxCoeff();
      // A frame whose axis sign is a near tie may flip in the last bit of
      // the data: counted, and allowed for 1% of the keypoints.
      if (frame > 1e-3) {
        ++differ;
        continue;
      }
      worst_frame = std::max(worst_frame, frame);
      worst_bin = std::max(
          worst_bin, static_cast<double>((ours->values.col(c) - pcl->values.col(c)).cwiseAbs().maxCoeff()));
    }
    std::printf("SHOT ours vs PCL: %zu keypoints compared, %zu frames differ, largest frame "
                "difference %.3g, largest bin difference %.3g\n",
                compared, differ, worst_frame, worst_bin);
    EXPECT_GT(compared, kp.size() * 9 / 10);
    EXPECT_LE(differ, compared / 100);
    EXPECT_LT(worst_frame, 1e-4);
    EXPECT_LT(worst_bin, 1e-4);
  }
}

TEST(Descriptors, MatchingACopyFindsItself) {
  const PointSet points = cloud::SampleMesh(ObjectMesh(), 15000, 7);
  const std::vector<int> kp = UniformKeypoints(points, 0.02);
  ASSERT_FALSE(kp.empty());
  DescriptorOptions o;
  o.radius = 0.04;
  auto d = ComputeDescriptors(points, kp, o);
  ASSERT_TRUE(d.ok());
  auto matches = MatchDescriptors(*d, *d, MatchOptions{});
  ASSERT_TRUE(matches.ok());
  ASSERT_EQ(matches->size(), d->NumValid());
  for (const DescriptorMatch& m : *matches) {
    EXPECT_EQ(m.model, m.scene);
    EXPECT_FLOAT_EQ(m.distance, 0.0f);
  }
}

TEST(Descriptors, BadInputIsAnError) {
  PointSet points = cloud::SampleMesh(ObjectMesh(), 1000, 8);
  DescriptorOptions o;
  EXPECT_FALSE(ComputeDescriptors(points, {5000}, o).ok());  // index out of range
  points.normals.resize(3, 0);
  auto no_normals = ComputeDescriptors(points, {0}, o);
  ASSERT_FALSE(no_normals.ok());
  EXPECT_NE(no_normals.status().message().find("normals"), std::string::npos);
  o.radius = -1;
  EXPECT_FALSE(o.Check().ok());
  EXPECT_FALSE(DescriptorTypeFromName("sift").ok());
}

TEST(Recognize, FindsARigidCopyOfTheModel) {
  // The model's own surface (another sampling), moved rigidly: the whole
  // chain -- keypoints, SHOT, grouping, RANSAC, ICP, verification -- must
  // give back the motion. (Scenes with clutter and occlusion are the data
  // tests': real Kinect and range-scan scenes.)
  const cloud::Mesh mesh = ObjectMesh();
  auto model = BuildModel("object", cloud::SampleMesh(mesh, 40000, 9), ModelOptions{});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const Eigen::Matrix4d truth = Pose(-1.9, 0.1, 0.4, {-0.12, 0.05, 0.75});
  PointSet scene = Transformed(cloud::SampleMesh(mesh, 40000, 21), truth);
  scene.normals.resize(3, 0);  // a scan has no normals
  RecognitionOptions ro;
  ro.viewpoint.reset();  // seen from all sides
  auto result = Recognize(scene, {*model}, ro);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->detections.size(), 1u);
  const Detection& d = result->detections[0];
  const double rot = cloud::RotationErrorDeg(d.pose, truth);
  const double centre = CentreError(d.pose, truth, model->centroid);
  std::printf("rigid copy: %.4f deg, %.6f m, score %.3f\n", rot, centre, d.score);
  // Two samplings of one surface at voxel D / 100: well under a voxel.
  EXPECT_LT(rot, 0.5);
  EXPECT_LT(centre, model->options.voxel / 2);
}

// Views of the ellipsoid: 42 cameras at 3 diameters. The ellipsoid is
// convex, so a view samples the side that faces its camera: every point of
// it faces the camera, and every facing point has a view point within two
// pixels (no holes).
TEST(Views, EachViewSeesTheSideFacingItsCamera) {
  const PointSet points = Ellipsoid(20000, 3);
  auto views = RenderViews(points, Eigen::Vector3d::Zero(), 0.2, ViewOptions());
  ASSERT_TRUE(views.ok()) << views.status().ToString();
  ASSERT_EQ(views->size(), 42u);
  ViewOptions coarse;
  coarse.subdivisions = 0;
  EXPECT_EQ(RenderViews(points, Eigen::Vector3d::Zero(), 0.2, coarse)->size(), 12u);
  for (const ModelView& v : *views) {
    EXPECT_NEAR(v.camera.norm(), 0.6, 1e-9);
    // The centroid lies on the optical axis, in front of the camera.
    const Eigen::Vector4d c = v.cam_from_model * Eigen::Vector4d(0, 0, 0, 1);
    EXPECT_NEAR(c.x(), 0, 1e-9);
    EXPECT_NEAR(c.y(), 0, 1e-9);
    EXPECT_NEAR(c.z(), 0.6, 1e-9);
    for (int i : v.visible) {
      const Eigen::Vector3d p = points.positions.col(i);
      EXPECT_GT(points.normals.col(i).cast<double>().dot(v.camera - p), 0) << i;
    }
    const PointSet seen = ViewCloud(points, v);
    const cloud::KdTree tree(seen.positions);
    const double pixel = ViewOptions().pixel * 0.2;  // at the centroid's depth
    size_t facing = 0, covered = 0;
    for (Eigen::Index i = 0; i < points.positions.cols(); ++i) {
      const Eigen::Vector3d p = points.positions.col(i);
      const Eigen::Vector3d n = points.normals.col(i).cast<double>();
      // Facing, and not at a grazing angle (there a pixel spans more surface).
      if (n.dot((v.camera - p).normalized()) < 0.3) continue;
      ++facing;
      double d2 = 0;
      covered += tree.Nearest(p, 4 * pixel * pixel, &d2) >= 0;
    }
    EXPECT_GE(covered, facing * 99 / 100);
  }
  ViewOptions bad;
  bad.distance = 0.5;  // inside the model
  EXPECT_FALSE(RenderViews(points, Eigen::Vector3d::Zero(), 0.2, bad).ok());
}

// Two balls, one behind the other from some cameras: no view holds a point
// whose line of sight to the camera passes through the other ball.
TEST(Views, HiddenPointsAreNotVisible) {
  std::mt19937_64 rng(8);
  std::normal_distribution<double> g(0, 1);
  const Eigen::Vector3d centres[2] = {{0, 0, 0.05}, {0, 0, -0.05}};
  const double radius = 0.03;
  PointSet balls;
  balls.positions.resize(3, 20000);
  balls.normals.resize(3, 20000);
  for (Eigen::Index i = 0; i < 20000; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    balls.positions.col(i) = centres[i % 2] + radius * u;
    balls.normals.col(i) = u.cast<float>();
  }
  auto views = RenderViews(balls, Eigen::Vector3d::Zero(), 0.16, ViewOptions());
  ASSERT_TRUE(views.ok()) << views.status().ToString();
  size_t hidden_checked = 0;
  for (const ModelView& v : *views) {
    for (int i : v.visible) {
      const Eigen::Vector3d p = balls.positions.col(i);
      const Eigen::Vector3d other = centres[1 - i % 2];
      // Distance from the other ball's centre to the segment p -> camera.
      const Eigen::Vector3d d = v.camera - p;
      const double t = std::clamp((other - p).dot(d) / d.squaredNorm(), 0.0, 1.0);
      EXPECT_GT((p + t * d - other).norm(), 0.98 * radius) << "point " << i << " seen through a ball";
      ++hidden_checked;
    }
  }
  EXPECT_GT(hidden_checked, 0u);
}

// VFH of a cloud and of its rigid copy, the viewpoint moved with it, agree;
// a different viewpoint gives another histogram.
TEST(GlobalDescriptors, VfhOfARigidCopyAgreesAndDependsOnTheView) {
  const PointSet points = Ellipsoid(5000, 4);
  const Eigen::Matrix4d m = Pose(0.7, -0.4, 2.1, {0.3, -1.2, 0.8});
  const Eigen::Vector3d viewpoint(0.0, 0.0, 0.6);
  auto a = ComputeGlobalDescriptor(points, GlobalDescriptorType::kVfh, viewpoint);
  const Eigen::Vector3d moved_viewpoint = m.topLeftCorner<3, 3>() * viewpoint + m.topRightCorner<3, 1>();
  auto b = ComputeGlobalDescriptor(Transformed(points, m), GlobalDescriptorType::kVfh, moved_viewpoint);
  auto other = ComputeGlobalDescriptor(points, GlobalDescriptorType::kVfh, Eigen::Vector3d(0.6, 0, 0));
  ASSERT_TRUE(a.ok() && b.ok() && other.ok()) << a.status().ToString();
  ASSERT_EQ(a->size(), 308);
  const double scale = a->cwiseAbs().maxCoeff();
  EXPECT_LT((*a - *b).cwiseAbs().maxCoeff() / scale, 1e-4);
  EXPECT_GT((*a - *other).lpNorm<1>(), 0.01 * a->lpNorm<1>());
  PointSet few = points;
  few.positions.conservativeResize(3, 5);
  few.normals.conservativeResize(3, 5);
  EXPECT_FALSE(ComputeGlobalDescriptor(few, GlobalDescriptorType::kVfh, viewpoint).ok());
  EXPECT_FALSE(GlobalDescriptorTypeFromName("gasd").ok());
}

// CVFH: one descriptor per smooth region, each with its region's centroid
// and normal. The box object's flat faces give several regions. A rigid copy
// of a curved cloud (on flat faces every point pair has the same angle
// features, exactly on VFH's bin edges, where float rounding of the motion
// moves whole bins), seen from the moved viewpoint, gets the same
// descriptors, with centroids and normals moved with it.
TEST(GlobalDescriptors, CvfhDescribesEachSmoothRegionAndMovesWithTheCloud) {
  const PointSet points = cloud::SampleMesh(ObjectMesh(), 6000, 12);
  const Eigen::Vector3d viewpoint(0.3, 0.2, 0.6);
  auto regions = ComputeGlobalDescriptors(points, GlobalDescriptorType::kCvfh, viewpoint, 0.004);
  ASSERT_TRUE(regions.ok()) << regions.status().ToString();
  ASSERT_EQ(regions->values.rows(), 308);
  std::printf("CVFH of the box object: %ld regions\n", static_cast<long>(regions->values.cols()));
  EXPECT_GE(regions->values.cols(), 6);

  const PointSet curved = Ellipsoid(6000, 4);
  const Eigen::Matrix4d m = Pose(0.7, -0.4, 2.1, {0.3, -1.2, 0.8});
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = m.topRightCorner<3, 1>();
  auto a = ComputeGlobalDescriptors(curved, GlobalDescriptorType::kCvfh, viewpoint, 0.004);
  auto b = ComputeGlobalDescriptors(Transformed(curved, m), GlobalDescriptorType::kCvfh,
                                    r * viewpoint + t, 0.004);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString();
  ASSERT_EQ(a->values.cols(), b->values.cols());
  // Float rounding moves a point or two across a region's border (the
  // regions grow over recomputed normals, against an angle threshold):
  // measured 0.45% of the histogram mass and 0.055 mm at the centroid; a
  // viewpoint handled wrongly gave 13% and flipped normals.
  for (Eigen::Index c = 0; c < a->values.cols(); ++c) {
    EXPECT_LT((a->values.col(c) - b->values.col(c)).lpNorm<1>(), 1e-2 * a->values.col(c).lpNorm<1>()) << c;
    EXPECT_LT((r * a->centroids.col(c).cast<double>() + t - b->centroids.col(c).cast<double>()).norm(), 2e-4);
    EXPECT_GT((r * a->normals.col(c).cast<double>()).dot(b->normals.col(c).cast<double>()), 0.999);
  }
  // One descriptor, as before, for VFH; CVFH is not a single descriptor.
  auto vfh = ComputeGlobalDescriptors(points, GlobalDescriptorType::kVfh, viewpoint, 0.004);
  ASSERT_TRUE(vfh.ok());
  EXPECT_EQ(vfh->values.cols(), 1);
  EXPECT_FALSE(ComputeGlobalDescriptor(points, GlobalDescriptorType::kCvfh, viewpoint).ok());
  EXPECT_FALSE(ComputeGlobalDescriptors(points, GlobalDescriptorType::kCvfh, viewpoint, 0).ok());
}

// ESF: the same cloud gives the same histogram (a seeded sampler, unlike
// PCL's); a rigid, scaled copy stays close (the voxel grid moves with the
// cloud only approximately) and much closer than another shape.
TEST(GlobalDescriptors, EsfIsRepeatableAndNearlyInvariant) {
  const PointSet points = Ellipsoid(5000, 4);
  auto a = ComputeGlobalDescriptor(points, GlobalDescriptorType::kEsf, Eigen::Vector3d::Zero());
  auto again = ComputeGlobalDescriptor(points, GlobalDescriptorType::kEsf, Eigen::Vector3d::Zero());
  ASSERT_TRUE(a.ok() && again.ok()) << a.status().ToString();
  ASSERT_EQ(a->size(), 640);
  EXPECT_EQ((*a - *again).cwiseAbs().maxCoeff(), 0.0f);
  // Ten histograms of 64 bins: D2 (3 per triple) sums to 3, A3 to 3 (less
  // the corners of the few triples that pick a point twice), D3 to 1.
  EXPECT_NEAR(a->segment(0, 3 * 64).sum(), 3.0, 1e-3);
  EXPECT_NEAR(a->segment(4 * 64, 3 * 64).sum(), 3.0, 0.01);
  EXPECT_NEAR(a->segment(7 * 64, 3 * 64).sum(), 1.0, 1e-3);
  PointSet moved = Transformed(points, Pose(0.7, -0.4, 2.1, {0.3, -1.2, 0.8}));
  moved.positions *= 2.5;
  auto b = ComputeGlobalDescriptor(moved, GlobalDescriptorType::kEsf, Eigen::Vector3d::Zero());
  const PointSet box = cloud::SampleMesh(ObjectMesh(), 5000, 3);
  auto other = ComputeGlobalDescriptor(box, GlobalDescriptorType::kEsf, Eigen::Vector3d::Zero());
  ASSERT_TRUE(b.ok() && other.ok());
  const double same = (*a - *b).lpNorm<1>(), different = (*a - *other).lpNorm<1>();
  std::printf("ESF L1: rigid scaled copy %.3f, another shape %.3f\n", same, different);
  EXPECT_LT(same, 0.3 * different);
}

// The global strategy on a clean scene: the object standing on a table,
// seen from the origin (one side only, as a sensor sees it).
TEST(Recognize, GlobalStrategyFindsTheObjectOnATable) {
  const cloud::Mesh mesh = ObjectMesh();
  auto model = BuildModel("object", cloud::SampleMesh(mesh, 40000, 9), ModelOptions{});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  ASSERT_TRUE(BuildModelViews(&*model, ViewOptions(), GlobalDescriptorType::kVfh).ok());
  SyntheticSceneOptions so;
  so.min_objects = so.max_objects = 1;
  so.occlusion = 0;
  so.noise = 0.002;
  so.seed = 5;
  auto scene = MakeSyntheticScene({cloud::SampleMesh(mesh, 300000, 2)}, {model->diameter}, so);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  RecognitionOptions ro;
  ro.strategy = RecognitionOptions::Strategy::kGlobal;
  auto result = Recognize(scene->cloud, {*model}, ro);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_GE(result->scene_clusters, 1u);
  ASSERT_EQ(result->detections.size(), 1u);
  const Detection& d = result->detections[0];
  const Eigen::Matrix4d truth = scene->objects[0].pose;
  std::printf("global on a table: %.3f deg, %.5f m, view %d\n", cloud::RotationErrorDeg(d.pose, truth),
              CentreError(d.pose, truth, model->centroid), d.view);
  EXPECT_TRUE(IsCorrectPose(d.pose, truth, model->diameter, model->centroid, 2.0, 0.02));
  EXPECT_GE(d.view, 0);
  // Without a viewpoint the global strategy is refused.
  ro.viewpoint.reset();
  EXPECT_FALSE(Recognize(scene->cloud, {*model}, ro).ok());
}

TEST(Recognize, BadInput) {
  const PointSet model_points = cloud::SampleMesh(ObjectMesh(), 20000, 12);
  auto model = BuildModel("object", model_points, ModelOptions{});
  ASSERT_TRUE(model.ok());
  // An empty scene.
  auto empty = Recognize(PointSet{}, {*model}, RecognitionOptions{});
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("empty"), std::string::npos);
  // No models.
  EXPECT_FALSE(Recognize(model_points, {}, RecognitionOptions{}).ok());
  // A model with too few points for its descriptor radius.
  PointSet sparse = cloud::SampleMesh(ObjectMesh(), 30, 13);
  ModelOptions tiny;
  tiny.descriptor_radius = 0.005;
  auto bad = BuildModel("sparse", sparse, tiny);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("descriptor radius"), std::string::npos)
      << bad.status().ToString();
  // A scene in millimetres for a model in metres: a warning.
  PointSet mm = model_points;
  mm.positions *= 1000.0;
  auto warned = Recognize(mm, {*model}, RecognitionOptions{});
  ASSERT_TRUE(warned.ok()) << warned.status().ToString();
  ASSERT_FALSE(warned->warnings.empty());
  EXPECT_NE(warned->warnings[0].find("units"), std::string::npos);
  // Hough grouping needs SHOT's frames.
  ModelOptions fpfh;
  fpfh.descriptor = DescriptorType::kFpfh;
  auto fpfh_model = BuildModel("object", model_points, fpfh);
  ASSERT_TRUE(fpfh_model.ok());
  RecognitionOptions hough;
  hough.grouping = RecognitionOptions::Grouping::kHough;
  auto refused = Recognize(model_points, {*fpfh_model}, hough);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("SHOT"), std::string::npos);
}

// Hough voting finds a rigid copy as geometric consistency does.
TEST(Recognize, HoughGroupingFindsARigidCopy) {
  const cloud::Mesh mesh = ObjectMesh();
  auto model = BuildModel("object", cloud::SampleMesh(mesh, 40000, 9), ModelOptions{});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const Eigen::Matrix4d truth = Pose(-1.9, 0.1, 0.4, {-0.12, 0.05, 0.75});
  PointSet scene = Transformed(cloud::SampleMesh(mesh, 40000, 21), truth);
  scene.normals.resize(3, 0);
  RecognitionOptions ro;
  ro.viewpoint.reset();
  ro.grouping = RecognitionOptions::Grouping::kHough;
  auto result = Recognize(scene, {*model}, ro);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->detections.size(), 1u);
  const Detection& d = result->detections[0];
  EXPECT_LT(cloud::RotationErrorDeg(d.pose, truth), 0.5);
  EXPECT_LT(CentreError(d.pose, truth, model->centroid), model->options.voxel / 2);
}

TEST(ModelLibrary, RoundTripsAndRefusesOtherVersionsAndParameters) {
  test::TempDir dir("r3dlib");
  auto model = BuildModel("object", Ellipsoid(8000, 14), ModelOptions{});
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const std::string path = dir.Sub("lib.r3d");
  ASSERT_TRUE(WriteModelLibrary(path, {*model, *model}).ok());
  EXPECT_TRUE(IsModelLibrary(path));
  auto back = ReadModelLibrary(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 2u);
  const Model& m = (*back)[1];
  EXPECT_EQ(m.name, "object");
  EXPECT_EQ(m.keypoints, model->keypoints);
  EXPECT_EQ(m.surface.positions, model->surface.positions);
  EXPECT_EQ(m.surface.normals, model->surface.normals);
  EXPECT_EQ(m.descriptors.values, model->descriptors.values);
  EXPECT_EQ(m.descriptors.frames, model->descriptors.frames);
  EXPECT_EQ(m.descriptors.valid, model->descriptors.valid);
  EXPECT_EQ(m.options.descriptor_radius, model->options.descriptor_radius);
  EXPECT_EQ(m.diameter, model->diameter);
  EXPECT_EQ(m.centroid, model->centroid);
  // Asked for what it was built with (0 = whatever it was built with): OK;
  // another descriptor or radius: refused, naming what differs.
  ModelOptions same;
  EXPECT_TRUE(CheckLibraryModel(m, same).ok());
  same.descriptor_radius = m.options.descriptor_radius;
  EXPECT_TRUE(CheckLibraryModel(m, same).ok());
  ModelOptions other;
  other.descriptor = DescriptorType::kFpfh;
  other.descriptor_radius = 2 * m.options.descriptor_radius;
  const Status refused = CheckLibraryModel(m, other);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("descriptor shot (asked: fpfh)"), std::string::npos)
      << refused.message();
  EXPECT_NE(refused.message().find("descriptor_radius"), std::string::npos) << refused.message();
  // Another version: refused with the version named.
  std::string bytes = test::Slurp(path);
  std::string v1 = bytes;
  v1[8] = 1;
  test::Spit(dir.Sub("v1.r3d"), v1);
  auto old = ReadModelLibrary(dir.Sub("v1.r3d"));
  ASSERT_FALSE(old.ok());
  EXPECT_NE(old.status().message().find("library version 1"), std::string::npos)
      << old.status().message();
  // Truncated: the byte offset is named.
  test::Spit(dir.Sub("cut.r3d"), bytes.substr(0, bytes.size() / 2));
  auto cut = ReadModelLibrary(dir.Sub("cut.r3d"));
  ASSERT_FALSE(cut.ok());
  EXPECT_NE(cut.status().message().find("byte"), std::string::npos) << cut.status().message();
  // Views for the global strategy: kept as they were rendered and described;
  // asked for other views, refused with the way to rebuild.
  Model with_views = *model;
  ViewOptions vo;
  vo.subdivisions = 0;
  ASSERT_TRUE(BuildModelViews(&with_views, vo, GlobalDescriptorType::kCvfh).ok());
  ASSERT_TRUE(WriteModelLibrary(dir.Sub("views.r3d"), {with_views, *model}).ok());
  auto views_back = ReadModelLibrary(dir.Sub("views.r3d"));
  ASSERT_TRUE(views_back.ok()) << views_back.status().ToString();
  const Model& v = (*views_back)[0];
  ASSERT_EQ(v.views.size(), 12u);
  for (size_t i = 0; i < v.views.size(); ++i) {
    EXPECT_EQ(v.views[i].cam_from_model, with_views.views[i].cam_from_model);
    EXPECT_EQ(v.views[i].camera, with_views.views[i].camera);
    EXPECT_EQ(v.views[i].visible, with_views.views[i].visible);
  }
  EXPECT_EQ(v.view_valid, with_views.view_valid);
  EXPECT_EQ(v.view_descriptor, GlobalDescriptorType::kCvfh);
  EXPECT_EQ(v.view_options.subdivisions, 0);
  EXPECT_EQ(v.view_descriptors, with_views.view_descriptors);
  EXPECT_EQ(v.view_descriptor_view, with_views.view_descriptor_view);
  EXPECT_EQ(v.view_descriptor_centroids, with_views.view_descriptor_centroids);
  EXPECT_EQ(v.view_descriptor_normals, with_views.view_descriptor_normals);
  EXPECT_TRUE((*views_back)[1].views.empty());
  EXPECT_TRUE(CheckLibraryViews(v, GlobalDescriptorType::kCvfh, vo).ok());
  EXPECT_TRUE(CheckLibraryViews((*views_back)[1], GlobalDescriptorType::kVfh, ViewOptions()).ok());
  const Status other_views = CheckLibraryViews(v, GlobalDescriptorType::kVfh, ViewOptions());
  ASSERT_FALSE(other_views.ok());
  EXPECT_NE(other_views.message().find("--global-descriptor vfh --view-subdivisions 1"),
            std::string::npos)
      << other_views.message();
  // Not a library at all.
  test::Spit(dir.Sub("cloud.xyz"), "0 0 0\n");
  EXPECT_FALSE(IsModelLibrary(dir.Sub("cloud.xyz")));
  EXPECT_FALSE(ReadModelLibrary(dir.Sub("cloud.xyz")).ok());
}

}  // namespace
}  // namespace percept::recognition3d
