#include "percept/cloud/segment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace percept::cloud {
namespace {

// A 1 m x 1 m table at z = 0 seen from above (viewpoint at z = 2), with
// three boxes standing on it, 2 mm noise, and a wall beyond the table edge.
struct Scene {
  PointSet points;
  std::vector<int> truth;  // 0 wall, 1 table, 2.. box k
};

Scene MakeScene(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.002);
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> truth;
  auto add = [&](const Eigen::Vector3d& p, int label) {
    pts.push_back(p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
    truth.push_back(label);
  };
  for (int i = 0; i < 20000; ++i) add({u(rng) - 0.5, u(rng) - 0.5, 0}, 1);
  // Boxes: centre (x, y), half size, height. Tops and two sides sampled.
  const double boxes[3][4] = {{-0.25, -0.2, 0.05, 0.10}, {0.2, 0.15, 0.07, 0.2}, {0.1, -0.3, 0.04, 0.06}};
  for (int b = 0; b < 3; ++b) {
    const double cx = boxes[b][0], cy = boxes[b][1], h = boxes[b][2], z = boxes[b][3];
    for (int i = 0; i < 1500; ++i) {
      const double a = (2 * u(rng) - 1) * h, c = (2 * u(rng) - 1) * h;
      add({cx + a, cy + c, z}, b + 2);                // top
      add({cx + h, cy + a, 0.015 + u(rng) * (z - 0.015)}, b + 2);  // a side
      add({cx + a, cy - h, 0.015 + u(rng) * (z - 0.015)}, b + 2);  // another side
    }
  }
  // A wall 0.3 m beyond the table, standing up: not on the table.
  for (int i = 0; i < 3000; ++i) add({0.8, u(rng) - 0.5, u(rng) * 0.8}, 0);
  Scene s;
  s.points.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) s.points.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
  s.truth = truth;
  return s;
}

TEST(SegmentTest, FitPlaneIsTheClosedForm) {
  // Points on 0.6 x - 0.8 z + 0.5 = 0 (unit normal).
  Eigen::Matrix3Xd p(3, 50);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 50; ++i) {
    const double x = u(rng), y = u(rng);
    p.col(i) << x, y, (0.6 * x + 0.5) / 0.8;
  }
  double rms = -1;
  StatusOr<Plane> plane = FitPlane(p, {}, &rms);
  ASSERT_TRUE(plane.ok()) << plane.status().message();
  const double sign = plane->normal.x() > 0 ? 1 : -1;
  EXPECT_NEAR(sign * plane->normal.x(), 0.6, 1e-12);
  EXPECT_NEAR(sign * plane->normal.z(), -0.8, 1e-12);
  EXPECT_NEAR(sign * plane->d, 0.5, 1e-12);
  EXPECT_LT(rms, 1e-12);
  Eigen::Matrix3Xd line(3, 3);
  line << 0, 1, 2, 0, 1, 2, 0, 1, 2;
  EXPECT_EQ(FitPlane(line).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(FitPlane(line.leftCols(2)).status().code(), StatusCode::kFailedPrecondition);
}

TEST(SegmentTest, RansacPlaneFindsTheTableUnderClutter) {
  const Scene s = MakeScene(2);
  PlaneRansacOptions o;
  o.distance = 0.008;
  StatusOr<PlaneFit> fit = RansacPlane(s.points, o);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_GT(std::abs(fit->plane.normal.z()), 0.9999);
  EXPECT_LT(std::abs(fit->plane.d), 0.001);
  size_t table_in = 0;
  for (int i : fit->inliers) table_in += s.truth[static_cast<size_t>(i)] == 1;
  EXPECT_GT(table_in, 19900u);                     // 3 sigma of the 2 mm noise: nearly all
  EXPECT_LT(fit->inliers.size() - table_in, 200u);  // few box or wall points
  // Same seed, same answer.
  StatusOr<PlaneFit> again = RansacPlane(s.points, o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->inliers, fit->inliers);
}

