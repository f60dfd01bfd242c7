// Elevation maps: the Kalman update of a cell's height, range-dependent noise,
// the extended map's gap cells, the obstacle query, empty input, bad options
// and the PNG top view. The bridge scene (plain vs extended map against the
// MLS map) is in mls_map_test.cc.
#include "percept/maps/elevation_map.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "percept/core/point_set.h"

namespace percept::maps {
namespace {

PointSet FromPoints(const std::vector<Eigen::Vector3d>& pts) {
  PointSet s;
  s.Resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) s.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
  return s;
}

std::string TempDir() {
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("percept_elevation_test_" + std::to_string(::getpid())))
                              .string();
  std::filesystem::create_directories(dir);
  return dir;
}

// N noisy measurements of one height in one cell: the mean is within
// 3 sigma / sqrt(N) of the truth and the variance is sigma^2 / N, whether
// the measurements come in one batch or one at a time.
TEST(ElevationMap, KalmanUpdateOfOneCell) {
  const double sigma = 0.05, truth = 1.234;
  const int n = 400;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, sigma);
  std::uniform_real_distribution<double> xy(0.01, 0.19);  // inside cell (0, 0)
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) pts.emplace_back(xy(rng), xy(rng), truth + noise(rng));

  ElevationMapOptions options;
  options.cell_size = 0.2;
  options.noise.sigma = sigma;
  ElevationMap batch(options), sequential(options);
  ASSERT_TRUE(batch.Insert(FromPoints(pts)).ok());
  for (const Eigen::Vector3d& p : pts) ASSERT_TRUE(sequential.Insert(FromPoints({p})).ok());

  for (const ElevationMap* map : {&batch, &sequential}) {
    ASSERT_EQ(map->num_cells(), 1u);
    const ElevationCell* c = map->Cell(CellIndex{0, 0});
    ASSERT_NE(c, nullptr);
    EXPECT_EQ(c->count, static_cast<uint32_t>(n));
    EXPECT_NEAR(c->mean, truth, 3 * sigma / std::sqrt(n));
    EXPECT_NEAR(c->variance, sigma * sigma / n, 1e-9 * sigma * sigma / n);
    // No gap: the floor is the same estimate.
    EXPECT_FALSE(c->has_gap);
    EXPECT_NEAR(c->floor_mean, c->mean, 1e-12);
    EXPECT_NEAR(c->floor_variance, c->variance, 1e-15);
  }
  // Both orders of fusion give the same estimate (up to rounding).
  EXPECT_NEAR(batch.Cell({0, 0})->mean, sequential.Cell({0, 0})->mean, 1e-9);
  std::printf("kalman: N=%d mean %.5f (truth %.5f, 3 sigma/sqrt(N) = %.5f) var %.3e\n", n,
              batch.Cell({0, 0})->mean, truth, 3 * sigma / std::sqrt(n),
              batch.Cell({0, 0})->variance);
}

// With the sensor origin, sigma grows with range: two measurements at ranges
// r1, r2 fuse with weights 1 / sigma(r)^2.
TEST(ElevationMap, RangeDependentNoise) {
  ElevationMapOptions options;
  options.cell_size = 1.0;
  options.noise.sigma = 0.01;
  options.noise.sigma_per_metre = 0.01;
  ElevationMap map(options);
  const Eigen::Vector3d origin(0.5, 0.5, 10.0);
  // Ranges 10 and 11 (straight below the origin).
  ASSERT_TRUE(map.Insert(FromPoints({{0.5, 0.5, 0.0}, {0.5, 0.5, -1.0}}), origin).ok());
  const double s1 = 0.01 + 0.01 * 10, s2 = 0.01 + 0.01 * 11;
  const double w1 = 1 / (s1 * s1), w2 = 1 / (s2 * s2);
  const ElevationCell* c = map.Cell({0, 0});
  ASSERT_NE(c, nullptr);
  EXPECT_NEAR(c->variance, 1 / (w1 + w2), 1e-12);
  EXPECT_NEAR(c->mean, (w1 * 0.0 + w2 * -1.0) / (w1 + w2), 1e-12);
  // Without the origin: the constant sigma, an equal-weight mean.
  ElevationMap plain(options);
  ASSERT_TRUE(plain.Insert(FromPoints({{0.5, 0.5, 0.0}, {0.5, 0.5, -1.0}})).ok());
  EXPECT_NEAR(plain.Cell({0, 0})->mean, -0.5, 1e-12);
  EXPECT_NEAR(plain.Cell({0, 0})->variance, 0.01 * 0.01 / 2, 1e-15);
}

