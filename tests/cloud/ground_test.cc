#include "percept/cloud/ground.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

namespace percept::cloud {
namespace {

// A 200 m x 200 m airborne scan, about 1.5 points per square metre: sloped,
// gently curved terrain with flat-roofed buildings (roof points and a few on
// the walls) and trees (noisy blobs of canopy points, some returns reaching
// the ground beneath). labels: 0 ground, 1 object.
double Terrain(double x, double y) {
  return 0.08 * x + 0.04 * y + 3.0 * std::sin(x / 35.0) * std::cos(y / 45.0);
}

PointSet MakeScene(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 0.05);
  std::vector<Eigen::Vector3d> pts;
  std::vector<int> labels;
  auto add = [&](double x, double y, double z, int label) {
    pts.emplace_back(x, y, z + noise(rng));
    labels.push_back(label);
  };
  struct Box {
    double x0, y0, x1, y1, height;
  };
  const Box boxes[] = {{20, 20, 45, 50, 9},
                       {70, 30, 85, 42, 6},
                       {120, 110, 150, 130, 14},
                       {40, 140, 52, 152, 4},
                       {160, 40, 178, 75, 11}};
  auto in_box = [&](double x, double y) -> const Box* {
    for (const Box& b : boxes) {
      if (x >= b.x0 && x <= b.x1 && y >= b.y0 && y <= b.y1) return &b;
    }
    return nullptr;
  };
  // Building roofs stand on the terrain's highest point under their footprint.
  auto roof = [&](const Box& b) {
    double top = -1e9;
    for (double x = b.x0; x <= b.x1; x += 1) {
      for (double y = b.y0; y <= b.y1; y += 1)
        top = std::max(top, Terrain(x, y));
    }
    return top + b.height;
  };
  for (int i = 0; i < 60000; ++i) {
    const double x = 200 * u(rng), y = 200 * u(rng);
    if (const Box* b = in_box(x, y)) {
      add(x, y, roof(*b), 1);
    } else {
      add(x, y, Terrain(x, y), 0);
    }
  }
  // A few wall points along each building's west side.
  for (const Box& b : boxes) {
    const double top = roof(b);
    for (int i = 0; i < 40; ++i) {
      const double y = b.y0 + (b.y1 - b.y0) * u(rng);
      const double base = Terrain(b.x0, y);
      add(b.x0, y, base + 0.8 + (top - base - 0.8) * u(rng), 1);
    }
  }
  // Trees: canopy blobs 6-15 m above the terrain, radius 2-4 m.
  std::normal_distribution<double> unit(0, 1);
  for (int t = 0; t < 40; ++t) {
    const double cx = 200 * u(rng), cy = 200 * u(rng);
    if (in_box(cx, cy)) continue;
    const double radius = 2 + 2 * u(rng), height = 6 + 9 * u(rng);
    for (int i = 0; i < 60; ++i) {
      const double x = cx + radius * 0.6 * unit(rng),
                   y = cy + radius * 0.6 * unit(rng);
      if (in_box(x, y)) continue;
      add(x, y, Terrain(x, y) + height + radius * 0.4 * unit(rng), 1);
    }
  }
  PointSet ps;
  ps.positions.resize(3, static_cast<Eigen::Index>(pts.size()));
  ps.labels.resize(static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) {
    ps.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
    ps.labels(static_cast<Eigen::Index>(i)) = labels[i];
  }
  return ps;
}

TEST(Ground, SeparatesBuildingsAndTreesFromCurvedSlopedTerrain) {
  const PointSet scene = MakeScene(7);
  GroundReport report;
  auto ground = ExtractGround(scene, GroundOptions(), &report);
  ASSERT_TRUE(ground.ok()) << ground.status().ToString();
  ASSERT_EQ(ground->size(), scene.size());
  auto errors = EvaluateGround(*ground, scene.labels);
  ASSERT_TRUE(errors.ok());
  std::printf("type I %.3f%% (%zu of %zu), type II %.3f%% (%zu of %zu)\n",
              100 * errors->type1, errors->ground_as_object, errors->ground,
              100 * errors->type2, errors->object_as_ground, errors->object);
  // Measured with seed 7: type I 0 of 56608, type II 4 of 5943 (0.07%, wall
  // points near the foot of a building).
  EXPECT_LT(errors->type1, 0.005);
  EXPECT_LT(errors->type2, 0.01);
  EXPECT_EQ(report.ground_points + report.object_points, scene.size());
  // 200 m at 1 m cells, plus tree crowns reaching past the edges.
  EXPECT_GE(report.grid_cols, 200);
  EXPECT_LE(report.grid_cols, 215);
  EXPECT_GE(report.grid_rows, 200);
  EXPECT_LE(report.grid_rows, 215);
  EXPECT_GT(report.object_cells, 0u);
}

TEST(Ground, LargeOriginAndThreadCountDoNotChangeTheAnswer) {
  PointSet scene = MakeScene(11);
  GroundOptions one;
  one.threads = 1;
  auto a = ExtractGround(scene, one);
  ASSERT_TRUE(a.ok());
  // The same cloud with UTM-sized world coordinates, positions unchanged
  // relative to the origin; and with the big numbers in the positions.
  scene.origin = Eigen::Vector3d(497000, 5419000, 280);
  GroundOptions two;
  two.threads = 2;
  auto b = ExtractGround(scene, two);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(*a, *b);
  scene.positions.colwise() += Eigen::Vector3d(497000, 5419000, 280);
  scene.origin.setZero();
  auto c = ExtractGround(scene, two);
  ASSERT_TRUE(c.ok());
  auto errors = EvaluateGround(*c, scene.labels);
  ASSERT_TRUE(errors.ok());
  EXPECT_LT(errors->total, 0.01);
}

TEST(Ground, FlatCloudIsAllGround) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 50);
  std::normal_distribution<double> noise(0, 0.03);
  PointSet ps;
  ps.positions.resize(3, 5000);
  for (int i = 0; i < 5000; ++i)
    ps.positions.col(i) << u(rng), u(rng), 12.0 + noise(rng);
  auto ground = ExtractGround(ps, GroundOptions());
  ASSERT_TRUE(ground.ok());
  for (bool g : *ground) ASSERT_TRUE(g);
}