TEST(SegmentTest, TableTopSeparatesEachObject) {
  const Scene s = MakeScene(3);
  TableTopOptions o;
  o.plane.distance = 0.008;
  o.clusters.tolerance = 0.02;
  o.min_height = 0.01;
  o.viewpoint = Eigen::Vector3d(0, 0, 2);
  StatusOr<Segmentation> seg = TableTop(s.points, o);
  ASSERT_TRUE(seg.ok()) << seg.status().message();
  ASSERT_EQ(seg->objects.size(), 3u);  // the wall lies outside the table: not an object
  EXPECT_GT(seg->table.normal.z(), 0.999);  // faces the viewpoint
  // Each segment is one box, nearly all of it.
  for (const auto& obj : seg->objects) {
    std::map<int, size_t> votes;
    for (int i : obj) ++votes[s.truth[static_cast<size_t>(i)]];
    ASSERT_EQ(votes.size(), 1u) << "a segment mixes objects";
    const int box = votes.begin()->first;
    EXPECT_GE(box, 2);
    const size_t truth_size = static_cast<size_t>(std::count(s.truth.begin(), s.truth.end(), box));
    EXPECT_GT(obj.size(), truth_size * 9 / 10) << "box " << box;
  }
  EXPECT_EQ(seg->labels.size(), static_cast<Eigen::Index>(s.points.size()));
  // The foot of the wall lies in the table's plane but is not the table.
  for (Eigen::Index i = 0; i < seg->labels.size(); ++i) {
    if (s.truth[static_cast<size_t>(i)] == 0) {
      EXPECT_NE(seg->labels(i), 1) << i;
    }
  }
  // Without the outline test the wall becomes an object too.
  o.inside_table_only = false;
  StatusOr<Segmentation> loose = TableTop(s.points, o);
  ASSERT_TRUE(loose.ok());
  EXPECT_EQ(loose->objects.size(), 4u);
}

TEST(SegmentTest, EuclideanClustersHonourSizeLimits) {
  PointSet p;
  p.positions.resize(3, 30);
  for (int i = 0; i < 10; ++i) p.positions.col(i) << i * 0.01, 0, 0;          // 10 in a row
  for (int i = 0; i < 20; ++i) p.positions.col(10 + i) << 5 + i * 0.01, 0, 0;  // 20 in a row
  ClusterOptions o;
  o.tolerance = 0.015;
  o.min_size = 5;
  StatusOr<std::vector<std::vector<int>>> c = EuclideanClusters(p, o);
  ASSERT_TRUE(c.ok());
  ASSERT_EQ(c->size(), 2u);
  EXPECT_EQ((*c)[0].size(), 20u);  // largest first
  EXPECT_EQ((*c)[1].size(), 10u);
  o.max_size = 15;
  c = EuclideanClusters(p, o);
  ASSERT_TRUE(c.ok());
  ASSERT_EQ(c->size(), 1u);
  EXPECT_EQ((*c)[0].size(), 10u);
  o.tolerance = 0.005;  // nothing joins
  c = EuclideanClusters(p, o);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->empty());
  o.tolerance = 0;
  EXPECT_EQ(EuclideanClusters(p, o).status().code(), StatusCode::kInvalidArgument);
}

TEST(SegmentTest, ExtractPlanesPeelsTheLargestFirst) {
  // Floor (z = 0, 4000 points) and a wall (x = 1, 2000 points).
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  PointSet p;
  p.positions.resize(3, 6000);
  for (int i = 0; i < 4000; ++i) p.positions.col(i) << u(rng), u(rng), 0;
  for (int i = 0; i < 2000; ++i) p.positions.col(4000 + i) << 1.5, u(rng), u(rng) + 0.1;
  PlaneRansacOptions o;
  o.distance = 0.005;
  auto planes = ExtractPlanes(p, o, 5, 500);
  ASSERT_TRUE(planes.ok());
  ASSERT_EQ(planes->size(), 2u);
  EXPECT_EQ((*planes)[0].inliers.size(), 4000u);
  EXPECT_EQ((*planes)[1].inliers.size(), 2000u);
  EXPECT_GT(std::abs((*planes)[1].plane.normal.x()), 0.9999);
}