// A cell with measurements at 0 and at 4 m (gap 2 m): the plain mean is in
// between, the extended floor stays at 0 and the cell is marked as a gap, in
// whichever order the two levels arrive.
TEST(ElevationMap, ExtendedMapGapCellsInEitherOrder) {
  ElevationMapOptions options;
  options.cell_size = 0.5;
  options.noise.sigma = 0.02;
  options.gap = 2.0;
  const std::vector<Eigen::Vector3d> road = {{0.1, 0.1, 0.0}, {0.2, 0.3, 0.01}, {0.4, 0.2, -0.01}};
  const std::vector<Eigen::Vector3d> deck = {{0.1, 0.2, 4.0}, {0.3, 0.3, 4.02}};
  for (int order = 0; order < 3; ++order) {
    ElevationMap map(options);
    if (order == 0) {
      std::vector<Eigen::Vector3d> both = road;
      both.insert(both.end(), deck.begin(), deck.end());
      ASSERT_TRUE(map.Insert(FromPoints(both)).ok());
    } else if (order == 1) {
      ASSERT_TRUE(map.Insert(FromPoints(road)).ok());
      ASSERT_TRUE(map.Insert(FromPoints(deck)).ok());
    } else {
      ASSERT_TRUE(map.Insert(FromPoints(deck)).ok());
      ASSERT_TRUE(map.Insert(FromPoints(road)).ok());
    }
    const ElevationCell* c = map.Cell({0, 0});
    ASSERT_NE(c, nullptr) << order;
    EXPECT_TRUE(c->has_gap) << order;
    EXPECT_NEAR(c->floor_mean, 0.0, 0.01) << order;
    EXPECT_EQ(c->floor_count, 3u) << order;
    EXPECT_NEAR(c->gap_top, 4.0, 1e-12) << order;
    EXPECT_GT(c->mean, 1.0) << order;  // the plain map mixes both levels
    EXPECT_EQ(c->count, 5u) << order;
  }
}

// A 1 m block on flat ground: the block's cells and their ground neighbours
// step by 1 m > max_step (obstacles); ground cells away from it do not.
TEST(ElevationMap, ObstacleQuery) {
  ElevationMapOptions options;
  options.cell_size = 0.25;
  options.max_step = 0.3;
  std::vector<Eigen::Vector3d> pts;
  for (double x = 0.05; x < 5; x += 0.1) {
    for (double y = 0.05; y < 5; y += 0.1) {
      const bool block = x > 2 && x < 3 && y > 2 && y < 3;
      pts.emplace_back(x, y, block ? 1.0 : 0.0);
    }
  }
  ElevationMap map(options);
  ASSERT_TRUE(map.Insert(FromPoints(pts)).ok());
  EXPECT_EQ(map.num_cells(), 400u);
  EXPECT_TRUE(map.IsObstacle(map.CellOf(2.1, 2.1), false));   // block corner
  EXPECT_TRUE(map.IsObstacle(map.CellOf(1.9, 2.5), false));   // ground beside it
  EXPECT_FALSE(map.IsObstacle(map.CellOf(2.5, 2.5), false));  // block centre: flat top
  EXPECT_FALSE(map.IsObstacle(map.CellOf(0.5, 0.5), false));
  EXPECT_NEAR(map.MaxStep(map.CellOf(1.9, 2.5), false), 1.0, 1e-9);
  EXPECT_FALSE(map.IsObstacle(CellIndex{100, 100}, false));  // unobserved
  CellIndex lo, hi;
  ASSERT_TRUE(map.Bounds(&lo, &hi));
  EXPECT_EQ(lo, (CellIndex{0, 0}));
  EXPECT_EQ(hi, (CellIndex{19, 19}));

  const std::string dir = TempDir();
  ASSERT_TRUE(map.WritePng(dir + "/elevation.png").ok());
  std::ifstream png(dir + "/elevation.png", std::ios::binary);
  char sig[8] = {};
  png.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  std::filesystem::remove_all(dir);
}

TEST(ElevationMap, EmptyInputAndBadOptions) {
  ElevationMap map;
  EXPECT_TRUE(map.Insert(PointSet()).ok());
  EXPECT_TRUE(map.empty());
  // Non-finite points are skipped.
  const double nan = std::nan("");
  EXPECT_TRUE(map.Insert(FromPoints({{nan, 0, 0}, {0, 0, INFINITY}})).ok());
  EXPECT_TRUE(map.empty());
  CellIndex lo, hi;
  EXPECT_FALSE(map.Bounds(&lo, &hi));
  const std::string dir = TempDir();
  EXPECT_TRUE(map.WritePng(dir + "/empty.png").ok());
  std::filesystem::remove_all(dir);

  ElevationMapOptions bad;
  bad.cell_size = 0;
  ElevationMap bad_map(bad);
  const Status s = bad_map.Insert(FromPoints({{0, 0, 0}}));
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("cell_size"), std::string::npos) << s.message();
  // Out of the int32 cell range.
  ElevationMap far_map;
  const Status f = far_map.Insert(FromPoints({{1e12, 0, 0}}));
  EXPECT_EQ(f.code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(far_map.empty());
}

}  // namespace
}  // namespace percept::maps