TEST(Ground, SinglePointIsGround) {
  PointSet ps;
  ps.positions = Eigen::Vector3d(1, 2, 3);
  auto ground = ExtractGround(ps, GroundOptions());
  ASSERT_TRUE(ground.ok());
  EXPECT_EQ(*ground, std::vector<bool>{true});
}

TEST(Ground, LowOutlierAndNonFinitePointsAreObjects) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0, 40);
  PointSet ps;
  ps.positions.resize(3, 3002);
  for (int i = 0; i < 3000; ++i) ps.positions.col(i) << u(rng), u(rng), 0.0;
  ps.positions.col(3000) << 20.2, 20.3, -15.0;  // a multipath return
  ps.positions.col(3001) << std::numeric_limits<double>::quiet_NaN(), 1, 1;
  GroundReport report;
  auto ground = ExtractGround(ps, GroundOptions(), &report);
  ASSERT_TRUE(ground.ok());
  EXPECT_FALSE((*ground)[3000]);
  EXPECT_FALSE((*ground)[3001]);
  for (int i = 0; i < 3000; ++i) ASSERT_TRUE((*ground)[i]) << i;
  EXPECT_EQ(report.low_outlier_cells, 1u);
  EXPECT_EQ(report.object_points, 2u);
}

TEST(Ground, EmptyCloudIsAnError) {
  auto ground = ExtractGround(PointSet(), GroundOptions());
  ASSERT_FALSE(ground.ok());
  EXPECT_EQ(ground.status().code(), StatusCode::kInvalidArgument);
}

TEST(Ground, AllNonFiniteIsFailedPrecondition) {
  PointSet ps;
  ps.positions =
      Eigen::Matrix3Xd::Constant(3, 4, std::numeric_limits<double>::infinity());
  auto ground = ExtractGround(ps, GroundOptions());
  ASSERT_FALSE(ground.ok());
  EXPECT_EQ(ground.status().code(), StatusCode::kFailedPrecondition);
}

TEST(Ground, HugeGridIsFailedPrecondition) {
  PointSet ps;
  ps.positions.resize(3, 2);
  ps.positions.col(0) << 0, 0, 0;
  ps.positions.col(1) << 1e5, 1e5, 0;  // 1e10 cells at 1 m
  auto ground = ExtractGround(ps, GroundOptions());
  ASSERT_FALSE(ground.ok());
  EXPECT_EQ(ground.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(ground.status().message().find("cell_size"), std::string::npos);
}

TEST(Ground, BadOptionsAreInvalidArgument) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<GroundOptions> bad(11);
  bad[0].cell_size = 0;
  bad[1].cell_size = nan;
  bad[2].max_window = 0.5;   // < cell_size
  bad[3].max_window = 5000;  // > 1000 cells
  bad[4].slope = 0;
  bad[5].slope = -0.1;
  bad[6].elevation_threshold = 0;
  bad[7].slope_scale = -1;
  bad[8].low_outlier_depth = 0;
  bad[9].threads = -1;
  bad[10].elevation_threshold = std::numeric_limits<double>::infinity();
  PointSet ps;
  ps.positions = Eigen::Vector3d(0, 0, 0);
  for (size_t k = 0; k < bad.size(); ++k) {
    SCOPED_TRACE(k);
    const Status s = bad[k].Check();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("GroundOptions."), std::string::npos)
        << s.message();
    auto ground = ExtractGround(ps, bad[k]);
    ASSERT_FALSE(ground.ok());
    EXPECT_EQ(ground.status().code(), StatusCode::kInvalidArgument);
  }
  EXPECT_TRUE(GroundOptions().Check().ok());
}

TEST(Ground, EvaluateGroundCountsErrors) {
  const std::vector<bool> predicted = {true, true, false, false, true, false};
  Eigen::VectorXi labels(6);
  labels << 0, 0, 0, 1, 1, 2;  // 3 ground, 3 object (label 2 is object too)
  auto e = EvaluateGround(predicted, labels);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->ground, 3u);
  EXPECT_EQ(e->object, 3u);
  EXPECT_EQ(e->ground_as_object, 1u);
  EXPECT_EQ(e->object_as_ground, 1u);
  EXPECT_DOUBLE_EQ(e->type1, 1.0 / 3);
  EXPECT_DOUBLE_EQ(e->type2, 1.0 / 3);
  EXPECT_DOUBLE_EQ(e->total, 2.0 / 6);
  auto other = EvaluateGround(predicted, labels, 2);  // ground is label 2
  ASSERT_TRUE(other.ok());
  EXPECT_EQ(other->ground, 1u);
  EXPECT_EQ(other->ground_as_object, 1u);
  EXPECT_EQ(other->object_as_ground, 3u);
  EXPECT_EQ(EvaluateGround({true}, labels).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(EvaluateGround({}, Eigen::VectorXi()).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace percept::cloud