// A floor, a wall standing on its edge and a box on the floor, all touching:
// one Euclidean cluster, but smooth surfaces that region growing must split
// at their edges: floor, wall, the box's top and its four sides.
TEST(SegmentTest, RegionGrowingSplitsTouchingSurfacesAtTheirEdges) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0, 0.0005);
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> truth;  // 0 floor, 1 wall, 2 box top, 3..6 box sides
  const double step = 0.01;
  auto add = [&](double x, double y, double z, int label) {
    pts.emplace_back(x + noise(rng), y + noise(rng), z + noise(rng));
    truth.push_back(label);
  };
  const double lo = 0.4, hi = 0.7, h = 0.2;  // the box [lo, hi]^2 x [0, h]
  for (double x = step; x < 1; x += step) {
    for (double y = 0; y < 1; y += step) {
      if (x > lo - 1e-9 && x < hi + 1e-9 && y > lo - 1e-9 && y < hi + 1e-9) continue;
      add(x, y, 0, 0);
    }
  }
  for (double y = 0; y < 1; y += step) {
    for (double z = step; z < 0.5; z += step) add(0, y, z, 1);
  }
  for (double x = lo; x <= hi + 1e-9; x += step) {
    for (double y = lo; y <= hi + 1e-9; y += step) add(x, y, h, 2);
  }
  for (double a = lo + step; a < hi - 1e-9; a += step) {
    for (double z = step; z < h - 1e-9; z += step) {
      add(lo, a, z, 3);
      add(hi, a, z, 4);
      add(a, lo, z, 5);
      add(a, hi, z, 6);
    }
  }
  PointSet p;
  p.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) p.positions.col(static_cast<Eigen::Index>(i)) = pts[i];

  ClusterOptions co;
  co.min_size = 100;
  auto clusters = EuclideanClusters(p, co);
  ASSERT_TRUE(clusters.ok());
  EXPECT_EQ(clusters->size(), 1u) << "the surfaces touch";

  RegionGrowingOptions ro;
  ro.min_size = 100;
  auto regions = RegionGrowing(p, ro);
  ASSERT_TRUE(regions.ok()) << regions.status().ToString();
  std::map<int, size_t> truth_size;
  for (int t : truth) ++truth_size[t];
  ASSERT_EQ(truth_size.size(), 7u);
  // For each surface, the region overlapping it most: nothing leaks across an
  // edge (purity), and the surface is mostly found (coverage; points within
  // about one neighbourhood, 2-3 cm, of an edge have tilted normals and high
  // variation, and stay unassigned or form small dropped regions).
  for (const auto& [label, size] : truth_size) {
    size_t best_inter = 0, best_size = 1;
    for (const auto& r : *regions) {
      size_t inter = 0;
      for (int i : r) inter += truth[static_cast<size_t>(i)] == label;
      if (inter > best_inter) {
        best_inter = inter;
        best_size = r.size();
      }
    }
    const double purity = static_cast<double>(best_inter) / static_cast<double>(best_size);
    const double coverage = static_cast<double>(best_inter) / static_cast<double>(size);
    std::printf("surface %d (%zu points): purity %.3f, coverage %.3f\n", label, size, purity, coverage);
    EXPECT_GT(purity, 0.99) << "surface " << label;
    EXPECT_GT(coverage, 0.6) << "surface " << label;
  }
  EXPECT_GE(regions->size(), 7u);

  // The cloud's own normals are used when it has them: given all +z, the wall
  // and the box sides agree with the floor, so fewer regions remain.
  PointSet flat = p;
  flat.normals = Eigen::Matrix3Xf::Zero(3, p.positions.cols());
  flat.normals.row(2).setOnes();
  auto one = RegionGrowing(flat, ro);
  ASSERT_TRUE(one.ok());
  EXPECT_LT(one->size(), regions->size()) << "the cloud's own normals are used";

  RegionGrowingOptions bad = ro;
  bad.max_angle_deg = 0;
  EXPECT_EQ(RegionGrowing(p, bad).status().code(), StatusCode::kInvalidArgument);
  bad = ro;
  bad.k = 2;
  EXPECT_EQ(RegionGrowing(p, bad).status().code(), StatusCode::kInvalidArgument);
}

// Min-cut from a seed on a box standing on a table: the foreground is the
// box, the table is background. Also with the scene's up axis along y.
TEST(SegmentTest, MinCutCutsTheBoxFromTheTable) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> pts;
  std::vector<char> is_box;
  auto add = [&](const Eigen::Vector3d& q, bool box) {
    pts.push_back(q);
    is_box.push_back(box);
  };
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d q(u(rng), u(rng), 0);
    if (q.x() > 0.4 && q.x() < 0.6 && q.y() > 0.4 && q.y() < 0.6) continue;  // under the box
    add(q, false);
  }
  for (int i = 0; i < 1600; ++i) {
    const double a = 0.4 + 0.2 * u(rng), b = 0.15 * u(rng);
    add({a, 0.4 + 0.2 * u(rng), 0.15}, true);  // top
    add({0.4, a, b}, true);                    // sides
    add({0.6, a, b}, true);
    add({a, 0.4, b}, true);
    add({a, 0.6, b}, true);
  }
  const Eigen::Matrix3d z_to_y =
      Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();  // z -> y
  for (const bool y_up : {false, true}) {
    SCOPED_TRACE(y_up ? "y up" : "z up");
    PointSet p;
    p.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
    for (size_t i = 0; i < pts.size(); ++i) {
      p.positions.col(static_cast<Eigen::Index>(i)) = y_up ? Eigen::Vector3d(z_to_y * pts[i]) : pts[i];
    }
    p.origin = Eigen::Vector3d(100, 200, 300);  // the seed is in world coordinates
    MinCutOptions o;
    o.seed = Eigen::Vector3d(0.5, 0.5, 0.15);
    o.up = Eigen::Vector3d::UnitZ();
    if (y_up) {
      o.seed = z_to_y * o.seed;
      o.up = z_to_y * o.up;
    }
    o.seed += p.origin;
    o.radius = 0.2;  // a little above the box's horizontal half diagonal, 0.14
    auto cut = MinCutSegment(p, o);
    ASSERT_TRUE(cut.ok()) << cut.status().ToString();
    size_t tp = 0, boxes = 0;
    for (char b : is_box) boxes += b;
    for (int i : cut->foreground) tp += is_box[static_cast<size_t>(i)];
    const double precision = static_cast<double>(tp) / std::max<size_t>(1, cut->foreground.size());
    const double recall = static_cast<double>(tp) / static_cast<double>(boxes);
    std::printf("min-cut: %zu foreground points, precision %.3f, recall %.3f, sigma %.4f, flow %.2f\n",
                cut->foreground.size(), precision, recall, cut->sigma, cut->max_flow);
    EXPECT_GT(precision, 0.95);
    EXPECT_GT(recall, 0.9);
    EXPECT_GT(cut->sigma, 0);
  }
  MinCutOptions bad;
  bad.radius = 0;
  PointSet tiny;
  tiny.positions = Eigen::Matrix3Xd::Random(3, 100);
  EXPECT_EQ(MinCutSegment(tiny, bad).status().code(), StatusCode::kInvalidArgument);
  tiny.positions = Eigen::Matrix3Xd::Random(3, 5);
  EXPECT_EQ(MinCutSegment(tiny, MinCutOptions()).status().code(), StatusCode::kFailedPrecondition);
}

// EM planes on a tilted room: floor and a table top (one family), two
// opposite walls (another) and a third wall, 3 mm noise, 1000 outliers.
TEST(SegmentTest, EmPlanesFindParallelFamiliesAndTheirPoints) {
  std::mt19937_64 rng(16);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.003);
  struct TruePlane {
    Eigen::Vector3d normal;
    double d;  // n . p + d = 0 in the room's frame
  };
  const std::vector<TruePlane> truth_planes = {{{0, 0, 1}, 0},   {{0, 0, 1}, -0.75}, {{1, 0, 0}, 0},
                                               {{1, 0, 0}, -3}, {{0, 1, 0}, 0}};
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> truth;  // plane index, -1 outlier
  auto add = [&](Eigen::Vector3d q, int plane) {
    if (plane >= 0) q += noise(rng) * truth_planes[static_cast<size_t>(plane)].normal;
    pts.push_back(q);
    truth.push_back(plane);
  };
  for (int i = 0; i < 6000; ++i) add({3 * u(rng), 3 * u(rng), 0}, 0);
  for (int i = 0; i < 1500; ++i) add({1 + u(rng), 1 + u(rng), 0.75}, 1);
  for (int i = 0; i < 4000; ++i) add({0, 3 * u(rng), 2.5 * u(rng)}, 2);
  for (int i = 0; i < 4000; ++i) add({3, 3 * u(rng), 2.5 * u(rng)}, 3);
  for (int i = 0; i < 4000; ++i) add({3 * u(rng), 0, 2.5 * u(rng)}, 4);
  for (int i = 0; i < 1000; ++i) add({3 * u(rng), 3 * u(rng), 2.5 * u(rng)}, -1);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.35, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d shift(5, -2, 1);
  PointSet p;
  p.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) p.positions.col(static_cast<Eigen::Index>(i)) = rot * pts[i] + shift;

  EmPlanesOptions o;
  o.ransac.distance = 0.01;
  o.max_planes = 5;
  o.min_inliers = 500;
  auto em = EmPlanes(p, o);
  ASSERT_TRUE(em.ok()) << em.status().ToString();
  ASSERT_EQ(em->planes.size(), 5u);
  EXPECT_EQ(em->directions.size(), 3u);
  std::printf("EM planes: %d iterations, mean log-likelihood %.4f\n", em->iterations, em->mean_log_likelihood);
  auto ransac = ExtractPlanes(p, o.ransac, 5, 500);
  ASSERT_TRUE(ransac.ok());
  ASSERT_EQ(ransac->size(), 5u);
  std::vector<int> family_of_truth(truth_planes.size(), -1);
  for (size_t t = 0; t < truth_planes.size(); ++t) {
    SCOPED_TRACE("true plane " + std::to_string(t));
    const Eigen::Vector3d n = rot * truth_planes[t].normal;
    const Eigen::Vector3d on = rot * (-truth_planes[t].d * truth_planes[t].normal) + shift;  // a point on it
    // The EM plane through that point with that normal.
    int match = -1;
    for (size_t j = 0; j < em->planes.size(); ++j) {
      const Plane& e = em->planes[j].plane;
      if (std::abs(std::abs(e.normal.dot(n)) - 1) < 1e-3 && std::abs(e.SignedDistance(on)) < 0.01) {
        match = static_cast<int>(j);
      }
    }
    ASSERT_GE(match, 0);
    const EmPlane& e = em->planes[static_cast<size_t>(match)];
    const double angle = std::acos(std::min(1.0, std::abs(e.plane.normal.dot(n)))) * 180 / M_PI;
    double ransac_angle = 90;
    for (const PlaneFit& f : *ransac) {
      if (std::abs(f.plane.SignedDistance(on)) < 0.01) {
        ransac_angle = std::min(ransac_angle, std::acos(std::min(1.0, std::abs(f.plane.normal.dot(n)))) * 180 / M_PI);
      }
    }
    size_t tp = 0, size = 0;
    for (int i : e.points) tp += truth[static_cast<size_t>(i)] == static_cast<int>(t);
    for (int l : truth) size += l == static_cast<int>(t);
    const double precision = static_cast<double>(tp) / static_cast<double>(e.points.size());
    const double recall = static_cast<double>(tp) / static_cast<double>(size);
    std::printf("plane %zu: normal error %.4f deg (RANSAC %.4f), offset error %.2f mm, precision %.4f, "
                "recall %.4f\n", t, angle, ransac_angle, 1000 * std::abs(e.plane.SignedDistance(on)),
                precision, recall);
    EXPECT_LT(angle, 0.02);  // measured 0.001-0.005 deg
    EXPECT_LE(angle, ransac_angle) << "the shared normal is no worse than RANSAC's own";
    EXPECT_LT(std::abs(e.plane.SignedDistance(on)), 0.001);  // measured 0.01-0.10 mm
    EXPECT_GT(precision, 0.97);
    EXPECT_GT(recall, 0.95);
    family_of_truth[t] = e.family;
  }
  EXPECT_EQ(family_of_truth[0], family_of_truth[1]) << "floor and table top are parallel";
  EXPECT_EQ(family_of_truth[2], family_of_truth[3]) << "the opposite walls are parallel";
  EXPECT_NE(family_of_truth[0], family_of_truth[2]);
  EXPECT_NE(family_of_truth[2], family_of_truth[4]);
  EXPECT_NE(family_of_truth[0], family_of_truth[4]);

  EmPlanesOptions bad = o;
  bad.parallel_deg = 95;
  EXPECT_EQ(EmPlanes(p, bad).status().code(), StatusCode::kInvalidArgument);
  bad = o;
  bad.min_inliers = 100000;
  EXPECT_EQ(EmPlanes(p, bad).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace percept::cloud
